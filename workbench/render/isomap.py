"""Isomaps (the model's texture in its UV layout): extraction from a frame, and textured rendering.

Texture convention: texcoord ``(s, v)`` in [0, 1] with v measured from the top
(:attr:`workbench.model.sfm.FaceModel.texcoords`); in an isomap of ``size``
texels the texel in column ``j`` and row ``i`` covers ``[j, j+1) / size`` x
``[i, i+1) / size``, so its centre is at texture pixel coordinate
``(s * size - 0.5, v * size - 0.5)`` (pixel centres at integers, as
everywhere in the workbench and in ``cv2.remap``).
"""

from __future__ import annotations

import cv2
import numba
import numpy as np

from workbench.render.raster import rasterize


def texture_pixels(texcoords: np.ndarray, size: int) -> np.ndarray:
    """(N, 2) texture pixel coordinates of (N, 2) texcoords in an isomap of ``size`` texels."""
    return np.asarray(texcoords, dtype=np.float64) * size - 0.5


def texture_raster(texcoords: np.ndarray, F: np.ndarray, size: int):
    """The mesh rasterized in texture space at ``size`` texels (a :class:`Raster`), cached per layout.

    It depends on the texture layout only, so one raster serves every frame of a video.

    Returns
    -------
    triangle : (n,) int
        Triangle of each covered texel, in row-major texel order.
    bary : (n, 3) float64
        Its (affine) barycentric coordinates.
    mask : (size, size) bool
        The covered texels.
    """
    from workbench.core.cache import digest, per_mesh

    F = np.asarray(F, dtype=np.int64)

    def compute():
        tex = rasterize(texture_pixels(texcoords, size), np.ones(len(texcoords)), F, size, size)
        cov = tex.mask
        return tex.triangle[cov].astype(np.int64), tex.bary[cov].astype(np.float64), cov

    return per_mesh(f"texture{int(size)}", (digest(np.asarray(texcoords, np.float64)), digest(F)), compute)


@numba.njit(cache=True, nogil=True)
def _texel_samples(tri, b, F, X, uv, w, h, facing_threshold, p, depth, visible):
    """Where each covered texel's surface point is seen, in place (a loop: numpy's version took 90 ms a
    frame at 512 texels, in temporaries over the 200k texels).

    Texel ``i`` lies on triangle ``tri[i]`` at 3D barycentrics ``b[i]`` (n, 3). Its surface point is
    ``P = sum_k b_k X_k`` (camera mm; ``depth[i]`` its Z), seen at ``p[i] = sum_k l_k uv_k`` with the
    screen-space barycentrics ``l_k = b_k z_k / sum_j b_j z_j`` (the inverse of the perspective
    correction). ``visible[i]``: ``p`` inside the ``w`` x ``h`` frame, and the triangle's normal ``n``
    facing the camera, ``cos(n, P) < -facing_threshold`` (the z-buffer test comes after).
    """
    for i in range(tri.shape[0]):
        t = tri[i]
        ia, ib, ic = F[t, 0], F[t, 1], F[t, 2]
        b0, b1, b2 = b[i, 0], b[i, 1], b[i, 2]
        P0 = b0 * X[ia, 0] + b1 * X[ib, 0] + b2 * X[ic, 0]
        P1 = b0 * X[ia, 1] + b1 * X[ib, 1] + b2 * X[ic, 1]
        P2 = b0 * X[ia, 2] + b1 * X[ib, 2] + b2 * X[ic, 2]
        q0, q1, q2 = b0 * X[ia, 2], b1 * X[ib, 2], b2 * X[ic, 2]
        qs = q0 + q1 + q2
        l0, l1, l2 = q0 / qs, q1 / qs, q2 / qs
        px = l0 * uv[ia, 0] + l1 * uv[ib, 0] + l2 * uv[ic, 0]
        py = l0 * uv[ia, 1] + l1 * uv[ib, 1] + l2 * uv[ic, 1]
        p[i, 0], p[i, 1], depth[i] = px, py, P2
        ux, uy, uz = X[ib, 0] - X[ia, 0], X[ib, 1] - X[ia, 1], X[ib, 2] - X[ia, 2]
        vx, vy, vz = X[ic, 0] - X[ia, 0], X[ic, 1] - X[ia, 1], X[ic, 2] - X[ia, 2]
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        norm = np.sqrt(nx * nx + ny * ny + nz * nz) * np.sqrt(P0 * P0 + P1 * P1 + P2 * P2)
        facing = (nx * P0 + ny * P1 + nz * P2) / max(norm, 1e-12)  # cos(normal, view ray)
        visible[i] = (-0.5 < px < w - 0.5) and (-0.5 < py < h - 0.5) and facing < -facing_threshold


def extract_isomap(
    frame: np.ndarray,
    X_cam: np.ndarray,
    uv: np.ndarray,
    F: np.ndarray,
    texcoords: np.ndarray,
    size: int = 256,
    *,
    facing_threshold: float = 0.0,
    depth_tolerance: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """Sample a frame into the model's texture layout.

    Each texel's surface point is found by rasterizing the mesh in texture
    space; its image position comes from the projected vertices ``uv``
    (barycentrics made perspective-correct with the vertex depths, so this is
    the exact inverse of :func:`render_textured`), and the frame is sampled
    there bilinearly. A texel is visible when its point is inside the frame,
    the triangle faces the camera and the point is not behind the image-space
    z-buffer.

    Parameters
    ----------
    frame : (h, w, 3) uint8 or float
        BGR image.
    X_cam : (N, 3) float
        Camera-space vertices (mm).
    uv : (N, 2) float
        Their pixel coordinates (the projection of ``X_cam``).
    F : (F, 3) int
        Triangles, counter-clockwise seen from outside.
    texcoords : (N, 2) float
        Texture coordinates in [0, 1], v from the top.
    size : int
        Isomap size in texels.
    facing_threshold : float
        A texel is visible only where ``n . d < -facing_threshold`` (``n`` the
        triangle's unit normal, ``d`` the unit view ray); raise it to drop
        grazing, stretched samples near the silhouette.
    depth_tolerance : float
        Relative depth slack of the z-buffer test.

    Returns
    -------
    isomap : (size, size, 3) float32
        BGR in [0, 255]; 0 where not visible.
    mask : (size, size) bool
        Visible texels.
    """
    X_cam = np.asarray(X_cam, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    h, w = frame.shape[:2]
    tri, b, cov = texture_raster(texcoords, F, size)  # b: affine in texture space = affine on the 3D triangle
    n = len(tri)
    p, depth, visible = np.empty((n, 2)), np.empty(n), np.empty(n, np.bool_)
    _texel_samples(tri, b, F, X_cam, uv, w, h, float(facing_threshold), p, depth, visible)

    img = rasterize(uv, X_cam[:, 2], F, w, h, bbox="mesh")
    if visible.any():
        zb = img.depth_at(p[visible])
        ok = depth[visible] <= zb * (1.0 + depth_tolerance)
        visible[np.flatnonzero(visible)[~ok]] = False

    mapx = np.full((size, size), -1.0, np.float32)
    mapy = np.full((size, size), -1.0, np.float32)
    mapx[cov], mapy[cov] = p[:, 0], p[:, 1]
    iso = cv2.remap(np.asarray(frame, dtype=np.float32), mapx, mapy, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    mask = np.zeros((size, size), bool)
    mask[cov] = visible
    iso[~mask] = 0
    return iso, mask


def render_textured(
    isomap: np.ndarray,
    X_cam: np.ndarray,
    uv: np.ndarray,
    F: np.ndarray,
    texcoords: np.ndarray,
    width: int,
    height: int,
    background: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Render the mesh textured with an isomap (z-buffered, perspective-correct, bilinear).

    Parameters
    ----------
    isomap : (S, S, 3) float or uint8
        BGR texture in [0, 255]; holes should be filled first (:func:`fill_holes`).
    X_cam : (N, 3) float
        Camera-space vertices; only Z is used (depth test, perspective correction).
    uv : (N, 2) float
        Projected vertices (pixels).
    F : (F, 3) int
    texcoords : (N, 2) float
    width, height : int
    background : (height, width, 3) uint8, optional
        Image under the mesh; black when None.

    Returns
    -------
    image : (height, width, 3) uint8
    mask : (height, width) bool
        Pixels the mesh covers.
    """
    F = np.asarray(F, dtype=np.int64)
    size = isomap.shape[0]
    image = np.zeros((height, width, 3), np.uint8) if background is None else background.copy()
    if image.shape != (height, width, 3):
        raise ValueError(f"background is {image.shape}, expected {(height, width, 3)}")
    r = rasterize(uv, np.asarray(X_cam)[:, 2], F, width, height, bbox="mesh")
    mask = np.zeros((height, width), bool)
    if r.triangle.size == 0:
        return image, mask
    t = r.interpolate(texture_pixels(texcoords, size), F).astype(np.float32)
    tex = cv2.remap(np.asarray(isomap, dtype=np.float32), t[..., 0], t[..., 1], cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    box = image[r.slices]
    box[r.mask] = np.clip(np.rint(tex[r.mask]), 0, 255).astype(np.uint8)
    mask[r.slices] = r.mask
    return image, mask


def fill_holes(isomap: np.ndarray, mask: np.ndarray, *, erode: int = 0, smooth: float = 0.0) -> np.ndarray:
    """Fill the texels outside ``mask`` with the colour of the nearest texel inside.

    Parameters
    ----------
    isomap : (S, S, 3) float
    mask : (S, S) bool
        Valid texels.
    erode : int
        First shrink ``mask`` by this many texels (drops the unreliable rim of
        samples next to the silhouette, where background bleeds in).
    smooth : float
        Gaussian sigma (texels) applied to the filled texels only, which hides
        the streaks of nearest-colour filling.

    Returns
    -------
    (S, S, 3) float32
    """
    valid = mask.astype(np.uint8)
    if erode > 0:
        valid = cv2.erode(valid, np.ones((2 * erode + 1, 2 * erode + 1), np.uint8))
    if not valid.any():
        raise ValueError("the isomap has no valid texel to fill from")
    # distanceTransform measures distance to the nearest zero: make valid texels the zeros.
    _, labels = cv2.distanceTransformWithLabels(1 - valid, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
    flat = np.flatnonzero(valid)  # each valid texel has its own label; map labels back to texels
    labels = labels.ravel()
    source = np.zeros(labels.max() + 1, np.int64)
    source[labels[flat]] = flat
    out = np.asarray(isomap, dtype=np.float32).reshape(-1, 3)[source[labels]].reshape(np.shape(isomap))
    if smooth > 0:
        blurred = cv2.GaussianBlur(out, (0, 0), smooth)
        np.copyto(out, blurred, where=(valid == 0)[..., None])  # the filled texels only
    return out
