"""Synthetic face videos with exact ground truth, for testing trackers and fitters.

A random identity (drawn from the PCA prior) performs a known, smooth
expression sequence and head motion in front of a static pinhole camera. The
face is textured with the isomap of a real photo (fitted with
:func:`workbench.fitting.fit_video.fit_file`), so detectors see a real face,
and rendered over a mildly textured backdrop. Every quantity that made the
video is returned: identity, expressions, poses, camera and the exact 2D
landmarks.

Landmark definition. Fixed landmarks use the SFM mapping
(:attr:`~workbench.model.sfm.FaceModel.landmark_to_vertex`); the inner mouth
corners 60 and 64, which the SFM leaves undefined, use the outer corners'
vertices (48, 54). The sliding jaw points 0-7 and 9-16 are placed as a
detector places them: on the face's projected *outline* (the convex hull of
the projected mesh, see :func:`workbench.model.landmarks.outline_jaw_landmarks`), spaced by equal arc
length from the outer eye corners' height down to the chin (landmark 8).
Frontally the outline is the mask edge (the SFM's jaw line); under a head
turn the far side's points slide onto the cheek's silhouette.
``landmark_vertices`` gives, for jaw points, the mesh vertex nearest to each
outline point; ``landmark_visible`` reports the z-buffer visibility of each
landmark's vertex.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from workbench import __version__
from workbench.core.camera import R_FRONTAL, head_rotation, project, transform
from workbench.core.errors import InputFileError
from workbench.core.io import atomic_path
from workbench.model.expressions import ExpressionBasis
from workbench.model.landmarks import outline_jaw_landmarks
from workbench.model.sfm import FaceModel
from workbench.render.isomap import extract_isomap, fill_holes, render_textured
from workbench.render.raster import rasterize

FORMAT = "workbench.synthetic"
FORMAT_VERSION = 1

#: Photo whose isomap textures the face by default, relative to the shared data directory.
DEFAULT_TEXTURE = Path("faces") / "eos_300w" / "image_0010.png"
TEXTURE_SIZE = 512
#: Render at this many samples per pixel side, then area-average (anti-aliased outline).
SUPERSAMPLE = 2
FPS = 30.0
IDENTITY_SIGMA = 0.8
FACE_HEIGHT_FRACTION = 0.4
#: Head pivot in the model frame (mm): about the centre of the head, behind the face.
PIVOT = np.array([0.0, -10.0, -85.0])
#: Maximum absolute yaw, pitch and roll in degrees.
POSE_LIMITS = np.array([25.0, 10.0, 5.0])
#: Expressions animated (name: peak coefficient); names the basis lacks are skipped.
EXPRESSIONS = {"jaw_open": 0.7, "lips_part": 0.3, "happiness": 0.6, "mouth_corners_up": 0.5, "surprise": 0.3,
               "brow_raise_right": 0.4, "brow_raise_left": 0.4}
#: A landmark is visible when a pixel within this many pixels (square window) shows it or nothing.
VISIBILITY_RADIUS = 2
_WINDOW = [np.array([dx, dy]) for dx in range(-VISIBILITY_RADIUS, VISIBILITY_RADIUS + 1)
           for dy in range(-VISIBILITY_RADIUS, VISIBILITY_RADIUS + 1)]
#: Frames over which motion eases in after the still segment.
EASE_FRAMES = 8
#: Mouth-cavity colour (BGR) and its depth behind the lips (mm).
MOUTH_COLOUR = (40.0, 38.0, 80.0)
MOUTH_DEPTH = 20.0
#: Texture region kept for the mouth cavity: a corner the SFM's UV layout leaves empty.
MOUTH_TEXCOORD = (0.02, 0.98)


def _smooth_signals(rng, n: int, t: np.ndarray, periods: tuple) -> np.ndarray:
    """(n, T) sums of two sinusoids in [-1, 1], periods (frames) drawn from ``periods``."""
    P = rng.uniform(*periods, size=(n, 2))
    phi = rng.uniform(0, 2 * np.pi, size=(n, 2))
    w = rng.uniform(0.3, 0.7, size=(n, 1))
    w = np.concatenate([w, 1 - w], axis=1)
    return np.einsum("nk,nkt->nt", w, np.sin(2 * np.pi * t[None, None, :] / P[..., None] + phi[..., None]))


@lru_cache(maxsize=4)
def _mouth_cavity(model: FaceModel):
    """Cap the mesh's inner holes (the SFM's mouth slit) with cavities textured by the mouth colour.

    Returns
    -------
    F : (F + C, 3) int
        The model's triangles plus the caps'.
    texcoords : (N + M, 2) float
    augment : callable
        ``(N, 3)`` vertices -> ``(N + M, 3)``: copies of the hole-rim
        vertices (they carry the mouth texcoord) and each hole's centre pushed
        ``MOUTH_DEPTH`` into the head.
    """
    F = model.triangles
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(E, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = E[counts[inverse.ravel()] == 1]
    inner = boundary[~np.isin(boundary[:, 0], model.boundary_loop)]
    nxt = dict(inner.tolist())
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        loops.append(np.array(loop))
    n = model.n_vertices
    caps, rims, offset = [], [], n
    for loop in loops:
        k = len(loop)
        rim = offset + np.arange(k)
        centre = offset + k
        # The rim runs a->b in the face's triangles; the cap traverses it b->a to keep the orientation.
        caps.append(np.stack([np.roll(rim, -1), rim, np.full(k, centre)], axis=1))
        rims.append(loop)
        offset += k + 1
    m = offset - n
    texcoords = np.vstack([model.texcoords, np.tile(MOUTH_TEXCOORD, (m, 1))])

    def augment(V: np.ndarray) -> np.ndarray:
        extra = []
        for loop in rims:
            extra.append(V[loop])
            extra.append(V[loop].mean(0, keepdims=True) + np.array([0.0, 0.0, -MOUTH_DEPTH]))
        return np.vstack([V] + extra)

    return np.vstack([F] + caps), texcoords, augment


def _background(rng, w: int, h: int) -> np.ndarray:
    """(h, w, 3) uint8: a muted vertical gradient with faint low-frequency mottling."""
    top, bottom = rng.uniform(90, 200, size=3), rng.uniform(60, 170, size=3)
    y = np.linspace(0.0, 1.0, h)[:, None, None]
    img = top * (1 - y) + bottom * y + np.zeros((1, w, 1))
    mottle = cv2.resize(rng.normal(0, 4, size=(6, 6, 3)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
    return np.clip(img + mottle, 0, 255).astype(np.uint8)


def default_texture_image(model: FaceModel | None = None) -> Path:
    """The photo of :data:`DEFAULT_TEXTURE` in the shared data directory.

    Looked up next to the model directory (``<shared>/models/sfm`` ->
    ``<shared>/data``), then as ``../shared/data`` from the current directory
    and from the repository.

    Raises
    ------
    InputFileError
        If it is in none of these places.
    """
    roots = []
    if model is not None:
        roots.append(Path(model.directory).parent.parent / "data")
    roots += [Path.cwd().parent / "shared" / "data", Path(__file__).resolve().parents[3] / "shared" / "data"]
    for root in roots:
        if (root / DEFAULT_TEXTURE).is_file():
            return root / DEFAULT_TEXTURE
    raise InputFileError(roots[-1] / DEFAULT_TEXTURE, "default texture photo not found; pass texture=PATH")


@lru_cache(maxsize=4)
def _photo_texture(path: str, model: FaceModel, size: int) -> np.ndarray:
    """Hole-filled isomap (size, size, 3) float32 of a photo's fitted face (fit once per process).

    The photo is fitted with fixed options (:data:`~workbench.fitting.fit.EXACT_LANDMARKS`: the
    detector's points taken to lie on their vertices), not the fitter's defaults: the texture decides
    where a render's features lie relative to the true mesh, so it must not change when the fitter
    being measured is tuned. In these textures dlib's points on the photo sit on the SFM vertices.
    """
    from workbench.fitting.fit import EXACT_LANDMARKS
    from workbench.fitting.fit_video import fit_file

    result, _ = fit_file(path, model=model, options=EXACT_LANDMARKS)
    perf = result.performance
    t = int(np.flatnonzero(perf.valid)[0])
    X = perf.camera_vertices(t)
    frame = cv2.imread(path, cv2.IMREAD_COLOR)
    if frame is None:  # a video: use its first fitted frame
        from workbench.video.io import open_frames

        frame = open_frames(path).read(perf.first_frame + t)
    iso, mask = extract_isomap(frame, X, perf.project(X), model.triangles, model.texcoords, size,
                               facing_threshold=0.1)
    # Drop the rim, where hair and background bleed in. (Mirroring the other face side was tried:
    # with a turned head that side is mostly shadow and hair, which looks worse than smooth skin.)
    filled = fill_holes(iso, mask, erode=2, smooth=6.0)
    filled.setflags(write=False)
    return filled


@dataclass(eq=False)
class Synthetic:
    """A synthetic video and its ground truth (T frames, K identity, E expression coefficients).

    Frames are rendered on demand: :attr:`frames` yields them in order (a
    fresh generator at every access), :meth:`render` gives one.

    Attributes
    ----------
    identity : (K,) float
        Identity coefficients u (PCA standard deviations).
    expression : (T, E) float
        Coefficients of ``basis``, within its bounds.
    rotation : (T, 3, 3) float
    translation : (T, 3) float
        Camera-space, mm: ``X = R v + t``.
    focal : float
        Pixels.
    principal_point : (2,) float
    image_size : (2,) int
        (width, height).
    landmarks : (T, 68, 2) float
        Exact projections of ``landmark_vertices``.
    noisy_landmarks : (T, 68, 2) float
        ``landmarks`` plus N(0, noise_px^2) per coordinate.
    landmark_vertices : (T, 68) int
        Vertex of each landmark (fixed picks, see the module docstring).
    landmark_visible : (T, 68) bool
        The landmark's vertex is not hidden by the face: within
        :data:`VISIBILITY_RADIUS` pixels a pixel shows it or the background.
    model : FaceModel
    basis : ExpressionBasis
    texture : (S, S, 3) float32
        BGR isomap the face is rendered with.
    background : (h, w, 3) uint8
    meta : dict
        Generation settings (seed, still_frames, noise_px, texture source...).
    """

    identity: np.ndarray
    expression: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    focal: float
    principal_point: np.ndarray
    image_size: np.ndarray
    landmarks: np.ndarray
    noisy_landmarks: np.ndarray
    landmark_vertices: np.ndarray
    landmark_visible: np.ndarray
    model: FaceModel
    basis: ExpressionBasis
    texture: np.ndarray
    background: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return self.expression.shape[0]

    def vertices(self, t: int) -> np.ndarray:
        """Model-space mesh (N, 3) of frame ``t``: identity plus expression."""
        return self.model.identity_mesh(self.identity) + np.tensordot(self.expression[t], self.basis.shapes, 1)

    def camera_vertices(self, t: int) -> np.ndarray:
        """Camera-space mesh (N, 3) of frame ``t``."""
        return transform(self.vertices(t), self.rotation[t], self.translation[t])

    def render(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``t``.

        Returns
        -------
        frame : (h, w, 3) uint8
            BGR.
        mask : (h, w) bool
            Pixels at least half covered by the face (mouth cavity included).
        """
        F, texcoords, augment = _mouth_cavity(self.model)
        w, h = (int(v) for v in self.image_size)
        s = SUPERSAMPLE
        X = augment(self.vertices(t)) @ self.rotation[t].T + self.translation[t]
        # Pixel centre i at 1x is the centre of sub-pixels s*i .. s*i+s-1.
        uv = s * project(X, self.focal, self.principal_point) + (s - 1) / 2.0
        bg = cv2.resize(self.background, (s * w, s * h), interpolation=cv2.INTER_NEAREST)
        img, mask = render_textured(self.texture, X, uv, F, texcoords, s * w, s * h, background=bg)
        frame = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        cover = cv2.resize(mask.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
        return frame, cover >= 0.5

    @property
    def frames(self):
        """Generator of the T frames, (h, w, 3) uint8 BGR each."""
        return (self.render(t)[0] for t in range(self.n_frames))

    def arrays(self) -> dict:
        """The ground-truth arrays by name (what :func:`write_synthetic` stores)."""
        return {k: np.asarray(getattr(self, k)) for k in GT_ARRAYS}


GT_ARRAYS = ("identity", "expression", "rotation", "translation", "focal", "principal_point", "image_size",
             "landmarks", "noisy_landmarks", "landmark_vertices", "landmark_visible")


def _texture(model: FaceModel, texture) -> tuple[np.ndarray, str]:
    """The isomap to render with and a description of its source, mouth-cavity texels painted."""
    if isinstance(texture, np.ndarray):
        if texture.ndim != 3 or texture.shape[0] != texture.shape[1] or texture.shape[2] != 3:
            raise ValueError(f"texture must be a square (S, S, 3) isomap, got {texture.shape}")
        iso, source = np.asarray(texture, np.float32).copy(), "array"
    else:
        path = Path(texture) if texture is not None else default_texture_image(model)
        if not path.is_file():
            raise InputFileError(path, "texture photo not found")
        iso, source = _photo_texture(str(path.resolve()), model, TEXTURE_SIZE).copy(), str(path.resolve())
    size = iso.shape[0]
    j, i = (int(c * size) for c in MOUTH_TEXCOORD)
    r = max(2, size // 64)
    iso[max(i - r, 0) : i + r + 1, max(j - r, 0) : j + r + 1] = MOUTH_COLOUR
    return iso, source


# Stays whole (about 110 lines): one generator whose steps share the random stream in a fixed order; split
# up, a piece drawn in another order would change every seed's video.
def make_synthetic(
    model: FaceModel,
    basis: ExpressionBasis,
    *,
    n_frames: int = 60,
    size: tuple = (480, 480),
    seed: int = 0,
    texture=None,
    still_frames: int = 0,
    noise_px: float = 0.0,
    pose_limits=POSE_LIMITS,
    focal_factor: float = 1.2,
) -> Synthetic:
    """Generate a synthetic performance with known ground truth.

    Parameters
    ----------
    model : FaceModel
    basis : ExpressionBasis
        The expression basis the sequence is made in (:data:`EXPRESSIONS`
        names it animates when the basis has them; otherwise its first two
        coefficients).
    n_frames : int
    size : (2,) int
        (width, height).
    seed : int
        Everything random (identity, motion, backdrop, noise) follows from it.
    texture : None, path-like or (S, S, 3) array
        None: the isomap of :func:`default_texture_image`; a path: the isomap
        of that photo (fitted on first use, about 2 s, then cached); an array:
        a ready, hole-free BGR isomap.
    still_frames : int
        Leading frames with a neutral expression and a frontal, constant pose;
        motion eases in over :data:`EASE_FRAMES` frames after them.
    noise_px : float
        Standard deviation (pixels) of the noise of ``noisy_landmarks``.
    pose_limits : (3,) float
        Largest absolute yaw, pitch and roll in degrees (default :data:`POSE_LIMITS`).
    focal_factor : float
        The camera's focal length in units of the image's longer side (1.2: a 45 degree field of view);
        the face is moved away with it, so that it fills the same share of the frame.

    Returns
    -------
    Synthetic
    """
    if n_frames < 1 or still_frames < 0 or noise_px < 0:
        raise ValueError("n_frames must be >= 1, still_frames and noise_px >= 0")
    w, h = int(size[0]), int(size[1])
    rng = np.random.default_rng(seed)
    T = int(n_frames)
    focal = focal_factor * max(w, h)
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])

    u = rng.normal(0.0, IDENTITY_SIGMA, size=model.n_identity)
    I = model.identity_mesh(u)

    # Time since the still segment and the ease-in envelope (1 everywhere without a still segment).
    tau = np.maximum(np.arange(T) - still_frames, 0).astype(np.float64)
    if still_frames > 0:
        x = np.clip(tau / EASE_FRAMES, 0, 1)
        env = x * x * (3 - 2 * x)
    else:
        env = np.ones(T)

    picked = [(basis.names.index(k), a) for k, a in EXPRESSIONS.items() if k in basis.names]
    if not picked:
        picked = [(k, 0.5) for k in range(min(2, basis.size))]
    idx = np.array([k for k, _ in picked])
    amp = np.minimum([a for _, a in picked], basis.upper[idx])
    # Each in [0, amp]: (1 + s) / 2 of a [-1, 1] signal; talking-speed periods of 0.5 to 2 s.
    sig = 0.5 * (1 + _smooth_signals(rng, len(idx), tau, (15.0, 60.0)))
    expression = np.zeros((T, basis.size))
    expression[:, idx] = (amp[:, None] * sig * env[None, :]).T
    expression = np.clip(expression, basis.lower, basis.upper)

    limits = np.asarray(pose_limits, dtype=np.float64)
    angles = limits[:, None] * _smooth_signals(rng, 3, tau, (40.0, 120.0)) * env[None, :]
    R = np.stack([head_rotation(*a) for a in angles.T])
    # Depth that makes the identity mesh FACE_HEIGHT_FRACTION of the frame height.
    Z = focal * np.ptp(I[:, 1]) / (FACE_HEIGHT_FRACTION * h)
    # Frontal, the centre of the mesh's bounding box is on the optical axis at depth Z; the head
    # turns about PIVOT, which drifts a little (3% of the frame sideways, 5% in depth).
    mid = 0.5 * (I.min(0) + I.max(0))
    pivot0 = R_FRONTAL @ (PIVOT - mid) + np.array([0.0, 0.0, Z])
    drift = np.array([0.03 * w * Z / focal, 0.03 * h * Z / focal, 0.05 * Z])[:, None]
    drift = drift * _smooth_signals(rng, 3, tau, (60.0, 150.0)) * env[None, :]
    translation = pivot0[None, :] + drift.T - R @ PIVOT

    background = _background(rng, w, h)
    iso, source = _texture(model, texture)
    L = model.landmark_to_vertex.copy()
    L[60], L[64] = L[48], L[54]
    meta = dict(format=FORMAT, version=FORMAT_VERSION, software=__version__, model=model.name,
                model_checksum=model.checksum, expression_basis=basis.name, expression_names=list(basis.names),
                n_frames=T, image_size=[w, h], fps=FPS, seed=int(seed), still_frames=int(still_frames),
                noise_px=float(noise_px), pose_limits=limits.tolist(), texture=source, identity_sigma=IDENTITY_SIGMA,
                face_height_fraction=FACE_HEIGHT_FRACTION, pivot=PIVOT.tolist(), supersample=SUPERSAMPLE,
                landmark_definition="SFM mapping; 60/64 = 48/54 vertices; jaw: outline points by arc length")
    syn = Synthetic(identity=u, expression=expression, rotation=R, translation=translation, focal=float(focal),
                    principal_point=c, image_size=np.array([w, h]), landmarks=np.empty((T, 68, 2)),
                    noisy_landmarks=np.empty((T, 68, 2)), landmark_vertices=np.tile(L, (T, 1)),
                    landmark_visible=np.empty((T, 68), bool), model=model, basis=basis, texture=iso,
                    background=background, meta=meta)
    for t in range(T):
        X = syn.camera_vertices(t)
        uv = project(X, focal, c)
        syn.landmarks[t] = uv[L]
        syn.landmarks[t, :17], syn.landmark_vertices[t, :17] = outline_jaw_landmarks(uv, L)
        Lt = syn.landmark_vertices[t]
        r = rasterize(uv, X[:, 2], model.triangles, w, h, bbox="mesh")
        # Visible: some pixel within VISIBILITY_RADIUS shows nothing nearer than the vertex. A plain
        # depth test at the nearest pixel fails on the outline, where depth changes steeply.
        zb = np.stack([r.depth_at(uv[Lt] + o) for o in _WINDOW], axis=1)
        syn.landmark_visible[t] = np.any(zb >= X[Lt, 2:3] * 0.99, axis=1)
    syn.noisy_landmarks[:] = syn.landmarks + rng.normal(0.0, noise_px, size=(T, 68, 2))
    return syn


def write_synthetic(syn: Synthetic, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``video.mp4`` and ``ground_truth.npz`` (arrays + ``meta`` JSON) into ``out_dir``, atomically.

    Returns
    -------
    (video path, ground-truth path)
    """
    from workbench.video.io import VideoWriter

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    video, gt = out / "video.mp4", out / "ground_truth.npz"
    with VideoWriter(video, FPS, tuple(int(v) for v in syn.image_size)) as writer:
        for frame in syn.frames:
            writer.write(frame)
    with atomic_path(gt, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, meta=np.array(json.dumps(syn.meta)), **syn.arrays())
    return video, gt


def _size(text: str) -> tuple:
    import argparse

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 480x480, got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"frame size {w}x{h} is too small")
    return w, h


def cmd_synth(args) -> int:
    """``workbench synth``: generate and write a synthetic video with ground truth."""
    from workbench.model.expressions import expression_basis
    from workbench.model.sfm import load_model

    model = load_model()
    syn = make_synthetic(model, expression_basis(model, args.basis), n_frames=args.frames, size=args.size,
                         seed=args.seed, texture=args.texture, still_frames=args.still, noise_px=args.noise)
    video, gt = write_synthetic(syn, args.output)
    print(f"wrote {video} ({syn.n_frames} frames, {args.size[0]}x{args.size[1]}) and {gt}")
    return 0


def add_synth_command(sub) -> None:
    """Register ``workbench synth`` on the sub-parsers object ``sub`` (from ``add_subparsers``)."""
    p = sub.add_parser("synth", help="render a synthetic face video with exact ground truth")
    p.add_argument("-o", "--output", required=True, help="directory for video.mp4 and ground_truth.npz")
    p.add_argument("--frames", type=int, default=60, help="number of frames (default 60)")
    p.add_argument("--size", type=_size, default=(480, 480), help="frame size WxH (default 480x480)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--still", type=int, default=0, help="leading frames with neutral, frontal, still face")
    p.add_argument("--noise", type=float, default=0.0, help="std. dev. (px) of the noisy landmarks")
    p.add_argument("--basis", default="extended", choices=("extended", "sfm"), help="expression basis")
    p.add_argument("--texture", help="photo whose fitted face textures the model (default: 300-W image_0010)")
    p.set_defaults(func=cmd_synth, io=((), ("output",)))
