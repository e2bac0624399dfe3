"""What a batch is made of: jobs, read from the command line or from a manifest (docs/formats.md).

A manifest is CSV (a header row, one job per row) or JSON (a list of objects, or ``{"jobs": [...]}``)
with the same keys. Relative paths are resolved against the manifest's folder, so a manifest travels
with its videos.

``fit`` jobs
    ``video`` (required), ``name`` (default the video's stem), ``frames`` (``A:B``).
``edit`` jobs
    ``video`` (required) and either ``edit`` (an identity-edit file) or ``strokes`` (a stroke file,
    with ``frame``, the frame they were drawn on, optional); ``performance`` (a fit of the video;
    without it the job fits the video first), ``background`` (``warp`` or ``none``), ``mode``
    (``direct`` or ``isomap``), ``side_by_side`` (true: also write original | edited), ``name``.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, field
from pathlib import Path

from workbench.core.errors import InputFileError

__all__ = ["Job", "load_manifest", "fit_jobs", "KINDS", "OUTPUTS"]

#: The batch commands.
KINDS = ("fit", "edit")
#: The keys a manifest row may have, per kind; the path-valued ones are resolved against its folder.
KEYS = {"fit": ("video", "name", "frames"),
        "edit": ("video", "name", "edit", "strokes", "frame", "performance", "background", "mode", "side_by_side")}
PATH_KEYS = ("video", "edit", "strokes", "performance")
#: The files a job writes into the output folder, by kind (``{name}`` is the job's name).
OUTPUTS = {"fit": ("{name}.perf.npz",),
           "edit": ("{name}.edited.mp4",)}


@dataclass(frozen=True)
class Job:
    """One unit of a batch: fit one video, or edit one video.

    Attributes
    ----------
    kind : {"fit", "edit"}
    name : str
        Unique in its batch; names the outputs.
    inputs : dict
        Input files by role (``video``, and for edits ``edit`` or ``strokes``, ``performance``).
    settings : dict
        What else decides the result (frames, frame, background, mode, side_by_side, detector).
        A rerun redoes a job whose inputs or settings changed.
    """

    kind: str
    name: str
    inputs: dict
    settings: dict = field(default_factory=dict)

    def output(self, outdir: str | os.PathLike) -> Path:
        """The job's main output file in ``outdir``."""
        return self.path(outdir, OUTPUTS[self.kind][0].format(name=""))

    def path(self, outdir: str | os.PathLike, suffix: str) -> Path:
        """``outdir/NAME<suffix>``: how every file of the job is named."""
        return Path(outdir) / f"{self.name}{suffix}"

    def outputs(self, outdir: str | os.PathLike) -> list:
        """Every file the job writes in ``outdir`` (docs/batch.md, "Outputs"), its record last."""
        out = [self.output(outdir)]
        if self.kind == "edit":
            wanted = ((".perf.npz", "performance" not in self.inputs), (".identity.npz", "strokes" in self.inputs),
                      (".side_by_side.mp4", bool(self.settings.get("side_by_side"))))
            out += [self.path(outdir, suffix) for suffix, yes in wanted if yes]
        return out + [self.path(outdir, f".{self.kind}.record.json")]


def _truthy(value) -> bool:
    return str(value).strip().lower() in ("1", "true", "yes", "y")


def _job(kind: str, row: dict, base: Path, where: str) -> Job:
    """A validated job from one manifest row (``where`` names the row in errors)."""
    from workbench.core.io import frame_range

    unknown = sorted(set(k for k, v in row.items() if v not in (None, "")) - set(KEYS[kind]))
    if unknown:
        raise InputFileError(where, f"unknown key(s) {', '.join(unknown)} for a {kind} job "
                                    f"(allowed: {', '.join(KEYS[kind])})")
    if not row.get("video"):
        raise InputFileError(where, "needs a 'video'")
    inputs = {k: str((base / str(row[k])).resolve()) for k in PATH_KEYS if row.get(k) not in (None, "")}
    settings = {}
    if kind == "fit" and row.get("frames"):
        settings["frames"] = list(frame_range(str(row["frames"])))
    if kind == "edit":
        if ("edit" in inputs) == ("strokes" in inputs):
            raise InputFileError(where, "an edit job needs exactly one of 'edit' (identity edit) or 'strokes'")
        if row.get("frame") not in (None, ""):
            settings["frame"] = int(row["frame"])
        settings["background"] = str(row.get("background") or "warp")
        settings["mode"] = str(row.get("mode") or "direct")
        if settings["background"] not in ("warp", "none") or settings["mode"] not in ("direct", "isomap"):
            raise InputFileError(where, "background must be warp or none, mode direct or isomap")
        settings["side_by_side"] = _truthy(row.get("side_by_side", False))
    name = str(row.get("name") or Path(inputs["video"]).stem)
    return Job(kind, name, inputs, settings)


def _check_names(jobs: list, where) -> list:
    seen = {}
    for j in jobs:
        if j.name in seen:
            raise InputFileError(where, f"two jobs are named {j.name!r} ({seen[j.name]} and {j.inputs['video']}): "
                                        f"give each a 'name'")
        seen[j.name] = j.inputs["video"]
    return jobs


def load_manifest(path: str | os.PathLike, kind: str) -> list:
    """The jobs of a manifest file (CSV or JSON, see the module docstring).

    Parameters
    ----------
    path : path-like
    kind : {"fit", "edit"}

    Returns
    -------
    list of Job

    Raises
    ------
    InputFileError
        Unreadable, not CSV or JSON, a row without a video, unknown keys, an edit row without exactly one
        of ``edit`` / ``strokes``, or two jobs with one name; the message names the file and the row.
    """
    from workbench.core.io import read_json

    path = Path(path)
    base = path.resolve().parent
    if path.suffix.lower() == ".json":
        doc = read_json(path)
        rows = doc.get("jobs") if isinstance(doc, dict) else doc
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            raise InputFileError(path, "a JSON manifest is a list of job objects, or {\"jobs\": [...]}")
    else:
        try:
            with open(path, newline="") as fh:
                rows = list(csv.DictReader(fh))
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise InputFileError(path, f"cannot be read as CSV ({exc})") from None
    if not rows:
        raise InputFileError(path, "has no jobs")
    jobs = [_job(kind, {k.strip(): v for k, v in row.items() if k}, base, f"{path} (job {k + 1})")
            for k, row in enumerate(rows)]
    return _check_names(jobs, path)


def fit_jobs(videos, *, frames: tuple | None = None) -> list:
    """``fit`` jobs for video files given on the command line (names from their stems)."""
    settings = {"frames": list(frames)} if frames else {}
    jobs = [Job("fit", Path(v).stem, {"video": str(Path(v).resolve())}, dict(settings)) for v in videos]
    return _check_names(jobs, "the command line")
