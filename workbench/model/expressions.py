"""Expression bases: the SFM's 6 blendshapes and an extended, talking-face basis.

The SFM ships six emotion blendshapes (anger ... surprise). None of them opens
the jaw, closes one eye or raises one brow, so a talking face fits badly. The
extended basis adds twelve shapes built from the model itself: for each, a few
landmark vertices (handles) are displaced by a hand-chosen amount and other
landmark vertices and the mask boundary are held still; the displacement of
every other vertex is the biharmonic interpolation of those constraints
(``igl.harmonic(..., k=2)``), which is smooth and has no seams.

Each shape is an offset field ``(N, 3)`` in mm; a coefficient of 1 is a strong
but natural instance of the action (e.g. a 20 degree jaw opening).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from workbench.core.camera import rodrigues
from workbench.model.sfm import FaceModel

#: Names of the bases ``expression_basis`` accepts.
BASES = ("sfm", "extended")


@dataclass(frozen=True, eq=False)
class ExpressionBasis:
    """Linear expression model ``E = sum_k e_k * shapes[k]``.

    Attributes
    ----------
    name : str
    shapes : (E, N, 3) float
        Offsets from the neutral face, mm.
    names : tuple of str
    lower, upper : (E,) float
        Bounds of the coefficients.
    """

    name: str
    shapes: np.ndarray
    names: tuple
    lower: np.ndarray
    upper: np.ndarray

    @property
    def size(self) -> int:
        return self.shapes.shape[0]


def _biharmonic_offsets(V, F, handles: dict, fixed: np.ndarray) -> np.ndarray:
    """Smooth offset field with ``handles`` {vertex: (3,) offset} and ``fixed`` vertices at 0."""
    import igl

    hv = np.fromiter(handles.keys(), dtype=np.int64)
    fixed = np.setdiff1d(np.asarray(fixed, dtype=np.int64), hv)
    b = np.concatenate([hv, fixed])
    bc = np.zeros((b.size, 3))
    bc[: hv.size] = np.array(list(handles.values()), dtype=np.float64)
    return igl.harmonic(V, F, b, bc, 2)


def _extended_shapes(model: FaceModel) -> tuple[np.ndarray, tuple]:
    V, F, L = model.mean, model.triangles, model.landmark_to_vertex
    lm = lambda *idx: [int(L[i]) for i in idx if L[i] >= 0]  # noqa: E731
    boundary = model.boundary_loop
    yb = V[boundary, 1]
    brow_r, brow_l = lm(*range(17, 22)), lm(*range(22, 27))
    eye_r, eye_l = lm(*range(36, 42)), lm(*range(42, 48))
    nose = lm(*range(27, 36))
    upper_lip = lm(49, 50, 51, 52, 53, 61, 62, 63)
    lower_lip = lm(55, 56, 57, 58, 59, 65, 66, 67)
    corners = lm(48, 54)
    chin = lm(8)
    upper_face = brow_r + brow_l + eye_r + eye_l + nose
    shapes, names = [], []

    def add(name, handles, fixed):
        shapes.append(_biharmonic_offsets(V, F, handles, np.asarray(fixed)))
        names.append(name)

    # Jaw opening: the lower jaw rotates 20 degrees about a hinge axis (x) behind
    # the cheeks at ear height; the mouth corners follow half-way.
    pivot = np.array([0.0, 5.0, -95.0])
    Rj = rodrigues(np.array([np.radians(20.0), 0.0, 0.0]))
    jaw_handles = {}
    jaw_verts = lower_lip + chin + [int(v) for v in boundary[yb < -45.0]]
    jaw_verts += [int(v) for v in np.concatenate([model.contour_right, model.contour_left]) if V[v, 1] < -45.0]
    for v in set(jaw_verts):
        jaw_handles[v] = (V[v] - pivot) @ Rj.T + pivot - V[v]
    for v in corners:
        jaw_handles[v] = 0.5 * ((V[v] - pivot) @ Rj.T + pivot - V[v])
    add("jaw_open", jaw_handles, upper_face + upper_lip + [int(v) for v in boundary[yb > -25.0]])

    mouth_fixed = upper_face + chin + [int(v) for v in boundary]
    add("lips_part", {**{v: (0, 3.0, 0) for v in upper_lip}, **{v: (0, -3.0, 0) for v in lower_lip}},
        mouth_fixed + corners)
    mid_lip = lm(51, 57, 62, 66)
    sx = np.sign(V[corners, 0])
    add("lip_stretch", {v: (8.0 * s, 0, -2.0) for v, s in zip(corners, sx)}, mouth_fixed + mid_lip)
    pucker = {v: (-7.0 * s, 0, 1.0) for v, s in zip(corners, sx)}
    pucker.update({v: (0, 0, 7.0) for v in upper_lip + lower_lip})
    add("lip_pucker", pucker, mouth_fixed)
    add("mouth_corners_up", {v: (1.0 * s, 6.0, -2.0) for v, s in zip(corners, sx)}, mouth_fixed + mid_lip)
    add("mouth_corners_down", {v: (0, -6.0, 0) for v in corners}, mouth_fixed + mid_lip)

    lower_face = upper_lip + lower_lip + corners + chin + [int(v) for v in boundary]
    for side, (top, bottom) in (("right", ((37, 41), (38, 40))), ("left", ((43, 47), (44, 46)))):
        blink = {int(L[a]): 0.9 * (V[L[b]] - V[L[a]]) for a, b in (top, bottom)}
        add(f"blink_{side}", blink, lower_face + brow_r + brow_l + nose + eye_r + eye_l)
    for side, brow, other in (("right", brow_r, brow_l), ("left", brow_l, brow_r)):
        fixed = lower_face + eye_r + eye_l + nose + other
        add(f"brow_raise_{side}", {v: (0, 8.0, 0) for v in brow}, fixed)
        inward = -np.sign(V[brow[0], 0])
        add(f"brow_lower_{side}",
            {v: (3.0 * inward * (i / (len(brow) - 1)), -5.0, 0) for i, v in enumerate(brow)}, fixed)
    return np.stack(shapes), tuple(names)


@lru_cache(maxsize=4)
def _cached_basis(model: FaceModel, name: str) -> ExpressionBasis:
    sfm = model.blendshapes
    if name == "sfm":
        shapes, names = sfm, model.blendshape_names
        lower, upper = np.zeros(len(names)), np.full(len(names), 1.5)
    elif name == "extended":
        ext, ext_names = _extended_shapes(model)
        shapes = np.concatenate([sfm, ext])
        names = tuple(model.blendshape_names) + ext_names
        lower = np.zeros(len(names))
        upper = np.concatenate([np.full(len(sfm), 1.5), np.full(len(ext), 1.5)])
    else:
        raise ValueError(f"unknown expression basis {name!r}; choose one of {BASES}")
    shapes = np.ascontiguousarray(shapes)
    shapes.setflags(write=False)
    return ExpressionBasis(name=name, shapes=shapes, names=names, lower=lower, upper=upper)


def expression_basis(model: FaceModel, name: str = "extended") -> ExpressionBasis:
    """The expression basis ``name`` ("sfm": the 6 SFM blendshapes; "extended": those + 12 more)."""
    return _cached_basis(model, name)
