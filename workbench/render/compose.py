"""Re-rendering the edited face into a frame (paper sec. 8).

For frame t the edited mesh ``V^_t = I^ + E_t`` (posed with R_t, t_t) is
rasterised; every pixel it covers shows a surface point (triangle, 3D
barycentrics). Two ways to colour it:

``direct`` (default)
    the same surface point on the *original* mesh ``V_t`` projects somewhere
    in the original frame: sample the frame there (bilinear, one
    ``cv2.remap`` of the face's box with the map a numba kernel computes). This is
    exact when nothing is edited and keeps the frame's full sharpness. Where
    that point was hidden in the original frame (z-buffer test), the refined
    isomap supplies the colour; for such texels the frame's own isomap has a
    hole by definition, so the refined value is the mean isomap's.
``isomap`` (the paper's)
    render V^_t textured with the frame's refined isomap M^_t: its own
    visible texels, holes filled from the mean isomap, blended across hole
    borders with a Gaussian.

With background anchors, the background around the face is warped in the
same call (:func:`workbench.render.background.background_map`): its moving
control points are pixels of the edited face's outlines, the outer one and
the open mouth's (:func:`outline_handles`), so face and background meet
without a seam, and one remap samples both. Then a median filter on a thin
band along the edited face's outline blends face and background.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from workbench.core.camera import project
from workbench.core.threads import name_this_thread
from workbench.render.background import background_map
from workbench.render.isomap import extract_isomap, texture_pixels, texture_raster
from workbench.render.raster import rasterize

_POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="workbench-raster", initializer=name_this_thread)


#: The renderer's smoothing of a one-sided fit (frames): the best content distance of forward fits on
#: d13 and d18 (docs/fitting.md, "Two passes").
ONE_SIDED_SIGMA = 1.5


@dataclass(frozen=True)
class RenderSettings:
    """Settings of the re-rendering.

    Attributes
    ----------
    mode : {"direct", "isomap"}
    isomap_size : int or None
        Texels per side; None: 256 below 720 lines, 512 from 720 lines (the paper's choice).
    band_px : int
        Half-width of the outline band that is median filtered.
    median_ksize : int
        Median filter size in that band (odd).
    hole_sigma : float
        Gaussian sigma (texels) of the blend across hole borders in the refined isomap.
    depth_tolerance : float
        Relative slack of the visibility test in direct mode.
    stabilise_sigma : float or None
        Frames of zero-lag Gaussian smoothing of pose and expression before rendering (0: off; see
        :meth:`workbench.fitting.performance.Performance.smoothed`). None (default): as the fit needs it,
        :meth:`sigma_for`.
    """

    mode: str = "direct"
    isomap_size: int | None = None
    band_px: int = 2
    median_ksize: int = 5
    hole_sigma: float = 3.0
    depth_tolerance: float = 0.01
    stabilise_sigma: float | None = None

    def size_for(self, height: int) -> int:
        return self.isomap_size or (512 if height >= 720 else 256)

    def sigma_for(self, perf) -> float:
        """The smoothing (frames) that ``perf`` (a Performance or PerformanceFile) is rendered with.

        A fit run forwards and backwards (``meta["two_sided"]``) is already zero-lag and smooth, and
        smoothing it again blurs real motion: 0. A one-sided fit (``workbench fit --one-sided``, or a
        file that does not say) lags and jitters: :data:`ONE_SIDED_SIGMA` (docs/fitting.md, "Two passes").
        """
        if self.stabilise_sigma is not None:
            return float(self.stabilise_sigma)
        return 0.0 if perf.meta.get("two_sided") else ONE_SIDED_SIGMA


class MeanIsomap:
    """Visibility-weighted mean of per-frame isomaps, accumulated in CIELAB.

    Each visible texel weighs by how frontally it was seen (cosine between
    the surface normal and the view ray), so grazing, stretched samples count
    less. Averaging happens in CIELAB (OpenCV's float conversion, D65), where
    a mean of colours is a perceptual mid-point rather than a mix of gamma
    encoded values.
    """

    def __init__(self, size: int):
        self.size = size
        self.sum = np.zeros((size, size, 3), np.float64)
        self.weight = np.zeros((size, size), np.float64)

    def add(self, isomap: np.ndarray, mask: np.ndarray, weight: np.ndarray | None = None) -> None:
        """Add one frame's (S, S, 3) BGR isomap with its visibility ``mask`` (and per-texel ``weight``)."""
        lab = cv2.cvtColor(np.clip(isomap, 0, 255).astype(np.float32) / 255.0, cv2.COLOR_BGR2LAB)
        w = mask.astype(np.float64) if weight is None else mask * weight
        self.sum += lab * w[..., None]
        self.weight += w

    def merge(self, other: "MeanIsomap") -> "MeanIsomap":
        """Add another part's frames (of the same video and size) to this one; ``self``."""
        if other.size != self.size:
            raise ValueError(f"isomaps of {other.size} and {self.size} texels do not add up")
        self.sum += other.sum
        self.weight += other.weight
        return self

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """The mean isomap (S, S, 3) float32 BGR in [0, 255] and the texels seen at least once."""
        seen = self.weight > 0
        # Whole-array arithmetic (the texels never seen have a zero sum: 0 / 1), not boolean gathers.
        lab = (self.sum / np.where(seen, self.weight, 1.0)[..., None]).astype(np.float32)
        bgr = cv2.cvtColor(lab, cv2.COLOR_LAB2BGR)
        bgr *= 255.0
        bgr[~seen] = 0
        return bgr, seen


def facing_weight(X: np.ndarray, F: np.ndarray, texcoords: np.ndarray, size: int) -> np.ndarray:
    """(S, S) per-texel frontality max(0, -cos(normal, view ray)) of camera-space mesh X, in texture space."""
    A, B, C = X[F[:, 0]], X[F[:, 1]], X[F[:, 2]]
    n = np.cross(B - A, C - A)
    c = (A + B + C) / 3
    cos = -np.einsum("ij,ij->i", n, c) / np.maximum(np.linalg.norm(n, axis=1) * np.linalg.norm(c, axis=1), 1e-12)
    tri, _, cov = texture_raster(texcoords, F, size)
    w = np.zeros((size, size))
    w[cov] = np.maximum(cos[tri], 0.0)
    return w


def refine_isomap(isomap: np.ndarray, mask: np.ndarray, mean: np.ndarray, sigma: float) -> np.ndarray:
    """The refined isomap M^_t: the frame's visible texels, holes from the mean, Gaussian-blended borders.

    The weight of the frame's own texel is its mask blurred by ``sigma`` and
    cut to the mask, so it falls smoothly to 0 towards a hole and the mean
    takes over without a seam.
    """
    w = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), sigma) * mask
    return (w[..., None] * isomap + (1 - w[..., None]) * mean).astype(np.float32)


@dataclass
class FrameRender:
    """Result of :meth:`FaceRenderer.render`.

    Attributes
    ----------
    image : (h, w, 3) uint8
        The frame with the edited face (and the background warped, when anchors were given).
    face_mask : (h, w) bool
        Pixels showing the re-rendered face.
    hidden_pixels : int
        Face pixels coloured from the mean isomap (their surface point was hidden in the frame).
    background_region : (x0, y0, x1, y1) or None
        The background pixels the warp moved; None without a warp or when nothing moved.
    background_ms : float
        Time spent on the background warp's handles and map (included in the call's time).
    """

    image: np.ndarray
    face_mask: np.ndarray
    hidden_pixels: int
    background_region: tuple | None = None
    background_ms: float = 0.0


class FaceRenderer:
    """Renders an edited identity into frames of one Performance.

    Parameters
    ----------
    F : (F, 3) int
    texcoords : (N, 2) float
    mean_isomap : (S, S, 3) float32
        Hole-free mean isomap (BGR).
    settings : RenderSettings
    """

    def __init__(self, F: np.ndarray, texcoords: np.ndarray, mean_isomap: np.ndarray,
                 settings: RenderSettings = RenderSettings()):
        self.F = np.asarray(F, dtype=np.int64)
        self.texcoords = np.asarray(texcoords, dtype=np.float64)
        self.mean = np.asarray(mean_isomap, dtype=np.float32)
        self.settings = settings
        self.tex_px = texture_pixels(self.texcoords, self.mean.shape[0])

    # Stays whole (about 90 lines): one frame's compositing, whose two rasterisations run on two threads at
    # once and whose maps feed each other; split up, the overlap between the threads would be lost.
    def render(self, frame: np.ndarray, X: np.ndarray, X_hat: np.ndarray, f: float, c: np.ndarray,
               anchors: np.ndarray | None = None) -> FrameRender:
        """Re-render one frame, and warp the background around the edited face when ``anchors`` are given.

        Parameters
        ----------
        frame : (h, w, 3) uint8
            The original frame.
        X, X_hat : (N, 3) float
            Camera-space original and edited meshes of this frame.
        f : float
            Focal length (px). ``c`` (2,) principal point.
        anchors : (k, 2) float, optional
            Background control points that stay where they are
            (:meth:`workbench.render.background.BackgroundAnchors.update`). The moving control
            points are pixels on the edited face's outlines (outer, and the open mouth's), each
            moved from where the face samples it in the original frame (:func:`outline_handles`):
            the background next to an outline then samples the frame where the face next to it
            does, so the two sides of the outline move together.
        """
        h, w = frame.shape[:2]
        F = self.F
        c = np.asarray(c, dtype=np.float64)
        uv_hat = project(X_hat, f, c)
        direct = self.settings.mode == "direct"
        need_maps = direct or anchors is not None
        if need_maps:
            # The original mesh's z-buffer (for the visibility test) is rasterised on a second thread
            # while this one rasterises the edited mesh: the numba kernels release the GIL.
            # Back faces are culled: behind the front surface they are hidden anyway, and at the outline of
            # the open face mask they would show its inside (about 0.2 % of the pixels; 12 % less raster time).
            pending = _POOL.submit(rasterize, project(X, f, c), X[:, 2], F, w, h, bbox="mesh",
                                   cull_backfaces=True)
        r = rasterize(uv_hat, X_hat[:, 2], F, w, h, bbox="mesh", cull_backfaces=True)
        out = frame.copy()
        mask = np.zeros((h, w), bool)
        cov = r.mask  # (a property: computed once here)
        if not cov.any():
            if need_maps:
                pending.result()
            return FrameRender(out, mask, 0)
        mask[r.slices] = cov
        hidden = 0
        bh, bw = r.triangle.shape
        if need_maps:
            orig = pending.result()
            maps = np.empty((bh, bw, 2), np.float32)
            hidden_mask = np.zeros((bh, bw), np.uint8)
            args = (r.triangle, r.bary, r.x0, r.y0, X, F, float(f), c[0], c[1], orig.depth, orig.x0, orig.y0,
                    w, h, float(self.settings.depth_tolerance), maps, hidden_mask)
            half = bh // 2  # the two halves of the rows on two threads
            other = _POOL.submit(_direct_maps, *args, half, bh)
            hidden = _direct_maps(*args, 0, half) + other.result()
        bg, region, bg_ms = None, None, 0.0
        if anchors is not None:
            t0 = time.perf_counter()
            src, dst = outline_handles(r, maps, hidden_mask)
            bg = background_map(frame.shape, anchors, src, dst, mask)
            bg_ms = 1000 * (time.perf_counter() - t0)
        if bg is not None:
            # One map for the union of the warped background and the face box: the background's map,
            # the face's map on the face's pixels, the identity elsewhere; then one remap of the frame.
            bmap, region = bg
            ux0, uy0 = min(region[0], r.x0), min(region[1], r.y0)
            ux1, uy1 = max(region[2], r.x0 + bw), max(region[3], r.y0 + bh)
            if (ux0, uy0, ux1, uy1) == region:
                M = bmap
            else:
                M = np.empty((uy1 - uy0, ux1 - ux0, 2), np.float32)
                M[..., 0] = np.arange(ux0, ux1, dtype=np.float32)[None, :]
                M[..., 1] = np.arange(uy0, uy1, dtype=np.float32)[:, None]
                M[region[1] - uy0:region[3] - uy0, region[0] - ux0:region[2] - ux0] = bmap
            face_box = M[r.y0 - uy0:r.y0 - uy0 + bh, r.x0 - ux0:r.x0 - ux0 + bw]
            cv2.copyTo(maps, cov.view(np.uint8), face_box)
            out[uy0:uy1, ux0:ux1] = cv2.remap(frame, M, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        elif direct:
            # One bilinear remap of the frame for the whole box (uncovered pixels map onto themselves and
            # come back unchanged).
            out[r.slices] = cv2.remap(frame, maps, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        box = out[r.slices]
        if direct:
            if hidden:  # the hidden pixels from the mean isomap
                _fill_hidden(r.triangle, r.bary, F, self.tex_px, self.mean, hidden_mask, box)
        else:
            hidden = 0
            t = np.einsum("nk,nkc->nc", r.bary[cov].astype(np.float64), self.tex_px[F[r.triangle[cov]]])
            box[cov] = np.clip(np.rint(_sample(self._frame_isomap, t)), 0, 255).astype(np.uint8)
        _blend_outline(out, cov, r.slices, self.settings.band_px, self.settings.median_ksize)
        return FrameRender(out, mask, int(hidden), region, bg_ms)

    def set_frame_isomap(self, frame: np.ndarray, X: np.ndarray, uv: np.ndarray) -> None:
        """Isomap mode: extract this frame's isomap and refine it with the mean (call before render)."""
        iso, m = extract_isomap(frame, X, uv, self.F, self.texcoords, self.mean.shape[0])
        self._frame_isomap = refine_isomap(iso, m, self.mean, self.settings.hole_sigma)


@numba.njit(cache=True)
def _bilinear(img, x, y, out):
    """Bilinear sample of an (h, w, 3) image at (x, y), edges replicated, into out (3,)."""
    h, w = img.shape[0], img.shape[1]
    x = min(max(x, 0.0), w - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    x0, y0 = int(x), int(y)
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    ax, ay = x - x0, y - y0
    for k in range(3):
        top = (1 - ax) * img[y0, x0, k] + ax * img[y0, x1, k]
        bottom = (1 - ax) * img[y1, x0, k] + ax * img[y1, x1, k]
        out[k] = (1 - ay) * top + ay * bottom


@numba.njit(cache=True, nogil=True)
def _direct_maps(tri_map, bary_map, x0, y0, X, F, f, cx, cy, orig_depth, ox0, oy0, fw, fh, tol,
                 maps, hidden_mask, row_a, row_b):
    """Direct mode, per pixel of the box: where to sample the frame (``maps`` (h, w, 2), for cv2.remap).

    A covered pixel shows a surface point; the same point on the original mesh projects to a pixel of
    the original frame, where it is sampled if the original z-buffer shows it there (visible);
    otherwise ``hidden_mask`` is set (the mean isomap colours it) and it maps onto itself, as uncovered
    pixels do. Rows ``row_a`` to ``row_b - 1`` only (two calls share a frame between threads). Returns
    the number of hidden pixels.
    """
    h, w = tri_map.shape
    oh, ow = orig_depth.shape
    hidden = 0
    for i in range(row_a, row_b):
        for j in range(w):
            maps[i, j, 0] = x0 + j
            maps[i, j, 1] = y0 + i
            t = tri_map[i, j]
            if t < 0:
                continue
            px = py = pz = 0.0
            for k in range(3):
                v = F[t, k]
                b = bary_map[i, j, k]
                px += b * X[v, 0]
                py += b * X[v, 1]
                pz += b * X[v, 2]
            qx, qy = f * px / pz + cx, f * py / pz + cy
            qi, qj = int(np.floor(qy + 0.5)) - oy0, int(np.floor(qx + 0.5)) - ox0
            visible = -0.5 <= qx <= fw - 0.5 and -0.5 <= qy <= fh - 0.5
            if visible:
                if 0 <= qi < oh and 0 <= qj < ow:
                    visible = pz <= orig_depth[qi, qj] * (1.0 + tol)
                else:
                    visible = False
            if visible:
                maps[i, j, 0] = qx
                maps[i, j, 1] = qy
            else:
                hidden_mask[i, j] = 1
                hidden += 1
    return hidden


@numba.njit(cache=True, nogil=True)
def _fill_hidden(tri_map, bary_map, F, tex_px, mean, hidden_mask, box):
    """Colour the hidden pixels of the box from the mean isomap (bilinear, at their texture position)."""
    h, w = tri_map.shape
    col = np.empty(3)
    for i in range(h):
        for j in range(w):
            if not hidden_mask[i, j]:
                continue
            t = tri_map[i, j]
            tx = ty = 0.0
            for k in range(3):
                v = F[t, k]
                b = bary_map[i, j, k]
                tx += b * tex_px[v, 0]
                ty += b * tex_px[v, 1]
            _bilinear(mean, tx, ty, col)
            for k in range(3):
                box[i, j, k] = min(max(int(col[k] + 0.5), 0), 255)


def outline_handles(r, maps: np.ndarray, hidden_mask: np.ndarray, step: float | None = None) -> tuple:
    """The background warp's moving control points: pixels along the edited face's outlines.

    The outlines are the raster's outer contour and the contours of its holes: the mesh is open at
    the mouth, and an open mouth shows the frame's mouth interior through it, which has to follow
    the edited lips as the background follows the face. Each control point is a pixel of a contour
    (inside the face) and its source, the pixel of the original frame the face samples there
    (``maps``). Pixels whose surface point was hidden in
    the original frame (no source) and pixels on the frame's edge (where the frame's fixed border
    points are) are left out.

    Parameters
    ----------
    r : Raster
        The edited mesh's raster.
    maps : (h, w, 2) float32
        The face box's sampling map (:func:`_direct_maps`).
    hidden_mask : (h, w) uint8
    step : float, optional
        Spacing (px) along the outline; default 8 px per 720 lines of the frame, at least 4.

    Returns
    -------
    src, dst : (m, 2) float
        Sources in the original frame and the outline pixels (frame coordinates).
    """
    if step is None:
        step = max(4.0, 8.0 * r.height / 720)
    contours, _ = cv2.findContours(r.mask.view(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    pts = [cnt.reshape(-1, 2)[::max(int(round(step)), 1)] for cnt in contours if len(cnt) >= 3]
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    ij = np.concatenate(pts)
    dst = ij + [r.x0, r.y0]
    ok = (hidden_mask[ij[:, 1], ij[:, 0]] == 0) & (dst[:, 0] > 0) & (dst[:, 1] > 0) \
        & (dst[:, 0] < r.width - 1) & (dst[:, 1] < r.height - 1)
    return maps[ij[ok, 1], ij[ok, 0]].astype(np.float64), dst[ok].astype(np.float64)


def _sample(image: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear samples (n, 3) float32 of an (h, w, 3) image at (n, 2) pixel positions."""
    n = len(points)
    cols = 1024  # cv2.remap maps must be under 32767 per side: lay the points out in rows
    rows = -(-n // cols)
    m = np.full((rows * cols, 2), -1.0, np.float32)
    m[:n] = points
    m = m.reshape(rows, cols, 2)
    out = cv2.remap(np.asarray(image), m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1, 3)[:n].astype(np.float32)


def _blend_outline(out: np.ndarray, mask: np.ndarray, slices: tuple, band: int, ksize: int) -> None:
    """Median-filter a band of ``band`` px on both sides of the mask's outline, in place (sec. 8).

    ``mask`` (h, w) bool covers the box ``out[slices]`` of the image (a :class:`Raster`'s box);
    the filter reads ``band + ksize`` px around it.
    """
    if band <= 0 or not mask.any():
        return
    H, W = out.shape[:2]
    pad = band + ksize
    by, bx = slices[0].start, slices[1].start
    y0, y1 = max(by - pad, 0), min(by + mask.shape[0] + pad, H)
    x0, x1 = max(bx - pad, 0), min(bx + mask.shape[1] + pad, W)
    m8 = np.zeros((y1 - y0, x1 - x0), np.uint8)
    m8[by - y0:by - y0 + mask.shape[0], bx - x0:bx - x0 + mask.shape[1]] = mask
    k = np.ones((2 * band + 1, 2 * band + 1), np.uint8)
    ring = cv2.dilate(m8, k) - cv2.erode(m8, k)
    region = out[y0:y1, x0:x1]
    filtered = cv2.medianBlur(np.ascontiguousarray(region), ksize)
    cv2.copyTo(filtered, ring, region)  # in place: only the ring's pixels
