"""Moving-least-squares image deformation (Schaefer, McPhail and Warren 2006).

Given control points ``p_i`` and their targets ``q_i`` (pixels, the
conventions of :mod:`workbench.core.camera`: pixel centres at integer
coordinates), the deformation of a point ``v`` is the best transform
``l_v`` of the weighted least-squares problem

    min  sum_i w_i |l_v(p_i) - q_i|^2,     w_i = 1 / |p_i - v|^(2 alpha)

evaluated at ``v``: ``f(v) = l_v(v)``. With the weighted centroids ``p*``,
``q*`` and ``p^_i = p_i - p*``, ``q^_i = q_i - q*``:

affine (the paper's eq. 5)
    ``f(v) = (v - p*) M + q*``,  ``M = (sum_i w_i p^_i^T p^_i)^-1 sum_j w_j p^_j^T q^_j``
    (row vectors); reproduces any affine motion of the control points exactly.
similarity (eq. 6)
    ``M = [[a, b], [-b, a]]`` with ``a + ib = sum_i w_i conj(p^_i) q^_i / sum_i w_i |p^_i|^2``
    (2D points as complex numbers).
rigid (eq. 8)
    the similarity's rotation without its scale, ``a + ib`` normalised to 1.

``f`` interpolates: ``f(p_i) = q_i`` exactly. A point that coincides with a
control point (squared distance below ``1e-20`` px^2) returns that point's
target; no weight is ever infinite. Where the affine moment matrix is
singular (control points collinear, or fewer than three) the similarity
transform is used there instead, and where even that is undefined (a single
distinct control point) the translation ``q* - p*``.

The kernel is numba, not numpy: per point, one branch-free pass over the
control points accumulates the twelve weighted sums (weights, first and
second moments) in coordinates relative to ``v`` (``d = p - v``,
``e = q - v``), which LLVM vectorises; the moments are then centred
(``sum w d d^T / W - (p* - v)(p* - v)^T``). numpy would need an ``(n, k)``
temporary per sum and a dozen passes over memory; the numba pass needs
none and takes about 1 ns per point and control point. Relative to ``v``
the centring stays accurate next to a control point (checked against
the paper's formulas, two-pass, to 1e-9 px, also 1e-9 px from a control
point). ``p == q`` is recognised up front and gives a displacement of
exactly zero, so the identity warp is bit-exact. The kernel runs serially;
above :data:`PARALLEL_WORK` point-control pairs (full-resolution maps) a
``prange`` version is used instead (for frame-sized work, numba's threads
took up to 8 ms where the serial kernel takes 0.3 ms, on a shared 2-core machine).

Backward maps. ``cv2.remap`` needs, for each output pixel, the source
position: the inverse of ``f``. :func:`inverse_map` approximates it by the
MLS deformation with the roles swapped (control points ``q`` moved to
``p``), which is exact at the control points and agrees with the true
inverse to first order in the displacement gradient elsewhere (it is the
usual choice for MLS warps; the round-trip ``f(f_swap(x)) - x`` is measured
in ``tests/test_mls.py``). The deformation is evaluated on a coarse grid, one
node every ``grid`` pixels, and bilinearly upsampled with ``cv2.resize``
(nodes placed where ``cv2.resize``'s half-pixel convention puts the source
samples, so the upsampling interpolates the nodes exactly and never
extrapolates): a bilinear interpolation is exact for an affine field and
its error for a smooth field is ``grid^2 / 8`` times the second derivative.
"""

from __future__ import annotations

import cv2
import numba
import numpy as np

#: Squared distance (px^2) under which a point counts as being on a control point.
HIT_D2 = 1e-20

KINDS = {"affine": 0, "similarity": 1, "rigid": 2}

#: Work (points x control points) above which the parallel kernel is used.
PARALLEL_WORK = 8_000_000


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def _mls_point(vx, vy, px, py, qx, qy, alpha, kind):  # pragma: no cover - compiled
    """(f(v) - v, index of the control point v lies on or -1) for one point."""
    k = px.shape[0]
    W = sdx = sdy = sex = sey = 0.0
    s00 = s01 = s11 = t00 = t01 = t10 = t11 = 0.0
    # One pass of weighted sums in coordinates relative to v (d = p - v, e = q - v), written
    # without branches so that LLVM vectorises it; the tiny constant keeps 1/d2 finite.
    for j in range(k):
        dx, dy = px[j] - vx, py[j] - vy
        ex, ey = qx[j] - vx, qy[j] - vy
        d2 = dx * dx + dy * dy + 1e-30
        if alpha == 1.0:
            w = 1.0 / d2
        elif alpha == 2.0:
            w = 1.0 / (d2 * d2)
        else:
            w = d2 ** (-alpha)
        W += w
        sdx += w * dx
        sdy += w * dy
        sex += w * ex
        sey += w * ey
        s00 += w * (dx * dx)
        s01 += w * (dx * dy)
        s11 += w * (dy * dy)
        t00 += w * (dx * ex)
        t01 += w * (dx * ey)
        t10 += w * (dy * ex)
        t11 += w * (dy * ey)
    if W >= (2.0 * HIT_D2) ** (-alpha):  # some weight is huge: is v on a control point?
        for j in range(k):
            dx, dy = px[j] - vx, py[j] - vy
            if dx * dx + dy * dy < HIT_D2:
                return qx[j] - vx, qy[j] - vy, j
    iW = 1.0 / W
    pdx, pdy, qex, qey = sdx * iW, sdy * iW, sex * iW, sey * iW  # p* - v, q* - v
    # centred moments: sum w p^ p^T and sum w p^ q^T (divided by W)
    a00, a01, a11 = s00 * iW - pdx * pdx, s01 * iW - pdx * pdy, s11 * iW - pdy * pdy
    b00, b01 = t00 * iW - pdx * qex, t01 * iW - pdx * qey
    b10, b11 = t10 * iW - pdy * qex, t11 * iW - pdy * qey
    rx, ry = -pdx, -pdy  # v - p*
    tr = a00 + a11
    det = a00 * a11 - a01 * a01
    if tr <= 1e-12 * (s00 + s11) * iW:  # all weight on one location (cancellation noise): translate
        return rx + qex, ry + qey, -1
    if kind == 0 and det > 1e-10 * tr * tr:
        m00 = (a11 * b00 - a01 * b10) / det
        m01 = (a11 * b01 - a01 * b11) / det
        m10 = (a00 * b10 - a01 * b00) / det
        m11 = (a00 * b11 - a01 * b01) / det
        return rx * m00 + ry * m10 + qex, rx * m01 + ry * m11 + qey, -1
    za, zb = (b00 + b11) / tr, (b01 - b10) / tr
    if kind == 2:
        r = np.sqrt(za * za + zb * zb)
        if r > 0.0:
            za, zb = za / r, zb / r
        else:
            za, zb = 1.0, 0.0
    return rx * za - ry * zb + qex, rx * zb + ry * za + qey, -1


# nogil: a stream's background map runs this in the render thread while the fit thread runs Python.
@numba.njit(cache=True, nogil=True)
def _mls_serial(v, px, py, qx, qy, alpha, kind, disp, hit):  # pragma: no cover - compiled
    for i in range(v.shape[0]):
        disp[i, 0], disp[i, 1], hit[i] = _mls_point(v[i, 0], v[i, 1], px, py, qx, qy, alpha, kind)


@numba.njit(cache=True, parallel=True, nogil=True)
def _mls_parallel(v, px, py, qx, qy, alpha, kind, disp, hit):  # pragma: no cover - compiled
    for i in numba.prange(v.shape[0]):
        disp[i, 0], disp[i, 1], hit[i] = _mls_point(v[i, 0], v[i, 1], px, py, qx, qy, alpha, kind)


def _control(p, q) -> tuple:
    p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
    if p.shape != q.shape:
        raise ValueError(f"control points p {p.shape} and targets q {q.shape} differ in shape")
    ok = np.isfinite(p).all(1) & np.isfinite(q).all(1)
    if not ok.all():
        p, q = p[ok], q[ok]
    return np.ascontiguousarray(p), np.ascontiguousarray(q)


def _evaluate(points, p, q, alpha: float, kind: str) -> tuple:
    """(displacement (n, 2), hit (n,) int: index of the control point a point lies on, -1 if none)."""
    if kind not in KINDS:
        raise ValueError(f"unknown MLS kind {kind!r} (one of {', '.join(KINDS)})")
    v = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    p, q = _control(p, q)
    if not alpha > 0:
        raise ValueError(f"alpha must be positive, got {alpha}")
    disp = np.zeros_like(v)
    hit = np.full(len(v), -1, dtype=np.int64)
    if len(p) and len(v) and not np.array_equal(p, q):  # p == q: the identity, exactly
        kernel = _mls_parallel if len(v) * len(p) > PARALLEL_WORK else _mls_serial
        cols = [np.ascontiguousarray(a) for a in (p[:, 0], p[:, 1], q[:, 0], q[:, 1])]
        kernel(v, *cols, float(alpha), KINDS[kind], disp, hit)
    return disp, hit, v, q


def mls_displacement(points: np.ndarray, p: np.ndarray, q: np.ndarray, alpha: float = 1.0, *,
                     kind: str = "affine") -> np.ndarray:
    """``f(v) - v`` for each point (n, 2); zero everywhere without control points.

    Control points with a NaN in ``p`` or ``q`` are ignored.
    """
    return _evaluate(points, p, q, alpha, kind)[0]


def mls_deform(points: np.ndarray, p: np.ndarray, q: np.ndarray, alpha: float = 1.0, *,
               kind: str = "affine") -> np.ndarray:
    """Deformed positions ``f(v)`` (n, 2) of ``points`` (n, 2) under the MLS map taking ``p`` to ``q``.

    Parameters
    ----------
    points : (n, 2) float
    p, q : (k, 2) float
        Control points and their targets (rows with a NaN are ignored).
    alpha : float
        Weight falloff, ``w_i = |p_i - v|^(-2 alpha)``; larger is more local.
    kind : {"affine", "similarity", "rigid"}

    Returns
    -------
    (n, 2) float
        ``f(p_i) = q_i`` exactly for points on a control point.

    Examples
    --------
    Four control points at the corners of a 100 px square, all moved by (3, -2) px: every point moves so.

    >>> import numpy as np
    >>> from workbench.render import mls_deform
    >>> p = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0], [100.0, 100.0]])
    >>> mls_deform(np.array([[50.0, 50.0], [0.0, 0.0]]), p, p + [3.0, -2.0])
    array([[53., 48.],
           [ 3., -2.]])
    """
    disp, hit, v, q = _evaluate(points, p, q, alpha, kind)
    out = v + disp
    on = hit >= 0
    out[on] = q[hit[on]]
    return out


def mls_affine(points: np.ndarray, p: np.ndarray, q: np.ndarray, alpha: float = 1.0) -> np.ndarray:
    """Affine MLS: :func:`mls_deform` with ``kind="affine"``."""
    return mls_deform(points, p, q, alpha, kind="affine")


# -- coarse grids aligned with cv2.resize ------------------------------------------------------


def grid_nodes(n: int, grid: int) -> tuple:
    """Coarse nodes for ``n`` pixels (0 .. n-1) at spacing ``grid``.

    ``cv2.resize`` (INTER_LINEAR) by the integer factor ``grid`` samples its
    source at ``(u + 0.5) / grid - 0.5``; node ``j`` therefore sits at
    upsampled pixel ``(j + 0.5) grid - 0.5``, i.e. at pixel
    ``(j + 0.5) grid - 0.5 - off`` with the integer crop offset
    ``off = grid // 2`` (so the first node is at -0.5 or 0, never right of
    pixel 0, and the last is at or beyond pixel n - 1).

    Returns
    -------
    off : int
        Pixel ``x`` is upsampled pixel ``x + off``.
    nodes : (m,) float
        Node positions in pixels.
    """
    grid = int(grid)
    if grid <= 1:
        return 0, np.arange(n, dtype=np.float64)
    off = grid // 2
    m = int(np.ceil((n - 0.5 + off) / grid + 0.5))
    return off, (np.arange(m) + 0.5) * grid - 0.5 - off


def upsample(coarse: np.ndarray, grid: int, u0: int, v0: int, w: int, h: int) -> np.ndarray:
    """Bilinear upsampling of node values ``coarse`` (my, mx, C) by ``grid``, cropped to (h, w) at (v0, u0)."""
    if grid <= 1:
        return coarse[v0:v0 + h, u0:u0 + w]
    my, mx = coarse.shape[:2]
    up = cv2.resize(coarse, (mx * grid, my * grid), interpolation=cv2.INTER_LINEAR)
    return up[v0:v0 + h, u0:u0 + w]


def _check_region(region) -> tuple:
    x0, y0, x1, y1 = (int(r) for r in region)
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"empty region {region} (x0, y0, x1, y1 with x1 > x0, y1 > y0)")
    return x0, y0, x1, y1


def backward_displacement(points: np.ndarray, p: np.ndarray, q: np.ndarray, alpha: float = 1.0, *,
                          kind: str = "affine", refine: int = 0) -> np.ndarray:
    """Source minus output position (n, 2) of output ``points`` for the warp that moves ``p`` to ``q``.

    ``refine = 0``: the MLS from ``q`` to ``p`` (roles swapped). ``refine = n``:
    then n fixed-point steps ``x <- y - d(x)`` towards the exact inverse of the
    forward MLS ``y = x + d(x)`` (they converge where ``|grad d| < 1``; each
    costs one more MLS evaluation). Both are exact at the control points.
    """
    y = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    back = mls_displacement(y, q, p, alpha, kind=kind)
    for _ in range(int(refine)):
        x = y + back
        back = -mls_displacement(x, p, q, alpha, kind=kind)
    return back


def inverse_map(p: np.ndarray, q: np.ndarray, region: tuple, *, alpha: float = 1.0, grid: int = 8,
                kind: str = "affine", refine: int = 0) -> tuple:
    """``cv2.remap`` maps of ``region`` for the MLS warp that moves ``p`` to ``q``.

    Parameters
    ----------
    p, q : (k, 2) float
        Control points in the source image and where they go in the output.
    region : (x0, y0, x1, y1) int
        Output pixels ``x0 <= x < x1``, ``y0 <= y < y1`` (image coordinates).
    alpha : float
    grid : int
        Node spacing in pixels of the coarse evaluation (1: every pixel, exact).
    kind : {"affine", "similarity", "rigid"}
    refine : int
        Fixed-point steps from the swapped-roles map towards the exact inverse
        (:func:`backward_displacement`); 0 is the usual swapped MLS.

    Returns
    -------
    map_x, map_y : (y1 - y0, x1 - x0) float32
        Source position (image coordinates) of each output pixel: the MLS
        deformation from ``q`` to ``p`` (see the module notes), evaluated on
        the coarse grid and bilinearly upsampled. ``cv2.remap(image, map_x,
        map_y, ...)`` gives the region of the warped image.
    """
    x0, y0, x1, y1 = _check_region(region)
    w, h = x1 - x0, y1 - y0
    offx, nx = grid_nodes(w, grid)
    offy, ny = grid_nodes(h, grid)
    X, Y = np.meshgrid(nx + x0, ny + y0)
    nodes = np.stack([X.ravel(), Y.ravel()], 1)
    disp = backward_displacement(nodes, p, q, alpha, kind=kind, refine=refine)
    disp = disp.astype(np.float32).reshape(len(ny), len(nx), 2)
    d = upsample(disp, grid, offx, offy, w, h)
    map_x = d[..., 0] + np.arange(x0, x1, dtype=np.float32)[None, :]
    map_y = d[..., 1] + np.arange(y0, y1, dtype=np.float32)[:, None]
    return map_x, map_y


def remap(image: np.ndarray, map_x: np.ndarray, map_y: np.ndarray) -> np.ndarray:
    """``cv2.remap`` with bilinear sampling and replicated borders (the warps' sampling)."""
    return cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def warp_region(image: np.ndarray, p: np.ndarray, q: np.ndarray, region: tuple, *, alpha: float = 1.0,
                grid: int = 8, kind: str = "affine", refine: int = 0) -> np.ndarray:
    """Copy of ``image`` with ``region`` replaced by its MLS warp moving ``p`` to ``q``."""
    x0, y0, x1, y1 = _check_region(region)
    H, W = image.shape[:2]
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, W), min(y1, H)
    out = image.copy()
    if x1 <= x0 or y1 <= y0:
        return out
    mx, my = inverse_map(p, q, (x0, y0, x1, y1), alpha=alpha, grid=grid, kind=kind, refine=refine)
    out[y0:y1, x0:x1] = remap(image, mx, my)
    return out
