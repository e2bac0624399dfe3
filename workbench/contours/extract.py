"""Line extraction on a triangle mesh for a camera: occluding, silhouette, suggestive, boundary, feature lines.

Every line is a :class:`Polyline` of points on the surface: each point has
its 3D position (model frame, mm), its pixel position, the face it lies in
and its barycentric coordinates in that face.

Lines and how they are found
----------------------------
occluding
    Zero set of ``g = n . v`` (vertex normals ``n``, unit view vectors ``v``
    from the camera to each vertex), ``g`` linear inside each face. A face
    whose vertices change sign holds one segment between the zero crossings of
    its two sign-changing edges (linear interpolation of ``g`` along each
    edge). Segments are chained through their shared edges, which gives
    smooth curves across faces, not jagged chains of mesh edges.
suggestive (DeCarlo et al. 2003)
    Zero set of the radial curvature ``kappa_r = k1 cos^2(phi) + k2 sin^2(phi)``
    (``phi`` between ``w``, the view vector towards the camera projected to the
    tangent plane, and the first principal direction; ``k1, k2`` from
    ``igl.principal_curvature``, positive for convex), kept on front-facing
    faces where ``D_w kappa_r / |w| > threshold / L^2`` (``L`` the mesh's
    bounding-box diagonal, so ``threshold`` is dimensionless and does not
    depend on the mesh's scale). ``D_w kappa_r`` is the face gradient of the
    piecewise-linear ``kappa_r`` dotted with the face's ``w``. Chained like the
    occluding contours, through faces that pass the test only.
boundary
    Every boundary loop (edges with one face) of the mesh, through its vertices.
silhouette
    The outline of the projected mesh: those visible occluding-contour and
    boundary points that have a background pixel of the rendered mask within
    ``silhouette_px`` (1.5) pixels on one side of the line (sampled at 0.5, 1
    and 1.5 px along the line's 2D normal). Background is the empty space
    around the mask and enclosed empty regions of at least 0.5 % of the image
    (the hole of a torus, not the slit between a face mesh's lips). Runs of
    either state shorter than the minimum fragment length are absorbed by
    their neighbours. The silhouette points are then put in the order of the
    mask's border loops (each border pixel takes a point within 2.5 px,
    staying on one line while it can), so that each loop of the outline is one
    polyline, closed when fully covered, and a stretch where a contour and the
    boundary run side by side is drawn once. Sharp creases are not contours
    here (normals are interpolated): their part of the outline is missing.
feature
    Given vertex chains (e.g. the landmark groups), the straight 3D segments
    between consecutive vertices sampled every ``step_px`` pixels and snapped
    to the closest surface point.

Hidden-line removal
-------------------
All lines are sampled at least every ``step_px`` (2) pixels and a point is
kept when it lies inside the image and is not behind the rendered mesh: no
triangle outside the point's own surface patch (the triangles with a vertex
equal or adjacent to a vertex of the point's triangle) covers the point's
exact image position at a depth nearer than the point's by more than
``depth_tol`` (0.2 %) of the mesh's bounding-box diagonal. Polylines are
split where they become hidden (a closed line cut open keeps its two
visible ends as one piece).

Two implementations (``Scene(visibility=...)``):

``"ray"`` (default)
    The depth test is exact at the point: the triangles are binned on an
    8-px grid of the image and those containing the point give their
    perspective-correct depth there, what the z-buffer of
    :func:`workbench.render.raster.rasterize` holds at a pixel centred on the
    point, without the layer of the patch (which the contour lies on).
``"zbuffer"``
    The z-buffer of the rasterized mesh, read at the pixel nearest the point
    and, for occluding contours, at the pixels 1 and 2 px on the contour's
    front side (opposite the projected normal); a sample passes when it is
    empty, not nearer than the point by more than the tolerance, or shows a
    triangle of the point's patch. Pixel sampling is unreliable where the
    surface is nearly parallel to the view, i.e. along every occluding
    contour: at the sides of the SFM face the surface one pixel inside the
    contour is 10-25 mm nearer than the contour and several rings of
    triangles away, so visible stretches of contour and boundary are lost
    (gaps in the outline). Kept for comparison.

The rendered mask (z-buffer coverage) defines the silhouette in both.

Clean-up
--------
:func:`remove_short` drops fragments shorter than 1.5 % of the image
diagonal (the edge-map preprocessing of Zitnick & Dollar 2014 that the paper
applies: short edge fragments are noise). Smoothing, their other step, is
not applied: the lines are already smooth (zero crossings interpolated
inside faces), and moving the points would detach ``points2d`` from the
surface points that ``faces``/``bary`` name.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from workbench.core.camera import R_FRONTAL
from workbench.core.cache import digest, per_mesh
from workbench.render.raster import Raster, rasterize

#: The kinds of line (the order of :func:`extract_contours`'s output).
KINDS = ("silhouette", "occluding", "suggestive", "boundary", "feature")

#: Default dimensionless threshold of the suggestive-contour derivative test, ``D_w kappa_r / |w| * L^2``.
SUGGESTIVE_THRESHOLD = 200.0

#: Default minimum polyline length, as a fraction of the image diagonal.
MIN_LENGTH_FRACTION = 0.015


def _rot_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_x(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _normalize(a: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    return a / np.where(n > 0, n, 1.0)


# ---------------------------------------------------------------------------------------------------------------
# Camera


@dataclass
class Camera:
    """A perspective (``f``) or orthographic (``scale``) camera in the workbench's OpenCV convention.

    A model point ``v`` is at ``X = R v + t`` in camera space (x right, y
    down, z forward) and lands on pixel ``f X_xy / X_z + c`` (perspective) or
    ``scale X_xy + c`` (orthographic); pixel centres are at integers.

    Attributes
    ----------
    R : (3, 3) float
    t : (3,) float
        mm.
    width, height : int
        Image size in pixels.
    f : float, optional
        Focal length in pixels (perspective camera).
    c : (2,) float, optional
        Principal point; default the image centre ``((w - 1) / 2, (h - 1) / 2)``.
    scale : float, optional
        Pixels per mm (orthographic camera); give either ``f`` or ``scale``.
    """

    R: np.ndarray
    t: np.ndarray
    width: int
    height: int
    f: float | None = None
    c: np.ndarray | None = None
    scale: float | None = None

    def __post_init__(self):
        self.R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=np.float64).reshape(3)
        self.width, self.height = int(self.width), int(self.height)
        if (self.f is None) == (self.scale is None):
            raise ValueError("give exactly one of f (perspective) or scale (orthographic)")
        if self.f is not None:
            self.f = float(self.f)
        if self.scale is not None:
            self.scale = float(self.scale)
        if self.c is None:
            self.c = np.array([(self.width - 1) / 2.0, (self.height - 1) / 2.0])
        self.c = np.asarray(self.c, dtype=np.float64).reshape(2)

    @property
    def orthographic(self) -> bool:
        return self.scale is not None

    def to_camera(self, V: np.ndarray) -> np.ndarray:
        """Camera-space coordinates ``R v + t`` of (..., 3) points."""
        return np.asarray(V, dtype=np.float64) @ self.R.T + self.t

    def project(self, V: np.ndarray) -> np.ndarray:
        """Pixel coordinates (..., 2) of model points (..., 3)."""
        X = self.to_camera(V)
        if self.orthographic:
            return self.scale * X[..., :2] + self.c
        return self.f * X[..., :2] / X[..., 2:3] + self.c

    @property
    def eye(self) -> np.ndarray:
        """Centre of projection in the model frame (perspective cameras)."""
        return -self.R.T @ self.t

    @property
    def view_axis(self) -> np.ndarray:
        """Unit direction the camera looks along, in the model frame."""
        return self.R[2].copy()

    def view_dirs(self, V: np.ndarray) -> np.ndarray:
        """Unit vectors (..., 3) from the camera to the points (orthographic: the view axis everywhere)."""
        V = np.asarray(V, dtype=np.float64)
        if self.orthographic:
            return np.broadcast_to(self.view_axis, V.shape).copy()
        return _normalize(V - self.eye)

    def pixel_size(self, V: np.ndarray) -> np.ndarray:
        """Size in mm of one pixel at the points' depth, shape (...,)."""
        V = np.asarray(V, dtype=np.float64)
        if self.orthographic:
            return np.full(V.shape[:-1], 1.0 / self.scale)
        return self.to_camera(V)[..., 2] / self.f

    def to_dict(self) -> dict:
        """JSON-ready description (``R``, ``t``, ``f`` or ``scale``, ``c``, image size)."""
        d = {"projection": "orthographic" if self.orthographic else "perspective",
             "R": self.R.tolist(), "t": self.t.tolist(), "c": self.c.tolist(),
             "width": self.width, "height": self.height}
        d["scale" if self.orthographic else "f"] = self.scale if self.orthographic else self.f
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        return cls(R=d["R"], t=d["t"], width=d["width"], height=d["height"], f=d.get("f"), c=d.get("c"),
                   scale=d.get("scale"))

    @classmethod
    def look_at(cls, V: np.ndarray, yaw_deg: float = 0.0, pitch_deg: float = 0.0, width: int = 800,
                height: int = 800, *, orthographic: bool = False, fov_deg: float = 20.0,
                distance: float | None = None, margin: float = 0.05) -> "Camera":
        """A camera that frames the mesh ``V`` seen from the viewpoint ``(yaw, pitch)``.

        The model frame is the SFM's (x from the subject's right to left, i.e.
        image left to right in a frontal view, y up, z towards the viewer); the
        frontal view is ``R = diag(1, -1, -1)``. The view is that of the head
        turned by ``yaw`` (towards the image's right positive) and pitched by
        ``pitch`` (chin up positive) in front of a frontal camera:
        ``R = R_FRONTAL @ Ry(yaw) @ Rx(pitch)``, so that
        :func:`workbench.core.camera.head_angles` reads ``(yaw, pitch, 0)``
        back. Equivalently the camera orbits the head by ``-yaw``.

        Parameters
        ----------
        V : (N, 3) float
        yaw_deg, pitch_deg : float
        width, height : int
        orthographic : bool
            Orthographic camera (``scale`` px/mm) instead of perspective.
        fov_deg : float
            Horizontal field of view of the perspective camera; the distance is
            chosen so that the mesh fills the image up to ``margin``.
        distance : float, optional
            Distance (mm) from the camera to the centre of the mesh's box
            instead; the focal length is then chosen to frame the mesh.
        margin : float
            Fraction of the half-image left free on each side.
        """
        V = np.asarray(V, dtype=np.float64)
        R = R_FRONTAL @ _rot_y(yaw_deg) @ _rot_x(pitch_deg)
        Y = V @ R.T
        m = (Y.min(0) + Y.max(0)) / 2
        Y = Y - m
        hw, hh = width / 2.0 * (1 - margin), height / 2.0 * (1 - margin)
        ext = float(np.linalg.norm(V.max(0) - V.min(0)))
        if orthographic:
            sx = hw / max(np.abs(Y[:, 0]).max(), 1e-9)
            sy = hh / max(np.abs(Y[:, 1]).max(), 1e-9)
            d = ext if distance is None else float(distance)
            return cls(R=R, t=-m + [0, 0, d], width=width, height=height, scale=min(sx, sy))
        if distance is None:
            f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
            need = np.maximum(f * np.abs(Y[:, 0]) / hw, f * np.abs(Y[:, 1]) / hh) - Y[:, 2]
            d = float(need.max())
        else:
            d = float(distance)
            Z = Y[:, 2] + d
            if np.any(Z <= 0):
                raise ValueError(f"distance {d} puts part of the mesh behind the camera")
            f = float(min((hw * Z / np.maximum(np.abs(Y[:, 0]), 1e-9)).min(),
                          (hh * Z / np.maximum(np.abs(Y[:, 1]), 1e-9)).min()))
        return cls(R=R, t=-m + [0, 0, d], width=width, height=height, f=f)


# ---------------------------------------------------------------------------------------------------------------
# Polyline


@dataclass
class Polyline:
    """One line of the drawing: points on the surface, in order (closed lines repeat the first point last).

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    points3d : (n, 3) float
        Model-frame points (mm).
    points2d : (n, 2) float
        Pixel positions.
    faces : (n,) int
        Face (index into ``F``) of each point.
    bary : (n, 3) float
        Barycentric coordinates of each point in its face: ``points3d[i] =
        bary[i] @ V[F[faces[i]]]``.
    name : str
        Optional label (the vertex chain's name for feature lines).
    """

    kind: str
    points3d: np.ndarray
    points2d: np.ndarray
    faces: np.ndarray
    bary: np.ndarray
    name: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown polyline kind {self.kind!r} (one of {', '.join(KINDS)})")
        self.points3d = np.asarray(self.points3d, dtype=np.float64).reshape(-1, 3)
        self.points2d = np.asarray(self.points2d, dtype=np.float64).reshape(-1, 2)
        self.faces = np.asarray(self.faces, dtype=np.int64).reshape(-1)
        self.bary = np.asarray(self.bary, dtype=np.float64).reshape(-1, 3)
        n = len(self.points2d)
        if not (len(self.points3d) == len(self.faces) == len(self.bary) == n):
            raise ValueError("points3d, points2d, faces and bary must have one row per point")

    def __len__(self) -> int:
        return len(self.points2d)

    @property
    def length_px(self) -> float:
        """Length of the 2D polyline in pixels."""
        if len(self) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.points2d, axis=0), axis=1).sum())

    def take(self, idx, kind: str | None = None) -> "Polyline":
        """The points ``idx`` (slice or index array) as a new polyline, optionally of another kind."""
        return Polyline(kind or self.kind, self.points3d[idx], self.points2d[idx], self.faces[idx],
                        self.bary[idx], self.name)

    def reversed(self) -> "Polyline":
        return self.take(slice(None, None, -1))


def _concat(a: Polyline, b: Polyline, kind: str) -> Polyline:
    return Polyline(kind, np.vstack([a.points3d, b.points3d]), np.vstack([a.points2d, b.points2d]),
                    np.concatenate([a.faces, b.faces]), np.vstack([a.bary, b.bary]), a.name or b.name)


# ---------------------------------------------------------------------------------------------------------------
# Exact point-occlusion queries (numba)

#: Cell size (px) of the grid that bins projected triangles for :meth:`Scene.occluder_depth`.
GRID_CELL = 8


@numba.njit(cache=True)
def _bin_triangles(uv, zr, F, cs, gw, gh, width, height):  # pragma: no cover - compiled
    nf = F.shape[0]
    lo = np.empty((nf, 4), np.int64)
    count = np.zeros(gw * gh + 1, np.int64)
    for f in range(nf):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        lo[f, 0] = -1
        if not (zr[a] > 0.0 and zr[b] > 0.0 and zr[c] > 0.0):
            continue
        xmin = min(uv[a, 0], uv[b, 0], uv[c, 0])
        xmax = max(uv[a, 0], uv[b, 0], uv[c, 0])
        ymin = min(uv[a, 1], uv[b, 1], uv[c, 1])
        ymax = max(uv[a, 1], uv[b, 1], uv[c, 1])
        if not (np.isfinite(xmin) and np.isfinite(xmax) and np.isfinite(ymin) and np.isfinite(ymax)):
            continue
        if xmax < -0.5 or ymax < -0.5 or xmin > width or ymin > height:
            continue
        i0 = min(max(int(np.floor((xmin + 0.5) / cs)), 0), gw - 1)
        i1 = min(max(int(np.floor((xmax + 0.5) / cs)), 0), gw - 1)
        j0 = min(max(int(np.floor((ymin + 0.5) / cs)), 0), gh - 1)
        j1 = min(max(int(np.floor((ymax + 0.5) / cs)), 0), gh - 1)
        lo[f, 0], lo[f, 1], lo[f, 2], lo[f, 3] = i0, i1, j0, j1
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                count[j * gw + i + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    items = np.empty(start[-1], np.int64)
    for f in range(nf):
        if lo[f, 0] < 0:
            continue
        for j in range(lo[f, 2], lo[f, 3] + 1):
            for i in range(lo[f, 0], lo[f, 1] + 1):
                k = j * gw + i
                items[fill[k]] = f
                fill[k] += 1
    return start, items


@numba.njit(cache=True)
def _occluder_depth(q, faces, uv, zr, F, cs, gw, gh, start, items, indptr, nbr, out):  # pragma: no cover - compiled
    for n in range(q.shape[0]):
        px, py = q[n, 0], q[n, 1]
        i = int(np.floor((px + 0.5) / cs))
        j = int(np.floor((py + 0.5) / cs))
        if i < 0 or j < 0 or i >= gw or j >= gh:
            continue
        f = faces[n]
        best = np.inf
        k = j * gw + i
        for s in range(start[k], start[k + 1]):
            g = items[s]
            # the point's own patch: g has a vertex equal or adjacent to one of f's
            near = False
            for a in range(3):
                va = F[f, a]
                for t in range(indptr[va], indptr[va + 1]):
                    u = nbr[t]
                    if u == F[g, 0] or u == F[g, 1] or u == F[g, 2]:
                        near = True
                        break
                if near:
                    break
            if near:
                continue
            a0, a1, a2 = F[g, 0], F[g, 1], F[g, 2]
            ax, ay, bx, by, cx, cy = uv[a0, 0], uv[a0, 1], uv[a1, 0], uv[a1, 1], uv[a2, 0], uv[a2, 1]
            area = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
            if area == 0.0 or not np.isfinite(area):
                continue
            w0 = ((cx - bx) * (py - by) - (cy - by) * (px - bx)) / area
            w1 = ((ax - cx) * (py - cy) - (ay - cy) * (px - cx)) / area
            w2 = 1.0 - w0 - w1
            if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                continue
            z = 1.0 / (w0 / zr[a0] + w1 / zr[a1] + w2 / zr[a2])
            if z < best:
                best = z
        out[n] = best


# ---------------------------------------------------------------------------------------------------------------
# Scene: everything the extractors share for one mesh and camera


def _principal_curvature(V: np.ndarray, F: np.ndarray, radius: int, digests: tuple | None = None) -> tuple:
    """``(k1, k2, d1)`` of a mesh (see :attr:`Scene.curvature`), cached (:func:`workbench.core.cache.per_mesh`)."""
    import igl

    def compute():
        out = igl.principal_curvature(V, F, radius=radius)
        d1, _d2, k1, k2 = (np.asarray(x, dtype=np.float64) for x in out[:4])
        k1, k2 = k1.copy(), k2.copy()
        bad = np.asarray(out[4], dtype=np.int64) if len(out) > 4 else np.zeros(0, np.int64)
        if bad.size:
            k1[bad] = np.nan
            k2[bad] = np.nan
        return k1, k2, d1

    return per_mesh(f"curvature{int(radius)}", digests or (digest(V), digest(F)), compute)


def _near_keys(F: np.ndarray, n: int, key: str) -> np.ndarray:
    """Sorted keys ``a * n + b`` of vertex pairs that are equal or joined by an edge (cached per ``F``)."""
    def compute():
        E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        keys = np.concatenate([E[:, 0] * n + E[:, 1], E[:, 1] * n + E[:, 0], np.arange(n) * (n + 1)])
        return np.unique(keys)

    return per_mesh(f"near{n}", (key,), compute)


class Scene:
    """A mesh seen by a camera: projections, normals, z-buffer and curvature, computed once for all line kinds.

    Parameters
    ----------
    V : (N, 3) float
    F : (F, 3) int
        Counter-clockwise seen from outside (outward normals).
    cam : Camera
    depth_tol : float
        Depth tolerance of the hidden-line test, relative to the mesh's bounding-box diagonal.
    curvature_radius : int
        ``radius`` of ``igl.principal_curvature`` (neighbourhood in rings of vertices).
    min_hole_fraction : float
        Enclosed empty regions of the mask at least this fraction of the image are background (silhouette).
    visibility : {"ray", "zbuffer"}
        Hidden-line test (module docstring).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, cam: Camera, *, depth_tol: float = 0.002,
                 curvature_radius: int = 5, min_hole_fraction: float = 0.005, visibility: str = "ray"):
        import igl

        if visibility not in ("ray", "zbuffer"):
            raise ValueError(f"visibility must be 'ray' or 'zbuffer', got {visibility!r}")
        self.visibility = visibility

        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        if self.V.ndim != 2 or self.V.shape[1] != 3 or self.F.ndim != 2 or self.F.shape[1] != 3:
            raise ValueError(f"V must be (N, 3) and F (F, 3), got {self.V.shape} and {self.F.shape}")
        self.cam = cam
        self.min_hole_fraction = float(min_hole_fraction)
        #: Fragments shorter than this are noise (see :func:`remove_short`).
        self.min_length_px = MIN_LENGTH_FRACTION * float(np.hypot(cam.width, cam.height))
        self.curvature_radius = int(curvature_radius)
        self.diag = float(np.linalg.norm(self.V.max(0) - self.V.min(0)))
        X = cam.to_camera(self.V)
        # Orthographic views: the rasterizer interpolates 1/z, so rasterize at a large constant depth offset,
        # where 1/z is linear to within float precision (relative error ~ (triangle depth span)^2 / offset).
        self.depth_offset = 0.0
        if cam.orthographic:
            self.depth_offset = 100.0 * max(self.diag, 1.0) - float(X[:, 2].min())
        self.uv = cam.project(self.V)
        self.zr = X[:, 2] + self.depth_offset
        self.tol = depth_tol * self.diag
        self._digests = (digest(self.V), digest(self.F))
        self.normals = per_mesh("normals", self._digests, lambda: _normalize(
            np.asarray(igl.per_vertex_normals(self.V, self.F), dtype=np.float64)))
        a, b, c = (self.V[self.F[:, k]] for k in range(3))
        cr = np.cross(b - a, c - a)
        self.double_area = np.linalg.norm(cr, axis=1)
        self.face_normals = _normalize(cr)

    # -- rendering ---------------------------------------------------------------------------------------------

    @cached_property
    def raster(self) -> Raster:
        """The mesh rasterized; with the ``"ray"`` test only its coverage is read (the mask), so no z-buffer."""
        return rasterize(self.uv, self.zr, self.F, self.cam.width, self.cam.height, bbox="mesh",
                         depth_test=self.visibility == "zbuffer")

    @cached_property
    def mask(self) -> np.ndarray:
        """(height, width) bool: pixels covered by the mesh."""
        return self.raster.full(self.raster.mask, False)

    @cached_property
    def background(self) -> np.ndarray:
        """(height, width) bool: empty pixels that are background, not a small enclosed hole of the mask.

        Empty regions touching the image border are background; enclosed ones
        too when their area is at least ``min_hole_fraction`` of the image (the
        hole of a torus, not the slit between a face mesh's lips).
        """
        import cv2

        # Only the raster's box, grown by one empty pixel, needs labelling: everything outside it is empty
        # and reaches the image border, so an empty region of the box that touches the grown edge is background.
        r = self.raster
        bh, bw = r.triangle.shape
        empty = np.ones((bh + 2, bw + 2), np.uint8)
        empty[1:-1, 1:-1] = ~r.mask
        n, lab, stats, _ = cv2.connectedComponentsWithStats(empty, connectivity=4)
        x, y, sw, sh, area = (stats[:, k] for k in range(5))
        border = (x == 0) | (y == 0) | (x + sw == bw + 2) | (y + sh == bh + 2)
        keep = border | (area >= self.min_hole_fraction * self.cam.width * self.cam.height)
        keep[0] = True  # label 0: the zeros of the input, i.e. the mask (cleared below)
        out = empty.astype(bool)
        for k in np.flatnonzero(~keep):  # the few small holes, each within its own box
            box = (slice(y[k], y[k] + sh[k]), slice(x[k], x[k] + sw[k]))
            out[box][lab[box] == k] = False
        return r.full(out[1:-1, 1:-1], True)

    def depth_of(self, P: np.ndarray) -> np.ndarray:
        """Raster depth (camera Z, plus the orthographic offset) of model points."""
        return self.cam.to_camera(P)[:, 2] + self.depth_offset

    def _pixel(self, q: np.ndarray):
        """Nearest pixel of image points: (triangle or -1, depth or inf, inside-image flag)."""
        r = self.raster
        j = np.rint(q[:, 0]).astype(np.int64)
        i = np.rint(q[:, 1]).astype(np.int64)
        inside = (i >= 0) & (i < self.cam.height) & (j >= 0) & (j < self.cam.width)
        h, w = r.triangle.shape
        bi, bj = i - r.y0, j - r.x0
        ok = (bi >= 0) & (bi < h) & (bj >= 0) & (bj < w)
        tri = np.full(len(q), -1, dtype=np.int64)
        z = np.full(len(q), np.inf)
        tri[ok] = r.triangle[bi[ok], bj[ok]]
        z[ok] = r.depth[bi[ok], bj[ok]]
        return tri, z, inside

    # -- topology ----------------------------------------------------------------------------------------------

    @property
    def _near_keys(self) -> np.ndarray:
        """Sorted keys ``a * N + b`` of vertex pairs that are equal or joined by an edge."""
        return _near_keys(self.F, len(self.V), self._digests[1])

    def same_patch(self, fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
        """Whether faces ``fb`` are in the patches of faces ``fa`` (a vertex equal or adjacent to one of theirs)."""
        n = len(self.V)
        out = np.zeros(len(fa), dtype=bool)
        ok = fb >= 0
        if not ok.any():
            return out
        A, B = self.F[fa[ok]], self.F[fb[ok]]
        keys = (A[:, :, None] * n + B[:, None, :]).reshape(len(A), 9)
        pos = np.searchsorted(self._near_keys, keys)
        pos = np.minimum(pos, len(self._near_keys) - 1)
        out[ok] = np.any(self._near_keys[pos] == keys, axis=1)
        return out

    # -- geometry ----------------------------------------------------------------------------------------------

    def bary(self, P: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Barycentric coordinates (n, 3) of points ``P`` (projected to their faces' planes), clipped to the face."""
        a, b, c = (self.V[self.F[faces, k]] for k in range(3))
        e1, e2, d = b - a, c - a, P - a
        d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
        r1, r2 = (d * e1).sum(1), (d * e2).sum(1)
        det = d11 * d22 - d12 * d12
        det = np.where(np.abs(det) > 0, det, 1.0)
        l1 = (d22 * r1 - d12 * r2) / det
        l2 = (d11 * r2 - d12 * r1) / det
        B = np.stack([1 - l1 - l2, l1, l2], axis=1)
        B = np.clip(B, 0.0, None)
        return B / np.maximum(B.sum(1, keepdims=True), 1e-300)

    def polyline(self, kind: str, P: np.ndarray, faces: np.ndarray, name: str = "") -> Polyline:
        P = np.asarray(P, dtype=np.float64)
        return Polyline(kind, P, self.cam.project(P), faces, self.bary(P, faces), name)

    @cached_property
    def curvature(self):
        """``(k1, k2, d1)``: principal curvatures (k1 >= k2, convex positive) and the first direction, per vertex.

        Vertices libigl flags as bad get NaN.
        """
        return _principal_curvature(self.V, self.F, self.curvature_radius, self._digests)

    # -- visibility --------------------------------------------------------------------------------------------

    @cached_property
    def _vertex_adjacency(self) -> tuple:
        """CSR ``(indptr, indices)`` of each vertex's neighbours, the vertex itself included."""
        n = len(self.V)

        def compute():
            keys = self._near_keys
            a, b = keys // n, keys % n
            return np.searchsorted(a, np.arange(n + 1)).astype(np.int64), b.astype(np.int64)

        return per_mesh(f"adjacency{n}", self._digests[1:], compute)

    @cached_property
    def _grid(self) -> tuple:
        """Triangles binned by the image cells (``GRID_CELL`` px) their projected boxes overlap."""
        cs = GRID_CELL
        gw = max(1, -(-self.cam.width // cs))
        gh = max(1, -(-self.cam.height // cs))
        start, items = _bin_triangles(self.uv, self.zr, self.F, cs, gw, gh, self.cam.width, self.cam.height)
        return cs, gw, gh, start, items

    def occluder_depth(self, q: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Nearest depth (n,) at image points ``q`` of the triangles outside each point's patch; inf where none.

        Exact per point: the triangles whose projection contains ``q`` and their
        perspective-correct depth there (what the rasterizer would give at a
        pixel centred on ``q``). The patch of face ``f`` is every triangle with a
        vertex equal or adjacent to a vertex of ``f``.
        """
        cs, gw, gh, start, items = self._grid
        indptr, nbr = self._vertex_adjacency
        q = np.ascontiguousarray(q, dtype=np.float64)
        out = np.full(len(q), np.inf)
        _occluder_depth(q, np.ascontiguousarray(faces, dtype=np.int64), self.uv, self.zr, self.F, cs, gw, gh,
                        start, items, indptr, nbr, out)
        return out

    def visible(self, P: np.ndarray, faces: np.ndarray, front_dirs: np.ndarray | None = None,
                front_offsets=(1.0, 2.0)) -> np.ndarray:
        """Hidden-line test of surface points (see the module docstring).

        Parameters
        ----------
        P : (n, 3) float
        faces : (n,) int
            The faces the points lie in.
        front_dirs : (n, 2) float, optional
            Unit image directions of the points' front side (occluding contours); with the
            ``"zbuffer"`` test the pixels ``front_offsets`` px along them are sampled too.

        Returns
        -------
        (n,) bool
        """
        q = self.cam.project(P)
        z = self.depth_of(P)
        finite = np.all(np.isfinite(q), axis=1)
        if self.visibility == "ray":
            inside = finite & (q[:, 0] >= -0.5) & (q[:, 0] < self.cam.width - 0.5) & (q[:, 1] >= -0.5) \
                & (q[:, 1] < self.cam.height - 0.5)
            return inside & (self.occluder_depth(np.where(finite[:, None], q, -1e9), faces) >= z - self.tol)
        samples = [q]
        if front_dirs is not None:
            samples += [q + s * front_dirs for s in front_offsets]
        vis = np.zeros(len(P), dtype=bool)
        inside = None
        for k, s in enumerate(samples):
            tri, zb, ins = self._pixel(s)
            if k == 0:
                inside = ins
            ok = (tri < 0) | (zb >= z - self.tol)
            rest = ~ok & ~vis
            if rest.any():
                idx = np.nonzero(rest)[0]
                ok[idx] = self.same_patch(faces[idx], tri[idx])
            vis |= ok
        return vis & inside & finite

    def front_dirs(self, P: np.ndarray, faces: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """Image directions (n, 2) opposite the projected (interpolated vertex) normal at surface points."""
        n = _normalize(np.einsum("nk,nkc->nc", bary, self.normals[self.F[faces]]))
        h = self.cam.pixel_size(P)[:, None]
        d = self.cam.project(P + h * n) - self.cam.project(P)
        return -_normalize(d)


# ---------------------------------------------------------------------------------------------------------------
# Building blocks


def _chain(k0: np.ndarray, k1: np.ndarray) -> list:
    """Chain segments ``k0[s] -- k1[s]`` (node keys) into walks.

    Returns
    -------
    list of (nodes, segments)
        Node keys and the segment ids between them (``len(nodes) == len(segments) + 1``). Open
        chains start at nodes of odd degree; closed ones end at their first node.
    """
    k0, k1 = k0.tolist(), k1.tolist()
    adj: dict = {}
    for s, (a, b) in enumerate(zip(k0, k1)):
        adj.setdefault(a, []).append(s)
        adj.setdefault(b, []).append(s)
    used = [False] * len(k0)
    chains = []

    def walk(start):
        nodes, segs, cur = [start], [], start
        while True:
            nxt = next((s for s in adj[cur] if not used[s]), None)
            if nxt is None:
                return nodes, segs
            used[nxt] = True
            cur = k1[nxt] if k0[nxt] == cur else k0[nxt]
            segs.append(nxt)
            nodes.append(cur)

    for node, segs in adj.items():
        if len(segs) % 2 == 1:
            while any(not used[s] for s in segs):
                chains.append(walk(node))
    for s in range(len(k0)):
        if not used[s]:
            chains.append(walk(k0[s]))
    return chains


def _zero_crossing_chains(scene: Scene, s: np.ndarray, face_mask: np.ndarray | None = None) -> list:
    """Chains of the zero set of the vertex scalar ``s`` (linear on faces), through faces in ``face_mask``.

    Returns
    -------
    list of (P (m, 3), seg_faces (m - 1,))
        Points on mesh edges and the face holding each segment between consecutive points.
    """
    V, F = scene.V, scene.F
    s = np.where(s == 0, 1e-300, s)  # zeros count as positive: every crossing face has exactly two crossing edges
    pos = s[F] > 0
    npos = pos.sum(1)
    cross = (npos == 1) | (npos == 2)
    cross &= np.all(np.isfinite(s[F]), axis=1)
    if face_mask is not None:
        cross &= face_mask
    fid = np.nonzero(cross)[0]
    if fid.size == 0:
        return []
    Fc, Pc = F[fid], pos[fid]
    ends = []  # per crossing face, its two crossing edges (a < b)
    for k in range(3):
        a, b = Fc[:, k], Fc[:, (k + 1) % 3]
        ends.append((np.minimum(a, b), np.maximum(a, b), Pc[:, k] != Pc[:, (k + 1) % 3]))
    ea = np.stack([e[0] for e in ends], 1)
    eb = np.stack([e[1] for e in ends], 1)
    ex = np.stack([e[2] for e in ends], 1)
    order = np.argsort(~ex, axis=1, kind="stable")[:, :2]  # the two crossing edges first
    rows = np.arange(len(fid))[:, None]
    A, B = ea[rows, order], eb[rows, order]  # (nc, 2)
    n = len(V)
    keys = A * n + B
    # The crossing point of edge (a, b) computed the same way (a < b) from both of its faces.
    sa, sb = s[A], s[B]
    t = sa / (sa - sb)
    P = V[A] + t[..., None] * (V[B] - V[A])  # (nc, 2, 3)
    point_of = {}
    for key, p in zip(keys.ravel().tolist(), P.reshape(-1, 3)):
        point_of.setdefault(key, p)
    out = []
    for nodes, segs in _chain(keys[:, 0], keys[:, 1]):
        out.append((np.array([point_of[k] for k in nodes]), fid[np.asarray(segs, dtype=np.int64)]))
    return out


def _densify(P: np.ndarray, seg_faces: np.ndarray, cam: Camera, step_px: float):
    """Resample a chain (points, face of each segment): consecutive points at most ``step_px`` apart in the image.

    Returns the points and the face of each point (that of its outgoing segment; the last point takes the last one's).
    """
    q = cam.project(P)
    L = np.linalg.norm(np.diff(q, axis=0), axis=1)
    L = np.where(np.isfinite(L), L, 0.0)
    cnt = np.maximum(1, np.ceil(L / step_px).astype(np.int64))
    k = np.repeat(np.arange(len(cnt)), cnt)
    j = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    t = (j / cnt[k])[:, None]
    Pn = np.vstack([P[k] + t * (P[k + 1] - P[k]), P[-1:]])
    fn = np.concatenate([seg_faces[k], seg_faces[-1:]])
    return Pn, fn


def _runs(flags: np.ndarray, *, overlap: bool = False) -> list:
    """Index ranges ``(i, j)`` (half-open) of the runs of True; with ``overlap`` a run also takes the point after it
    and the one before it (so that complementary runs share their end points and leave no gap)."""
    f = np.concatenate([[False], flags.astype(bool), [False]])
    d = np.diff(f.astype(np.int8))
    starts, stops = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    if overlap:
        starts = np.maximum(starts - 1, 0)
        stops = np.minimum(stops + 1, len(flags))
    return [(int(a), int(b)) for a, b in zip(starts, stops)]


def _clean(polys: list) -> list:
    """Drop repeated consecutive points (within 1e-9 mm: zero crossings at a vertex where the scalar is 0, joins)
    and lines left with fewer than 2 points."""
    out = []
    for p in polys:
        if len(p) >= 2:
            keep = np.append(np.linalg.norm(np.diff(p.points3d, axis=0), axis=1) > 1e-9, True)
            # of two equal points the second stays: its face is the one of the segment that follows
            if not keep.all():
                p = p.take(keep)
        if len(p) >= 2:
            out.append(p)
    return out


def _split(poly: Polyline, keep: np.ndarray, kind: str | None = None, overlap: bool = False) -> list:
    return [poly.take(slice(a, b), kind) for a, b in _runs(keep, overlap=overlap) if b - a >= 2]


def _is_closed(P: np.ndarray) -> bool:
    return len(P) > 2 and np.allclose(P[0], P[-1])


def _merge_wrap(poly: Polyline, keep: np.ndarray, pieces: list) -> list:
    """A closed line's pieces that run through its first (= last) point are one piece."""
    if _is_closed(poly.points3d) and keep[0] and keep[-1] and len(pieces) > 1:
        first, last = pieces[0], pieces.pop()
        pieces[0] = _concat(last, first.take(slice(1, None)), first.kind)
    return pieces


def _transitions(scene: Scene, poly: Polyline, vis: np.ndarray, occluding: bool, iters: int = 5) -> dict:
    """Bisect each visible-hidden change along its segment (inside the segment's face) ``iters`` times.

    Returns ``{i: (point, face, bary)}``: the last visible point found between points ``i`` and ``i + 1``.
    """
    d = np.nonzero(vis[:-1] != vis[1:])[0]
    if d.size == 0:
        return {}
    f = poly.faces[d]  # the face holding segment i -> i + 1
    lo = poly.points3d[np.where(vis[d], d, d + 1)]
    hi = poly.points3d[np.where(vis[d], d + 1, d)]
    tri = scene.V[scene.F[f]]
    for _ in range(iters):
        b = scene.bary(0.5 * (lo + hi), f)
        M = np.einsum("nk,nkc->nc", b, tri)
        v = scene.visible(M, f, scene.front_dirs(M, f, b) if occluding and scene.visibility == "zbuffer" else None)
        lo = np.where(v[:, None], M, lo)
        hi = np.where(v[:, None], hi, M)
    b = scene.bary(lo, f)
    P = np.einsum("nk,nkc->nc", b, tri)
    return {int(i): (P[k], int(f[k]), b[k]) for k, i in enumerate(d)}


def _split_hidden(scene: Scene, poly: Polyline, occluding: bool = False, refine: bool = True) -> list:
    """The visible pieces of a polyline; with ``refine`` each piece is extended to where it becomes hidden."""
    fd = None
    if occluding and scene.visibility == "zbuffer":  # the exact ray test needs no front-side samples
        fd = scene.front_dirs(poly.points3d, poly.faces, poly.bary)
    vis = scene.visible(poly.points3d, poly.faces, fd)
    if vis.all() or not vis.any():
        return [poly] if vis.all() else []
    ends = _transitions(scene, poly, vis, occluding) if refine else {}
    pieces = []
    for a, b in _runs(vis):
        P, fc, B = [poly.points3d[a:b]], [poly.faces[a:b]], [poly.bary[a:b]]
        for i, first in ((a - 1, True), (b - 1, False)):
            e = ends.get(i)
            # (the bisection may find no visible point beyond the run's own end)
            if e is not None and np.linalg.norm(e[0] - poly.points3d[a if first else b - 1]) > 1e-9:
                k = 0 if first else len(P)
                P.insert(k, e[0][None])
                fc.insert(k, [e[1]])
                B.insert(k, e[2][None])
        P = np.vstack(P)
        if len(P) >= 2:
            pieces.append(Polyline(poly.kind, P, scene.cam.project(P), np.concatenate(fc), np.vstack(B), poly.name))
    return _merge_wrap(poly, vis, pieces)  # a closed line cut open by a hidden part


def _from_chains(scene: Scene, chains: list, kind: str, step_px: float, hidden: bool) -> list:
    out = []
    for P, seg_faces in chains:
        if len(P) < 2:
            continue
        Pn, fn = _densify(P, seg_faces, scene.cam, step_px)
        poly = scene.polyline(kind, Pn, fn)
        out.extend(_split_hidden(scene, poly, occluding=(kind == "occluding")) if hidden else [poly])
    return out


def _scene(V, F, cam, scene) -> Scene:
    return scene if scene is not None else Scene(V, F, cam)


# ---------------------------------------------------------------------------------------------------------------
# Line kinds


def occluding_contours(V: np.ndarray, F: np.ndarray, cam: Camera, *, hidden: bool = True, step_px: float = 2.0,
                       scene: Scene | None = None) -> list[Polyline]:
    """Occluding contours: the zero set of ``n . v``, interpolated inside faces and chained through shared edges.

    Parameters
    ----------
    V : (N, 3) float
    F : (F, 3) int
    cam : Camera
    hidden : bool
        Remove the hidden parts (default); False returns the whole zero set.
    step_px : float
        Maximum image distance between consecutive points.
    scene : Scene, optional
        Precomputed :class:`Scene` of ``(V, F, cam)`` (V, F and cam are then ignored).
    """
    sc = _scene(V, F, cam, scene)
    g = np.einsum("nc,nc->n", sc.normals, sc.cam.view_dirs(sc.V))
    return _clean(_from_chains(sc, _zero_crossing_chains(sc, g), "occluding", step_px, hidden))


def radial_curvature(scene: Scene) -> tuple:
    """Per-vertex radial curvature ``kappa_r`` and the tangent view vectors ``w`` (towards the camera)."""
    k1, k2, d1 = scene.curvature
    n = scene.normals
    v = -scene.cam.view_dirs(scene.V)  # towards the camera
    w = v - np.einsum("nc,nc->n", v, n)[:, None] * n
    e1 = _normalize(d1 - np.einsum("nc,nc->n", d1, n)[:, None] * n)
    wn = np.linalg.norm(w, axis=1)
    cos = np.einsum("nc,nc->n", w, e1) / np.maximum(wn, 1e-12)
    cos2 = np.clip(cos * cos, 0.0, 1.0)
    return k1 * cos2 + k2 * (1.0 - cos2), w


def _face_gradient(scene: Scene, s: np.ndarray) -> np.ndarray:
    """Gradient (F, 3) of the piecewise-linear vertex scalar ``s`` on each face."""
    V, F = scene.V, scene.F
    N = scene.face_normals
    p = [V[F[:, k]] for k in range(3)]
    e = [p[2] - p[1], p[0] - p[2], p[1] - p[0]]  # edge opposite each vertex, counter-clockwise
    g = sum(s[F[:, k], None] * np.cross(N, e[k]) for k in range(3))
    return g / np.maximum(scene.double_area, 1e-300)[:, None]


def suggestive_contours(V: np.ndarray, F: np.ndarray, cam: Camera, *, threshold: float = SUGGESTIVE_THRESHOLD,
                        hidden: bool = True, step_px: float = 2.0, scene: Scene | None = None) -> list[Polyline]:
    """Suggestive contours (DeCarlo et al. 2003): ``kappa_r = 0`` with ``D_w kappa_r > 0`` on front-facing faces.

    Parameters
    ----------
    threshold : float
        DeCarlo's small-derivative test, dimensionless: a face is kept when
        ``(grad kappa_r . w / |w|) * L^2 > threshold`` with ``L`` the mesh's
        bounding-box diagonal (``grad kappa_r`` the face gradient of the
        piecewise-linear radial curvature, ``w`` the face's view vector
        towards the camera projected to its plane). 0 keeps every positive
        derivative (noisy); the default drops the zero crossings of noise on
        flat and cylindrical parts.
    Other parameters as for :func:`occluding_contours`.
    """
    sc = _scene(V, F, cam, scene)
    kr, _ = radial_curvature(sc)
    grad = _face_gradient(sc, kr)
    cen = sc.V[sc.F].mean(axis=1)
    v = -sc.cam.view_dirs(cen)
    nf = sc.face_normals
    ndv = np.einsum("fc,fc->f", v, nf)
    w = v - ndv[:, None] * nf
    wn = np.linalg.norm(w, axis=1)
    dw = np.einsum("fc,fc->f", grad, w) / np.maximum(wn, 1e-12)
    keep = (ndv > 0) & (wn > 1e-6) & np.isfinite(dw) & (dw * sc.diag**2 > threshold)
    return _clean(_from_chains(sc, _zero_crossing_chains(sc, kr, keep), "suggestive", step_px, hidden))


def boundary_chains(F: np.ndarray, key: str | None = None) -> list:
    """Boundary loops of a mesh: list of (vertex ids (m,), face of each boundary edge (m - 1,)).

    Closed loops end at their first vertex. Cached per ``F`` (:func:`workbench.core.cache.per_mesh`; ``key``: its
    :func:`workbench.core.cache.digest` if known).
    """
    F = np.asarray(F, dtype=np.int64)
    return list(per_mesh("boundary", (key or digest(F),), lambda: tuple(_boundary_chains(F))))


def _boundary_chains(F: np.ndarray) -> list:
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    fid = np.tile(np.arange(len(F)), 3)
    key = np.minimum(E[:, 0], E[:, 1]) * (F.max() + 1) + np.maximum(E[:, 0], E[:, 1])
    u, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    b = cnt[inv.ravel()] == 1
    Eb, fb = E[b], fid[b]
    return [(np.asarray(nodes, dtype=np.int64), fb[np.asarray(segs, dtype=np.int64)])
            for nodes, segs in _chain(Eb[:, 0], Eb[:, 1])]


def mesh_boundaries(V: np.ndarray, F: np.ndarray, cam: Camera, *, hidden: bool = True, step_px: float = 2.0,
                    scene: Scene | None = None) -> list[Polyline]:
    """The mesh's boundary loops (edges with a single face) as polylines, hidden parts removed."""
    sc = _scene(V, F, cam, scene)
    chains = [(sc.V[nodes], faces) for nodes, faces in boundary_chains(sc.F, sc._digests[1])]
    return _clean(_from_chains(sc, chains, "boundary", step_px, hidden))


def feature_lines(V: np.ndarray, F: np.ndarray, cam: Camera, vertex_chains: dict, *, hidden: bool = True,
                  step_px: float = 2.0, scene: Scene | None = None) -> list[Polyline]:
    """Polylines through vertex chains, lifted onto the surface.

    Parameters
    ----------
    vertex_chains : dict of name -> sequence of int
        Vertex ids in drawing order; negative ids (undefined landmarks) are
        skipped; repeat the first id at the end for a closed line. Each
        straight 3D segment between consecutive vertices is sampled every
        ``step_px`` pixels and every sample is snapped to its closest point on
        the mesh (``igl.point_mesh_squared_distance``), which gives its face
        and barycentric coordinates.
    """
    import igl

    sc = _scene(V, F, cam, scene)
    names, samples = [], []
    for name, ids in vertex_chains.items():
        ids = np.asarray(list(ids), dtype=np.int64)
        ids = ids[ids >= 0]
        if len(ids) < 2:
            continue
        P = sc.V[ids]
        names.append(str(name))
        samples.append(_densify(P, np.zeros(len(P) - 1, dtype=np.int64), sc.cam, step_px)[0])
    if not samples:
        return []
    _, I, C = igl.point_mesh_squared_distance(np.vstack(samples), sc.V, sc.F)  # one AABB tree for all
    I, C = np.asarray(I, dtype=np.int64).ravel(), np.asarray(C, dtype=np.float64)
    out, k = [], 0
    for name, P in zip(names, samples):
        poly = sc.polyline("feature", C[k:k + len(P)], I[k:k + len(P)], name=name)
        k += len(P)
        out.extend(_split_hidden(sc, poly, refine=False) if hidden else [poly])
    return _clean(out)


def landmark_feature_chains(model, groups=None, *, skip=("jaw",)) -> dict:
    """Vertex chains of the landmark groups (:func:`workbench.model.landmarks.load_groups`) for :func:`feature_lines`.

    Landmarks without a fixed vertex (the sliding jaw points, the inner mouth
    corners) are left out; groups named in ``skip`` (default the jaw, whose
    line is the silhouette) and groups with fewer than two vertices are dropped.
    """
    from workbench.model.landmarks import load_groups

    groups = groups or load_groups()
    out = {}
    for name, idx in zip(groups.names, groups.indices):
        if name in skip:
            continue
        ids = model.landmark_to_vertex[np.asarray(idx)]
        ids = ids[ids >= 0]
        if len(ids) >= 2:
            out[name] = ids.tolist()
    return out


# ---------------------------------------------------------------------------------------------------------------
# Silhouette


def _close_runs(flags: np.ndarray, q: np.ndarray, min_px: float, closed: bool = False) -> np.ndarray:
    """Fill the False runs shorter than ``min_px`` (2D length) between two True runs, then clear the True runs
    shorter than ``min_px`` between False runs (or the line's ends): no fragment too short to be kept.

    ``closed``: ``q`` is a loop (last point = first), whose first and last runs are neighbours.
    """
    flags = np.asarray(flags, dtype=bool).copy()
    if closed and len(flags) > 2:
        core = flags[:-1]
        change = np.nonzero(core != np.roll(core, 1))[0]
        if change.size == 0:
            return flags
        r = int(change[0])  # roll a run start to index 0: then every run is bounded on both sides
        qc = np.roll(q[:-1], -r, axis=0)
        out = np.roll(_close_runs_linear(np.roll(core, -r), qc, min_px, True), r)
        return np.append(out, out[0])
    return _close_runs_linear(flags, q, min_px, False)


def _close_runs_linear(flags, q, min_px, all_inner):
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    for value in (False, True):
        for a, b in _runs(flags == value):
            if a == 0 and b == len(flags):
                continue
            inner = all_inner or (a > 0 and b < len(flags))
            if (inner or value) and seg[min(b, len(q) - 1)] - seg[max(a - 1, 0)] < min_px:
                flags[a:b] = not value
    return flags


def _silhouette_flags(scene: Scene, poly: Polyline, silhouette_px: float) -> np.ndarray:
    q = poly.points2d
    tan = np.gradient(q, axis=0) if len(q) > 1 else np.zeros_like(q)
    nrm = _normalize(np.stack([-tan[:, 1], tan[:, 0]], axis=1))
    mask = ~scene.background
    h, w = mask.shape
    empty = np.zeros(len(q), dtype=bool)
    for s in np.linspace(silhouette_px / 3, silhouette_px, 3):
        for sign in (1.0, -1.0):
            p = q + sign * s * nrm
            j, i = np.rint(p[:, 0]).astype(np.int64), np.rint(p[:, 1]).astype(np.int64)
            ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)  # outside the image is not evidence of an outline
            e = np.zeros(len(q), dtype=bool)
            e[ok] = ~mask[i[ok], j[ok]]
            empty |= e
    return _close_runs(empty, q, scene.min_length_px, closed=_is_closed(poly.points3d))


@numba.njit(cache=True)
def _pick_along_border(dist, near, line_of, index_of, period):  # pragma: no cover - compiled
    """For each border pixel, the flagged point it takes (see :func:`_trace_outline`); -1 where none is in reach.

    ``dist``, ``near`` (n, k): the k nearest flagged points of each border pixel (inf / any index where
    out of reach). A pixel keeps to the line it took last (the point nearest along that line to the
    last one), else takes the nearest point; ties go to the nearer-listed point.
    """
    n, k = dist.shape
    picks = np.full(n, -1, np.int64)
    cur = -1
    for t in range(n):
        best_same, best_gap = -1, 1 << 62
        best_any, best_d = -1, np.inf
        for j in range(k):
            d = dist[t, j]
            if not np.isfinite(d):
                continue
            c = near[t, j]
            if d < best_d:
                best_d, best_any = d, c
            if cur >= 0 and line_of[c] == line_of[cur]:
                li = line_of[cur]
                g = index_of[c] - index_of[cur]
                m = period[li]
                if m:
                    g = (g + m // 2) % m - m // 2
                g = abs(g)
                if g < best_gap:
                    best_gap, best_same = g, c
        if best_any < 0:
            cur = -1
            continue
        cur = best_same if best_same >= 0 else best_any
        picks[t] = cur
    return picks


def _trace_outline(scene: Scene, lines: list, flags: list, reach_px: float) -> list:
    """Silhouette polylines: the flagged points of ``lines`` taken in the order of the mask's border.

    Every border loop of the non-background mask (``cv2.findContours``) is
    walked pixel by pixel. Each border pixel takes a flagged point within
    ``reach_px``: on the line it took last while that line is within reach
    (the point nearest along the line to the last one taken), else the
    nearest. Each run of border pixels on one line then becomes that line's
    stretch from the run's first to its last point, all points between
    included (one-pixel spurs of the border cannot make it go back and
    forth). Where a contour and the boundary run side by side the outline is
    thus drawn once, from one of them; where a contour ends on the boundary it
    continues on the boundary; border stretches without a flagged point (a
    crease, the image's edge) end a polyline.
    """
    import cv2
    from scipy.spatial import cKDTree

    index_of = [np.flatnonzero(f) for f in flags]
    if not sum(len(k) for k in index_of):
        return []
    line_of = np.concatenate([np.full(len(k), li, dtype=np.int64) for li, k in enumerate(index_of)])
    tree = cKDTree(np.concatenate([p.points2d[k] for p, k in zip(lines, index_of)]))
    index_of = np.concatenate(index_of).astype(np.int64)
    # all lines' points end to end, so a (line, index) pair is the row start[line] + index
    start = np.cumsum([0] + [len(p) for p in lines])
    every = {attr: np.concatenate([getattr(p, attr) for p in lines])
             for attr in ("points3d", "points2d", "faces", "bary")}
    # closed lines (last point = first) have cyclic indices modulo ``period``
    period = [len(p) - 1 if _is_closed(p.points3d) else 0 for p in lines]

    def step(li, a, b):  # signed index step a -> b along line li (the short way round a loop)
        d = b - a
        n = period[li]
        if n:
            d = (d + n // 2) % n - n // 2
        return d

    # The mask lies in the raster's box: trace there, with a one-pixel empty margin, and shift back.
    r = scene.raster
    (ys, xs), (bh, bw) = r.slices, r.triangle.shape
    box = np.zeros((bh + 2, bw + 2), np.uint8)
    box[1:-1, 1:-1] = ~scene.background[ys, xs]
    loops, _ = cv2.findContours(box, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE, offset=(r.x0 - 1, r.y0 - 1))
    kq = min(8, len(line_of))
    out = []
    for loop in loops:
        B = loop[:, 0, :].astype(np.float64)  # border pixel centres (x, y), in order
        if len(B) < 3:
            continue
        dist, near = tree.query(B, k=kq, distance_upper_bound=reach_px)
        dist, near = dist.reshape(len(B), -1), near.reshape(len(B), -1)
        picks = _pick_along_border(np.ascontiguousarray(dist, dtype=np.float64),
                                   np.ascontiguousarray(near, dtype=np.int64), line_of, index_of,
                                   np.asarray(period, dtype=np.int64))
        closed = bool(np.all(picks >= 0))
        if not closed:  # start right after a gap so that no piece is cut at the loop's arbitrary start
            picks = np.roll(picks, -int(np.nonzero(picks < 0)[0][0]))
        pieces, runs = [], []  # runs: [line, first index, unwrapped offset] of consecutive picks on one line
        for c in list(picks) + [-1]:
            if c < 0:
                if runs:
                    pieces.append(runs)
                runs = []
                continue
            li, k = int(line_of[c]), int(index_of[c])
            if runs and runs[-1][0] == li:
                runs[-1][2] += step(li, runs[-1][3], k)
                runs[-1][3] = k
            else:
                runs.append([li, k, 0, k])
        for runs in pieces:
            rows = []
            for li, k0, span, _ in runs:
                sgn = 1 if span >= 0 else -1
                ks = k0 + sgn * np.arange(abs(span) + 1)
                if period[li]:
                    ks %= period[li]
                rows.append(start[li] + ks)
            rows = np.concatenate(rows)
            if len(rows) < 2:
                continue
            poly = Polyline("silhouette", *(every[attr][rows] for attr in ("points3d", "points2d", "faces", "bary")))
            if closed and len(rows) > 2:
                poly = _concat(poly, poly.take(slice(0, 1)), "silhouette")
            out.append(poly)
    return out


def _partition_silhouette(scene: Scene, lines: list, silhouette_px: float):
    """Silhouette polylines (:func:`_trace_outline`) and the non-silhouette rest of the lines (sharing end points)."""
    flags = [_silhouette_flags(scene, p, silhouette_px) for p in lines]
    rest = [r for p, f in zip(lines, flags) for r in _merge_wrap(p, ~f, _split(p, ~f, overlap=True))]
    sil = _trace_outline(scene, lines, flags, reach_px=silhouette_px + 1.0)
    return _clean(sil), _clean(rest)


def silhouettes(V: np.ndarray, F: np.ndarray, cam: Camera, *, occluding: list | None = None,
                boundaries: list | None = None, silhouette_px: float = 1.5, step_px: float = 2.0,
                scene: Scene | None = None) -> list[Polyline]:
    """The silhouette: the visible occluding-contour and boundary points on the border of the rendered mask.

    A point is on it when a background pixel (:attr:`Scene.background`) lies
    within ``silhouette_px`` pixels on either side of its line, i.e. the line
    borders empty space (runs of either state shorter than the minimum
    fragment length are absorbed). These points are then taken in the order of
    the mask's border (:func:`_trace_outline`): one polyline per border loop,
    closed when the whole loop is covered, drawing a stretch that a contour and
    the boundary share once. ``occluding`` and ``boundaries`` default to
    :func:`occluding_contours` and :func:`mesh_boundaries` of the mesh.
    """
    sc = _scene(V, F, cam, scene)
    if occluding is None:
        occluding = occluding_contours(V, F, cam, step_px=step_px, scene=sc)
    if boundaries is None:
        boundaries = mesh_boundaries(V, F, cam, step_px=step_px, scene=sc)
    return _partition_silhouette(sc, list(occluding) + list(boundaries), silhouette_px)[0]


# ---------------------------------------------------------------------------------------------------------------
# Clean-up and the whole drawing


def remove_short(polylines: list, min_length_px: float | None = None, min_points: int = 2, *,
                 image_size: tuple | None = None) -> list[Polyline]:
    """Drop short, noisy fragments (the edge-map preprocessing of Zitnick & Dollar 2014 that the paper applies).

    Rule: a polyline is kept when it has at least ``min_points`` points and
    its 2D length is at least ``min_length_px`` pixels; by default
    (``min_length_px=None``) 1.5 % of the diagonal of ``image_size = (w, h)``
    (12 px for an 800 x 800 image).
    """
    if min_length_px is None:
        if image_size is None:
            raise ValueError("remove_short needs min_length_px or image_size")
        min_length_px = MIN_LENGTH_FRACTION * float(np.hypot(*image_size))
    return [p for p in polylines if len(p) >= min_points and p.length_px >= min_length_px]


def extract_contours(V: np.ndarray, F: np.ndarray, cam: Camera, *, kinds=KINDS, features: dict | None = None,
                     suggestive_threshold: float = SUGGESTIVE_THRESHOLD, min_length_px: float | None = None,
                     min_points: int = 2, step_px: float = 2.0, silhouette_px: float = 1.5,
                     exclusive: bool = True, depth_tol: float = 0.002, curvature_radius: int = 5,
                     visibility: str = "ray", scene: Scene | None = None) -> list[Polyline]:
    """The hybrid line drawing of a mesh for a camera, hidden parts removed and short fragments dropped.

    Parameters
    ----------
    V : (N, 3) float
    F : (F, 3) int
    cam : Camera
    kinds : iterable of str
        Line kinds to extract (subset of :data:`KINDS`).
    features : dict of name -> vertex ids, optional
        Vertex chains for the ``"feature"`` lines (e.g. :func:`landmark_feature_chains`); none without.
    suggestive_threshold : float
        See :func:`suggestive_contours`.
    min_length_px, min_points : see :func:`remove_short` (default 1.5 % of the image diagonal).
    step_px : float
        Maximum image distance between consecutive points.
    silhouette_px : float
        See :func:`silhouettes`.
    exclusive : bool
        Each point in one line only: the silhouette pieces are cut out of the
        occluding and boundary lines (default). False keeps those lines whole
        (the silhouette then repeats their outline parts).
    depth_tol, curvature_radius, visibility : see :class:`Scene` (ignored when ``scene`` is given).

    Returns
    -------
    list of Polyline
        Ordered by kind as in :data:`KINDS`.
    """
    kinds = tuple(kinds)
    unknown = set(kinds) - set(KINDS)
    if unknown:
        raise ValueError(f"unknown line kinds {sorted(unknown)} (known: {', '.join(KINDS)})")
    sc = scene if scene is not None else Scene(V, F, cam, depth_tol=depth_tol, curvature_radius=curvature_radius,
                                               visibility=visibility)
    want_sil = "silhouette" in kinds
    occ = occluding_contours(V, F, cam, step_px=step_px, scene=sc) if ("occluding" in kinds or want_sil) else []
    bnd = mesh_boundaries(V, F, cam, step_px=step_px, scene=sc) if ("boundary" in kinds or want_sil) else []
    sil = []
    if want_sil:
        sil, rest = _partition_silhouette(sc, occ + bnd, silhouette_px)
        if exclusive:
            occ = [p for p in rest if p.kind == "occluding"]
            bnd = [p for p in rest if p.kind == "boundary"]
    out = {"silhouette": sil, "occluding": occ, "boundary": bnd, "suggestive": [], "feature": []}
    if "suggestive" in kinds:
        out["suggestive"] = suggestive_contours(V, F, cam, threshold=suggestive_threshold, step_px=step_px, scene=sc)
    if "feature" in kinds and features:
        out["feature"] = feature_lines(V, F, cam, features, step_px=step_px, scene=sc)
    lines = [p for k in KINDS if k in kinds for p in out[k]]
    if min_length_px is None:
        min_length_px = MIN_LENGTH_FRACTION * float(np.hypot(sc.cam.width, sc.cam.height))
    return remove_short(lines, min_length_px, min_points)
