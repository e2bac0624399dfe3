"""Exports of a fitted (and edited) performance into the field's tools: Blender and other DCC tools
(glTF, USD), ParaView (VTKHDF), pandas and spreadsheets (CSV, JSON). See docs/export.md.

>>> from workbench.export import FORMATS
>>> sorted(FORMATS)
['.csv', '.glb', '.json', '.usd', '.usda', '.usdc', '.vtkhdf']
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench import __version__
from workbench.core.errors import InputFileError
from workbench.export.animation import CV_TO_GL, UNITS, Animation, animation

__all__ = ["export", "ExportSummary", "FORMATS", "Animation", "animation", "CV_TO_GL", "UNITS", "mean_texture",
           "outputs_of"]

#: Suffix -> what it is.
FORMATS = {".glb": "glTF 2.0 binary: mesh, morph targets, animation, camera, texture (Blender, three.js)",
           ".usd": "USD crate (binary): UsdSkel blend shapes, time-sampled pose, camera",
           ".usda": "USD text: as .usd",
           ".usdc": "USD crate: as .usd",
           ".vtkhdf": "transient VTKHDF: one time step per frame, per-vertex arrays (ParaView)",
           ".csv": "per-frame pose and expression coefficients (pandas, spreadsheets)",
           ".json": "as .csv, as JSON columns and rows"}


@dataclass
class ExportSummary:
    """What an export wrote."""

    path: Path
    format: str
    frames: int = 0
    invalid_frames: list = field(default_factory=list)
    shapes: int = 0
    texture: str = ""
    edit_weight0_error: float = 0.0
    extra_files: list = field(default_factory=list)


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise InputFileError(path, f"unknown export format {suffix or '(no extension)'!r}: the extension picks "
                                   f"one of {', '.join(FORMATS)}")
    return suffix


def outputs_of(path: str | os.PathLike, *, texture: bool = True) -> list:
    """Every file ``export(path)`` writes: the file itself, and a USD's texture image beside it."""
    path = Path(path)
    if _suffix(path) in (".usd", ".usda", ".usdc") and texture:
        return [path, path.with_name(path.stem + ".isomap.png")]
    return [path]


def mean_texture(perf, video: str | os.PathLike, texcoords: np.ndarray, *, force: bool = False) -> np.ndarray:
    """(S, S, 3) uint8 BGR: the mean isomap of ``video`` under ``perf``, as the render makes it."""
    from workbench.fitting.performance import check_match
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import mean_isomap
    from workbench.video.io import open_frames

    src = open_frames(video)
    check_match(src, perf, force=force)
    settings = RenderSettings()
    iso = mean_isomap(src, perf.smoothed(settings.sigma_for(perf)), texcoords, settings.size_for(src.height))[0]
    return np.clip(np.round(iso), 0, 255).astype(np.uint8)


def export(perf, path: str | os.PathLike, *, edit=None, frames: tuple | None = None, unit: str = "mm",
           texture: bool | np.ndarray = True, video: str | os.PathLike | None = None, texcoords=None,
           force: bool = False) -> ExportSummary:
    """Write ``perf`` (and ``edit``) to ``path``, in the format its extension names (:data:`FORMATS`).

    Parameters
    ----------
    perf : Performance
    path : path-like
        Written atomically (with a USD's texture image beside it, ``NAME.isomap.png``).
    edit : IdentityEdit, optional
        The ``identity_edit`` blend shape (mesh formats), at weight 1.
    frames : (start, stop), optional
        Video frames ``start <= f < stop`` (default all the Performance covers; a ``stop`` past its end
        is its end).
    unit : {"mm", "cm", "m"}
        Length unit in the file (the workbench's is mm); the mesh formats record it (glTF: the scene's
        ``extras.unit``; USD: ``metersPerUnit``).
    texture : bool or (S, S, 3) uint8
        The mean isomap as the base colour: made from ``video`` (default the one the Performance
        names) when True; this image; or none.
    texcoords : (N, 2) float, optional
        Default the model's.
    force : bool
        Use a video that is not the Performance's own footage (as ``render --force``).

    Raises
    ------
    InputFileError
        An unknown extension (naming the known ones), frames outside the Performance or none of them
        fitted, a video that is not the Performance's footage.
    """
    from workbench.core.io import atomic_path

    path = Path(path)
    suffix = _suffix(path)
    first = perf.first_frame
    a, b = (0, perf.n_frames) if frames is None else (int(frames[0]) - first, min(int(frames[1]) - first,
                                                                                    perf.n_frames))
    if not (0 <= a < b):
        raise InputFileError(path, f"frames {frames[0]}-{frames[1] - 1} are not within the Performance's frames "
                                   f"{first}-{first + perf.n_frames - 1}")
    summary = ExportSummary(path, suffix, frames=b - a,
                            invalid_frames=[int(f) for f in np.flatnonzero(~perf.valid[a:b]) + a + first])
    if suffix in (".csv", ".json"):
        from workbench.export.table import pose_table, table_text

        with atomic_path(path) as tmp:
            tmp.write_text(table_text(pose_table(perf, frames=(a, b), unit=unit), suffix, unit=unit))
        return summary
    if texcoords is None:
        from workbench.model.sfm import load_model

        texcoords = load_model().texcoords
    image = None
    if isinstance(texture, np.ndarray):
        image, summary.texture = texture, "given"
    elif texture:
        source = video or perf.meta.get("video")
        if not source or not Path(source).is_file():
            raise InputFileError(path, f"the texture needs the video the Performance was fitted on ({source}), "
                                       f"which is not there: give --video, or --no-texture")
        image, summary.texture = mean_texture(perf, source, texcoords, force=force), f"mean isomap of {source}"
    try:
        anim = animation(perf, edit=edit, frames=(a, b), unit=unit, texture=image, texcoords=texcoords)
    except ValueError as exc:
        raise InputFileError(path, str(exc)) from None
    summary.shapes, summary.edit_weight0_error = len(anim.shape_names), anim.edit_weight0_error
    if suffix == ".glb":
        from workbench.export.gltf import write_gltf

        with atomic_path(path, suffix=".glb") as tmp:
            write_gltf(anim, tmp, generator=f"workbench {__version__}")
    elif suffix == ".vtkhdf":
        from workbench.export.vtkhdf import write_vtkhdf

        with atomic_path(path, suffix=".vtkhdf") as tmp:
            write_vtkhdf(anim, tmp)
    else:
        import cv2

        from workbench.export.usd import write_usd

        png = None
        if image is not None:
            png = outputs_of(path)[1]
            with atomic_path(png, suffix=".png") as tmp:
                if not cv2.imwrite(str(tmp), image):
                    raise OSError(f"{png}: the texture image could not be written")
            summary.extra_files.append(png)
        with atomic_path(path, suffix=suffix) as tmp:
            write_usd(anim, tmp, texture_file=None if png is None else f"./{png.name}")
    return summary
