"""A Performance as an animated, blend-shaped mesh: what every export writes (docs/export.md).

The fitted face of frame t is ``R_t (I + sum_k e_tk B_k) + t_t`` (docs/fitting.md). That is exactly a
mesh with blend shapes: the base is the identity I, the shapes are the expression basis vectors B_k
and their weights are the coefficients e_tk. The head pose is the mesh node's transform. An identity
edit I^ is one more shape, ``identity_edit = I^ - I``, at weight 1. When the edit carried the
expressions over to I^ (B^_k, :mod:`workbench.transfer.expression_transfer`), the shapes are those, so
that the file at edit weight 1 is the edited performance exactly; dialled to 0 it is I with the
carried-over expressions (:attr:`Animation.edit_weight0_error` says how far that is from the fit).

Axes. The workbench's camera space is OpenCV's: x right, y down, z forward. glTF and USD cameras look
down -z with +y up. So the exports put the face in a world whose axes are the camera's with y and z
negated (:data:`CV_TO_GL`), and the camera at the origin: seen through the exported camera, the mesh
lies on the video frame.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["Animation", "CV_TO_GL", "UNITS", "animation"]

#: OpenCV camera axes (x right, y down, z forward) to glTF/USD camera axes (x right, y up, z backward).
CV_TO_GL = np.diag([1.0, -1.0, -1.0])
#: File units: how many of them make one millimetre.
UNITS = {"mm": 1.0, "cm": 0.1, "m": 0.001}


@dataclass
class Animation:
    """One Performance (a frame range of it), ready to write.

    Attributes
    ----------
    base : (N, 3) float
        The identity mesh I, in the file's unit, model frame.
    shapes : (S, N, 3) float
        Blend-shape displacements in the file's unit: the expression basis, then ``identity_edit``
        when there is an edit.
    shape_names : list of str
        S names.
    weights : (T, S) float
        Per frame: the expression coefficients, and 1 for the edit.
    rotation : (T, 3, 3) float
        Model-to-world rotation per frame (``CV_TO_GL @ R_t``).
    translation : (T, 3) float
        World translation per frame, file unit (``CV_TO_GL @ t_t``).
    valid : (T,) bool
        Whether the frame was fitted; an invalid frame holds the previous valid frame's pose and
        weights (the first valid frame's, before it).
    frames : (T,) int
        The video frame of each row.
    fps : float
    unit : str
        A key of :data:`UNITS`.
    focal : float
        Pixels.
    principal_point : (2,) float
        Pixels.
    image_size : (2,) int
        (width, height) pixels.
    triangles : (F, 3) int
    texcoords : (N, 2) float
        u right, v down from the top (glTF's convention; USD's ``st`` is ``(u, 1 - v)``).
    texture : (H, W, 3) uint8 or None
        The video's mean isomap, BGR.
    edit_weight0_error : float
        With an edit that carried the expressions over: the largest distance (mm) between the file at
        edit weight 0 and the fitted, unedited face, over the rows; 0 without one.
    """

    base: np.ndarray
    shapes: np.ndarray
    shape_names: list
    weights: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    valid: np.ndarray
    frames: np.ndarray
    fps: float
    unit: str
    focal: float
    principal_point: np.ndarray
    image_size: np.ndarray
    triangles: np.ndarray
    texcoords: np.ndarray
    texture: np.ndarray | None = None
    edit_weight0_error: float = 0.0

    @property
    def n_frames(self) -> int:
        return self.valid.shape[0]

    @property
    def times(self) -> np.ndarray:
        """(T,) seconds of each row: its video frame over the fps (the animation's key times), so that a
        tool that turns seconds into frames at the video's fps numbers them as the video does."""
        return self.frames / self.fps

    def to_world(self, t: int, local: np.ndarray) -> np.ndarray:
        """(N, 3) points of the model frame (file unit) posed as row ``t``, in the file's world (camera at
        the origin, y up, looking down -z)."""
        return local @ self.rotation[t].T + self.translation[t]

    def world_vertices(self, t: int) -> np.ndarray:
        """(N, 3) row ``t``'s mesh in the file's world."""
        return self.to_world(t, self.base + np.tensordot(self.weights[t], self.shapes, axes=1))

    def one_sided(self) -> "Animation":
        """The same animation with every weight in [0, 1]: each shape but ``identity_edit`` as two
        one-sided shapes, ``NAME+`` and ``NAME-``, scaled by the largest weight it reaches.

        Expression coefficients are signed and can exceed 1, while DCC tools keep blend-shape weights
        in [0, 1]: Blender's glTF importer (3.4) widens a shape key's slider range only to the
        animation's first value, so every later weight outside [0, 1] is clamped. The mesh of every
        frame is unchanged (the tests check it in Blender); the base stays the neutral identity.
        """
        names, shapes, cols = [], [], []
        for k, name in enumerate(self.shape_names):
            w = self.weights[:, k]
            if name == "identity_edit":
                names.append(name), shapes.append(self.shapes[k]), cols.append(w)
                continue
            for sign, tag in ((1.0, "+"), (-1.0, "-")):
                part = np.maximum(sign * w, 0.0)
                scale = float(part.max()) or 1.0
                names.append(name + tag), shapes.append(sign * scale * self.shapes[k]), cols.append(part / scale)
        return dataclasses.replace(self, shape_names=names, shapes=np.stack(shapes), weights=np.column_stack(cols))

    def yfov(self) -> float:
        """The camera's vertical field of view, radians."""
        return float(2.0 * np.arctan(0.5 * self.image_size[1] / self.focal))


def _held(valid: np.ndarray, *arrays: np.ndarray) -> list:
    """``arrays`` (T, ...) with each invalid row replaced by the previous valid row (the first valid one
    before it)."""
    last = np.maximum.accumulate(np.where(valid, np.arange(valid.size), -1))
    first = int(np.flatnonzero(valid)[0])
    src = np.where(last < 0, first, last)
    return [a[src] for a in arrays]


def animation(perf, *, edit=None, frames: tuple | None = None, unit: str = "mm", texture: np.ndarray | None = None,
              texcoords: np.ndarray) -> Animation:
    """The :class:`Animation` of ``perf`` (rows ``frames`` = (start, stop), default all).

    Parameters
    ----------
    perf : Performance
    edit : IdentityEdit, optional
        Adds the ``identity_edit`` shape (and its carried-over expressions).
    frames : (start, stop), optional
        Rows of ``perf`` (0 is its first frame).
    unit : {"mm", "cm", "m"}
        The file's length unit.
    texture : (H, W, 3) uint8, optional
        The mean isomap.
    texcoords : (N, 2) float
        The model's.

    Raises
    ------
    ValueError
        No valid frame in the range, or an unknown unit.
    """
    if unit not in UNITS:
        raise ValueError(f"unknown unit {unit!r}: one of {', '.join(UNITS)}")
    k = UNITS[unit]
    a, b = (0, perf.n_frames) if frames is None else (int(frames[0]), int(frames[1]))
    valid = perf.valid[a:b].copy()
    if not valid.any():
        raise ValueError(f"no fitted frame in rows {a}-{b}: nothing to export")
    E = perf.expression_basis.shape[0]
    names = list(perf.meta.get("expression_names") or [f"expression_{i:02d}" for i in range(E)])
    basis, base, err = perf.expression_basis, perf.identity_vertices, 0.0
    shapes, weights = [basis], [perf.expression[a:b]]
    if edit is not None:
        if edit.edited_expression_basis is not None:
            basis = shapes[0] = edit.edited_expression_basis
            moved = np.tensordot(perf.expression[a:b][valid], basis - perf.expression_basis, axes=1)
            err = float(np.linalg.norm(moved, axis=-1).max())
        shapes.append((edit.edited_identity_vertices - base)[None])
        weights.append(np.ones((b - a, 1)))
        names.append("identity_edit")
    R, t, W = _held(valid, perf.rotation[a:b], perf.translation[a:b], np.hstack(weights))
    fps = float(perf.meta.get("fps") or 25.0)
    return Animation(
        base=base * k, shapes=np.concatenate(shapes) * k, shape_names=names, weights=W,
        rotation=np.einsum("ij,tjk->tik", CV_TO_GL, R), translation=(t @ CV_TO_GL.T) * k, valid=valid,
        frames=np.arange(a, b) + perf.first_frame, fps=fps, unit=unit, focal=float(perf.focal),
        principal_point=np.asarray(perf.principal_point, float), image_size=np.asarray(perf.image_size, int),
        triangles=np.asarray(perf.triangles, np.int64), texcoords=np.asarray(texcoords, float), texture=texture,
        edit_weight0_error=err)

