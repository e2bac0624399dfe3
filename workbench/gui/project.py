"""The editing session behind the window, and its project file (no Qt here).

A :class:`Session` holds what the user works on: the video, its
Performance, the strokes drawn on one frame (mapped to landmark groups as
soon as they are drawn), the identity edit made from them and its contour
refinements, the stage parameters, and an undo/redo history of
:class:`EditState` snapshots. Everything that takes long is split into a
pure *compute* function (safe to run in a worker thread: it reads the
session's immutable inputs and returns a result) and a quick *commit* on
the GUI thread, so no state is shared with a worker while it runs.

Project file (``.wbproj``, JSON, format ``workbench.gui_project``, version 1;
docs/gui.md): paths of the video and Performance, the stroke document, the
parameters, the current frame, the view settings, and the names of two
``.npz`` side files: the identity edit (the ``workbench.identity_edit``
format of docs/formats.md) and the cached mean isomap.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from workbench import __version__
from workbench.core.errors import FormatVersionError, InputFileError, WorkbenchError
from workbench.core.io import atomic_path, file_checksum, read_format_json, read_versioned_npz
from workbench.fitting.performance import Performance, check_match, load_performance
from workbench.model.landmarks import load_groups
from workbench.sketch.deform import WEIGHT
from workbench.sketch.sketch_edit import SketchEdit, map_strokes
from workbench.sketch.mapping import SIGMA
from workbench.sketch.strokes import Sketch, Stroke, check_sketch, parse_sketch, stroke_problem
from workbench.transfer.identity_edit import JAW_RELEASE_MM, IdentityEdit, edit_identity, load_identity_edit
from workbench.transfer.solvers import TransferWeights

PROJECT_FORMAT = "workbench.gui_project"
PROJECT_VERSION = 1
ISOMAP_FORMAT = "workbench.gui_mean_isomap"
ISOMAP_VERSION = 1
PROJECT_SUFFIX = ".wbproj"


@dataclass(frozen=True)
class Parameters:
    """The stage parameters the window's panel edits (defaults are the library's).

    Attributes
    ----------
    sigma, shape_weight : float
        Sketch mapping: emission width and eq. 7's shape-prior weight (face units).
    matcher : str
        Sketch-matcher plugin.
    method : {"dt", "biharmonic", "arap"}
        Transfer solver.
    ws, wr, wl : float
        Transfer weights w_s, w_r, w_l.
    jaw_release : float
        mm around an edited jaw point within which the mask boundary may move.
    mode : {"direct", "isomap"}
        Re-rendering mode (the on-the-fly frame and the video).
    background : {"warp", "none"}
        Background warp of the rendered video (the on-the-fly frame never warps).
    brush_px : float
        Width of the contour-erase brush, view pixels.
    """

    sigma: float = SIGMA
    shape_weight: float = WEIGHT
    matcher: str = "hmm"
    method: str = "dt"
    ws: float = 1.0
    wr: float = 0.1
    wl: float = 1.0
    jaw_release: float = JAW_RELEASE_MM
    mode: str = "direct"
    background: str = "warp"
    brush_px: float = 14.0

    @classmethod
    def from_json(cls, doc: dict) -> "Parameters":
        known = {f.name: f.type for f in fields(cls)}
        kw = {}
        for k, v in (doc or {}).items():
            if k in known:
                kw[k] = str(v) if known[k] == "str" else float(v)
        return cls(**kw)


@dataclass(frozen=True)
class EditState:
    """One step of the undo history: the strokes and the edit made so far.

    ``applied``: the parameters the edit was made with from exactly these strokes (None once the
    strokes changed), so a repeated Apply knows it has nothing to do.
    """

    sketch: Sketch
    edit: IdentityEdit | None = None
    label: str = ""
    applied: Parameters | None = None


def performance_candidates(video: str | os.PathLike) -> list[Path]:
    """Where a video's Performance file is looked for: beside it, then under ``out/gui/`` here.

    ``VIDEO.perf.npz`` beside the video is what ``workbench fit`` users name it;
    the second place is for videos in read-only folders (such as ``../shared``).
    """
    video = Path(video)
    return [video.with_suffix(".perf.npz"), Path("out") / "gui" / (video.stem + ".perf.npz")]


def find_performance(video: str | os.PathLike) -> Path | None:
    """The first existing Performance for ``video`` (see :func:`performance_candidates`) made from it."""
    video = Path(video)
    for p in performance_candidates(video):
        if p.is_file():
            try:
                perf = load_performance(p)
            except WorkbenchError:
                continue
            if Path(perf.meta.get("video", "")).name == video.name:
                return p
    return None


def fit_output_path(video: str | os.PathLike) -> Path:
    """Where a fit made in the window is saved: beside the video if that folder is writable, else out/gui/."""
    beside, fallback = performance_candidates(video)
    return beside if os.access(beside.parent, os.W_OK) else fallback


def most_frontal_frame(perf: Performance) -> int:
    """The trusted frame whose head pose is nearest frontal (smallest yaw^2 + pitch^2).

    Only frames whose landmarks are trusted (:attr:`Performance.trusted`): strokes drawn on a frame
    whose mouth points sit on the chin would map to the wrong groups. Any valid frame if none is.
    """
    from workbench.core.camera import head_angles

    valid = np.flatnonzero(perf.trusted) if perf.trusted.any() else np.flatnonzero(perf.valid)
    if valid.size == 0:
        return 0
    ang = np.array([head_angles(perf.rotation[t])[:2] for t in valid])
    return int(valid[np.argmin((ang**2).sum(axis=1))])


class Session:
    """A video, its fit and the edit being made (see the module docstring).

    Parameters
    ----------
    video : path-like
    performance : Performance
    performance_path : path-like
    model : FaceModel, optional
        Loaded on first need.
    """

    def __init__(self, video, performance: Performance, performance_path, *, model=None, force: bool = False):
        from workbench.video.io import open_frames

        self.video = Path(video)
        self.source = open_frames(self.video)
        self.perf = performance
        self.performance_path = Path(performance_path)
        self.performance_checksum = file_checksum(self.performance_path)
        self._model = model
        self.groups = load_groups()
        # The rule render and show apply: the frame size, the frame count and the footage itself.
        self.first_frame = check_match(self.source, performance, force=force)
        self.params = Parameters()
        self.frame = most_frontal_frame(performance)
        self.state = EditState(Sketch(self.frame, tuple(int(v) for v in performance.image_size)))
        self.mapping: SketchEdit | None = None
        self.undo_stack: list[EditState] = []
        self.redo_stack: list[EditState] = []
        self.mean_isomap: tuple | None = None  # (mean (S, S, 3) float32, seen (S, S) bool)
        self.rendered: Path | None = None
        self.project_path: Path | None = None
        self.view: dict = {}  # the window's view settings, kept for the project file

    # -- basic accessors -----------------------------------------------------------------------

    @property
    def model(self):
        if self._model is None:
            from workbench.model.sfm import load_model

            self._model = load_model()
        return self._model

    @property
    def sketch(self) -> Sketch:
        return self.state.sketch

    @property
    def edit(self) -> IdentityEdit | None:
        return self.state.edit

    @property
    def fps(self) -> float:
        return float(self.perf.meta.get("fps") or self.source.fps or 30.0)

    def frame_status(self, t: int) -> str:
        """"fitted (confidence 0.87)", or why frame t has no fit or is not trusted."""
        return self.perf.untrusted_reason(t) or f"fitted (confidence {self.perf.confidence[t]:.2f})"

    # -- history ---------------------------------------------------------------------------------

    def _push(self, state: EditState) -> None:
        self.undo_stack.append(self.state)
        self.redo_stack.clear()
        self.state = state
        self.remap()

    def undo(self) -> str | None:
        """Step back; returns the label of the undone step (None if nothing to undo)."""
        if not self.undo_stack:
            return None
        self.redo_stack.append(self.state)
        label = self.state.label
        self.state = self.undo_stack.pop()
        self.remap()
        return label

    def redo(self) -> str | None:
        """Step forward again; returns the label of the redone step."""
        if not self.redo_stack:
            return None
        self.undo_stack.append(self.state)
        self.state = self.redo_stack.pop()
        self.remap()
        return self.state.label

    # -- strokes ---------------------------------------------------------------------------------

    def add_stroke(self, points: np.ndarray, times: np.ndarray | None = None, frame: int | None = None) -> None:
        """Append a stroke drawn on ``frame`` (default the current one) and map all strokes again.

        Strokes belong to one frame: drawing on another frame starts a new sketch there (undoable).
        """
        frame = self.frame if frame is None else int(frame)
        pts = np.asarray(points, float).reshape(-1, 2)
        times = None if times is None else np.asarray(times, float)
        stroke = Stroke(pts, times, stroke_problem(pts, self.sketch.image_size))
        old = self.sketch.strokes if frame == self.sketch.frame else ()
        self._push_sketch(Sketch(frame, self.sketch.image_size, old + (stroke,)), "stroke")

    def _push_sketch(self, sketch: Sketch, label: str) -> None:
        self._push(replace(self.state, sketch=sketch, label=label, applied=None))

    def clear_strokes(self) -> None:
        self._push_sketch(Sketch(self.sketch.frame, self.sketch.image_size), "clear strokes")

    def set_sketch(self, sketch: Sketch, path: str | os.PathLike = "<strokes>") -> None:
        """Replace the strokes by a loaded stroke file (undoable)."""
        check_sketch(sketch, self.perf, path)
        self._push_sketch(sketch, "load strokes")

    def set_params(self, params: Parameters) -> None:
        """New stage parameters (not part of the history); the strokes are mapped again."""
        self.params = params
        self.remap()

    def remap(self) -> SketchEdit | None:
        """Map the current strokes (HMM over all of them, in drawing order); None without strokes or fit."""
        sk = self.sketch
        if not sk.strokes or not self.perf.valid[sk.frame]:
            self.mapping = None
            return None
        self.mapping = map_strokes(self.perf, sk, matcher=self.params.matcher, sigma=self.params.sigma,
                                   weight=self.params.shape_weight, groups=self.groups,
                                   performance_checksum=self.performance_checksum)
        return self.mapping

    def stroke_labels(self) -> list[tuple[str | None, str]]:
        """Per stroke: (group name or None, reason it was rejected or "")."""
        if self.mapping is None:
            why = "" if self.perf.valid[self.sketch.frame] else f"frame {self.sketch.frame} has no fit"
            return [(None, s.problem or why) for s in self.sketch.strokes]
        names = self.groups.names
        return [(None if m.group is None else names[m.group], m.reason) for m in self.mapping.matches]

    # -- apply (transfer) ------------------------------------------------------------------------

    def apply_inputs(self) -> dict:
        """Everything :func:`compute_apply` needs, taken on the GUI thread."""
        if self.mapping is None:
            raise WorkbenchError("draw strokes on a fitted frame first")
        if not self.mapping.edited.any():
            raise WorkbenchError("no stroke maps to a landmark group: nothing to apply")
        return dict(perf=self.perf, mapping=self.mapping, params=self.params, boundary=self.model.boundary_loop,
                    previous=self.edit, meta={"performance_checksum": self.performance_checksum,
                                              "performance": str(self.performance_path.resolve()), "sketch": None})

    def commit_edit(self, edit: IdentityEdit, label: str, applied: Parameters | None = None) -> None:
        """A new edit (undoable). ``applied``: the parameters of an Apply that made it from these strokes."""
        self._push(replace(self.state, edit=edit, label=label, applied=applied or self.state.applied))

    @property
    def is_applied(self) -> bool:
        """Whether the edit already comes from the current strokes with the current parameters."""
        return self.state.applied is not None and self.state.applied == self.params

    # -- files -----------------------------------------------------------------------------------

    def save(self, path: str | os.PathLike) -> Path:
        """Write the project file and its side files (see the module docstring and docs/gui.md)."""
        path = Path(path)
        if path.suffix != PROJECT_SUFFIX:
            path = path.with_name(path.name + PROJECT_SUFFIX)
        side_edit = path.with_suffix(".edit.npz")
        side_iso = path.with_suffix(".isomap.npz")
        if self.edit is not None:
            self.edit.save(side_edit)
        if self.mean_isomap is not None:
            save_mean_isomap(side_iso, *self.mean_isomap, self.performance_checksum)

        def rel(p):
            if p is None:
                return None
            p = Path(p).resolve()
            try:
                return os.path.relpath(p, path.parent.resolve())
            except ValueError:  # another drive (Windows)
                return str(p)

        doc = {
            "format": PROJECT_FORMAT,
            "version": PROJECT_VERSION,
            "software": __version__,
            "video": rel(self.video),
            "performance": rel(self.performance_path),
            "performance_checksum": self.performance_checksum,
            "frame": int(self.frame),
            "strokes": self.sketch.to_json(),
            "parameters": asdict(self.params),
            "edit": side_edit.name if self.edit is not None else None,
            "applied": self.is_applied,
            "mean_isomap": side_iso.name if self.mean_isomap is not None else None,
            "rendered": rel(self.rendered),
            "view": self.view,
        }
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(doc, indent=1))
        self.project_path = path
        return path


def save_mean_isomap(path, mean: np.ndarray, seen: np.ndarray, performance_checksum: str) -> None:
    """The cached mean isomap side file: ``mean`` (S, S, 3) float32 BGR, ``seen`` (S, S) bool, ``meta``."""
    meta = {"format": ISOMAP_FORMAT, "version": ISOMAP_VERSION, "software": __version__,
            "performance_checksum": performance_checksum}
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(meta)), mean=np.asarray(mean, np.float32),
                                seen=np.asarray(seen, bool))


def load_mean_isomap(path, performance_checksum: str) -> tuple:
    data, meta = read_versioned_npz(path, ISOMAP_FORMAT, ISOMAP_VERSION, "mean-isomap", ("mean", "seen"))
    if meta.get("performance_checksum") != performance_checksum:
        raise FormatVersionError(path, "was made for another Performance file")
    return data["mean"], data["seen"]


def read_project(path: str | os.PathLike) -> dict:
    """Read and check a project file; returns the document with its paths resolved (absolute)."""
    path = Path(path)
    doc = read_format_json(path, PROJECT_FORMAT, PROJECT_VERSION, "project file")
    for key in ("video", "performance"):
        if not isinstance(doc.get(key), str):
            raise InputFileError(path, f"needs a '{key}' path")
    base = path.resolve().parent
    for key in ("video", "performance", "edit", "mean_isomap", "rendered"):
        if doc.get(key):
            doc[key] = str((base / doc[key]).resolve())
    return doc


def open_project(path: str | os.PathLike, *, force: bool = False) -> Session:
    """Rebuild the session a project file describes (strokes, edit, parameters, frame, view settings).

    The video must be the footage the Performance was fitted on (``force`` makes that a warning), the
    Performance must be the file the project was saved with, and the strokes and the edit must fit it.
    """
    path = Path(path)
    doc = read_project(path)
    perf_path = Path(doc["performance"])
    perf = load_performance(perf_path)
    s = Session(doc["video"], perf, perf_path, force=force)
    if doc.get("performance_checksum") and doc["performance_checksum"] != s.performance_checksum:
        raise FormatVersionError(perf_path, f"has changed since {path} was saved (checksum "
                                            f"{s.performance_checksum}, the project expects "
                                            f"{doc['performance_checksum']})")
    s.params = Parameters.from_json(doc.get("parameters", {}))
    edit = None
    if doc.get("edit"):
        edit = load_identity_edit(doc["edit"], performance_checksum=s.performance_checksum, model=s.model)
    sketch = parse_sketch(doc["strokes"], path) if doc.get("strokes") else s.sketch
    check_sketch(sketch, perf, path)
    s.state = EditState(sketch, edit, "open", s.params if (edit is not None and doc.get("applied")) else None)
    if doc.get("mean_isomap") and Path(doc["mean_isomap"]).is_file():
        s.mean_isomap = load_mean_isomap(doc["mean_isomap"], s.performance_checksum)
    s.frame = int(np.clip(int(doc.get("frame", s.frame)), 0, perf.n_frames - 1))
    s.rendered = Path(doc["rendered"]) if doc.get("rendered") else None
    s.view = dict(doc.get("view") or {})
    s.project_path = path
    s.remap()
    return s


# -- the long computations (worker threads; pure functions of their inputs) ----------------------------


def compute_apply(perf: Performance, mapping: SketchEdit, params: Parameters, boundary: np.ndarray,
                  previous: IdentityEdit | None, meta: dict) -> IdentityEdit:
    """The identity edit of a sketch mapping with the window's parameters
    (:func:`workbench.transfer.identity_edit.edit_identity`, as ``workbench edit`` makes it); the contour
    refinements of ``previous`` are kept."""
    return edit_identity(perf, mapping, boundary, method=params.method,
                         weights=TransferWeights(smooth=params.ws, identity=params.wr, landmark=params.wl),
                         jaw_release_mm=params.jaw_release, previous=previous, meta=meta)


def compute_refine(edit: IdentityEdit, camera, lines: list, erase: dict, stroke: np.ndarray) -> IdentityEdit:
    """One contour refinement (:func:`workbench.contours.refinement.refine`)."""
    from workbench.contours.refinement import refine

    return refine(edit, camera, lines, erase, stroke)


def compute_mean_isomap(video, perf: Performance, texcoords: np.ndarray, size: int) -> tuple:
    """The video's mean isomap and seen mask (:func:`workbench.render.video_render.mean_isomap`).

    Opens its own frame source, so it never shares a decoder with the GUI thread.
    """
    from workbench.render.video_render import mean_isomap
    from workbench.video.io import open_frames

    return mean_isomap(open_frames(video), perf, texcoords, size)
