"""The fit's landmark residual as a smooth 2D field over the mesh: where the face really is in the frame.

A landmark fit leaves residuals: the fitted mesh's mouth landmarks lie 3.0 px (mean) from the detected
ones on d18 and 4.6 px on d13, more while the person talks. Direct rendering samples the frame at the
mesh's projection, so an edit drawn on the detected lips would move the image a few pixels beside them,
by an amount that changes from frame to frame. The renderer therefore adds to both projections (the
original mesh's, where the frame is sampled, and the edited mesh's, where the face is drawn) the same
per-vertex offset ``r(x)``: the residuals ``r_k = l_k - P(X_{v_k})`` of the inner landmarks (brows,
nose, eyes, mouth: 17-67) interpolated by Gaussian radial basis functions,

    r(x) = sum_k a_k exp(-|x - P(X_{v_k})|^2 / (2 sigma^2)),   (K + lambda I) a = (r_k),

``K`` the kernel between the landmarks, ``sigma`` a fraction of the inter-ocular distance. The field
fades to zero away from the landmarks, and it is faded out (smoothstep) within ``taper`` inter-ocular
distances of the projected mesh's convex hull, so the face's outline, boundary or silhouette, stays
exactly where the mesh puts it. It moves
sampling and drawing alike: without an edit the frame comes back unchanged; with one the displacement
lands on the detected features, where the sketch was drawn.

The jaw landmarks (0-16) are left out: they slide along the mesh's contour, and their residual is
across it (the fit's silhouette), not a misplaced feature.
"""

from __future__ import annotations

import numba
import numpy as np

#: Landmarks whose residual is interpolated: brows, nose, eyes, mouth.
INNER = np.arange(17, 68)


def residual_field(uv: np.ndarray, landmarks: np.ndarray, landmark_vertices: np.ndarray, *,
                   sigma: float = 0.15, smoothing: float = 0.01, taper: float = 0.3) -> np.ndarray:
    """Per-vertex 2D offsets (N, 2) that carry the fitted landmarks onto the detected ones.

    Parameters
    ----------
    uv : (N, 2) float
        Projection of the (original) mesh in this frame, px.
    landmarks : (68, 2) float
        Detected landmarks, px; NaN rows are ignored.
    landmark_vertices : (68,) int
        Mesh vertex of each landmark in this frame, -1 where none.
    sigma : float
        Gaussian width, in inter-ocular distances (outer eye corners 36 and 45).
    smoothing : float
        ``lambda``: 0 interpolates the residuals exactly; larger values average neighbouring ones.
    taper : float
        Width (inter-ocular distances) inside the convex hull of ``uv`` over which the field fades
        in from zero on the hull.

    Returns
    -------
    (N, 2) float
        Zero when fewer than three inner landmarks are usable or the eye corners are missing.
    """
    uv = np.asarray(uv, dtype=np.float64)
    L = np.asarray(landmarks, dtype=np.float64)
    lv = np.asarray(landmark_vertices)
    out = np.zeros_like(uv)
    k = INNER[(lv[INNER] >= 0) & np.isfinite(L[INNER]).all(1)]
    if len(k) < 3 or not np.isfinite(L[[36, 45]]).all():
        return out
    iod = float(np.linalg.norm(L[45] - L[36]))
    if iod <= 0 or sigma <= 0:
        return out
    s2 = 2.0 * (float(sigma) * iod) ** 2
    centres = uv[lv[k]]
    d2 = ((centres[:, None, :] - centres[None, :, :]) ** 2).sum(-1)
    a = np.linalg.solve(np.exp(-d2 / s2) + float(smoothing) * np.eye(len(k)), L[k] - centres)
    hull = _hull(uv)
    _evaluate(uv, centres, a, s2, hull, float(taper) * iod, out)
    return out


def _hull(points: np.ndarray) -> np.ndarray:
    """(h, 2) float: the convex hull's corners, in order."""
    import cv2

    return cv2.convexHull(np.asarray(points, np.float32)).reshape(-1, 2).astype(np.float64)


@numba.njit(cache=True, nogil=True, parallel=True)
def _evaluate(uv, centres, a, s2, hull, width, out):  # pragma: no cover - compiled
    """out[i] = sum_k a_k exp(-|uv_i - c_k|^2 / s2), faded in over ``width`` px from the hull's boundary.

    Every point lies inside the convex ``hull``, so its distance to the boundary is the smallest
    distance to the lines through the hull's edges.
    """
    n, m, h = uv.shape[0], centres.shape[0], hull.shape[0]
    # inward unit normals and offsets of the edges' lines (the hull is in either orientation)
    nx, ny, off = np.empty(h), np.empty(h), np.empty(h)
    cx, cy = hull[:, 0].mean(), hull[:, 1].mean()
    for j in range(h):
        ax, ay = hull[j, 0], hull[j, 1]
        ex, ey = hull[(j + 1) % h, 0] - ax, hull[(j + 1) % h, 1] - ay
        ll = np.sqrt(ex * ex + ey * ey)
        if ll == 0:
            ll = 1.0
        nx[j], ny[j] = -ey / ll, ex / ll
        if nx[j] * (cx - ax) + ny[j] * (cy - ay) < 0:
            nx[j], ny[j] = -nx[j], -ny[j]
        off[j] = nx[j] * ax + ny[j] * ay
    for i in numba.prange(n):
        x, y = uv[i, 0], uv[i, 1]
        fade = 1.0
        if width > 0:
            dmin = 1e300
            for j in range(h):
                dmin = min(dmin, nx[j] * x + ny[j] * y - off[j])
            f = min(max(dmin, 0.0) / width, 1.0)
            fade = f * f * (3 - 2 * f)
        rx = ry = 0.0
        if fade > 0:
            for k in range(m):
                dx, dy = x - centres[k, 0], y - centres[k, 1]
                d2 = dx * dx + dy * dy
                if d2 < 8.0 * s2:  # beyond 4 sigma the kernel is below 4e-4
                    g = np.exp(-d2 / s2)
                    rx += a[k, 0] * g
                    ry += a[k, 1] * g
        out[i, 0] = rx * fade
        out[i, 1] = ry * fade
