"""The quality of the live stream as shipped: what a speed-up of ``workbench stream`` must not lower.

``workbench bench runtime --quality`` streams a clip file in, H.264 out, with the shipped settings
(:class:`workbench.stream.editor.StreamSettings`, its encoder included), and measures the output
against the input it was made from:

* **round trip**: no edit (the identity re-rendered as it was fitted), no background warp; the PSNR
  (dB) and mean CIEDE2000 (colour-science) over the face (the hull of the fitted mesh in each frame):
  what re-rendering and the encoder cost;
* with the bench edit and the background warp:

  - **flow jump**: across the outline of the rendered face, the jump of the dense optical flow (DIS,
    output -> input) between 4 px inside and 4 px outside (px; mean and 95th percentile over every
    ``step``-th frame): 0 for one continuous warp, large at a seam (:func:`seam_jumps`);
  - **flicker**: how much the change that the stream makes to a frame (output minus input) itself
    changes from one frame to the next, over the face and its surroundings (the edited mesh's hull
    grown by a fifth): RMS grey levels (0: the edit moves with the face and the encoder adds no
    noise that varies). A ratio of the output's frame-to-frame change to the input's was tried first
    and rejected: an encoder that drops motion (libx264 veryfast at crf 23 on d13 at 1080p) made the
    output "steadier than the input" (-0.75 dB) while its PSNR fell by 2 dB;
  - **content distance** (paper sec. 9.3): the mean distance of each frame's dlib face descriptor to
    the first frame's (:mod:`workbench.evaluate.content`);

* **NME**: the stream's fitted landmarks against its tracked ones (inner points, by the eye distance).

Each stream's frames also go, before the encoder, to a lossless file, and every figure is measured
on it too (``lossless``): the pipeline alone. An encoder moves the flow jump and the content distance
either way: on d13 at 1080p, veryfast / crf 18 gave a flow jump 0.014 px *lower* and a content
distance 0.0023 lower than the lossless output of the same stream (95 % intervals of a paired
bootstrap over frames exclude 0). So an encoder is judged by how far it moves a figure from the
pipeline's own, not by whether it moves it down (docs/stream.md, "The encoder").

The measures take only the stream's public pieces (a source, the editor, ``run_stream``'s per-frame
callback and a sink), so the same module measures an older checkout of the code: the "before" of a
speed-up (docs/stream.md says how).
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import cv2
import numpy as np


def seam_jumps(original: np.ndarray, rendered: np.ndarray, mask: np.ndarray, min_length: int = 40) -> list:
    """Per outline of ``mask``: the jump of the dense optical flow across it, px.

    Parameters
    ----------
    original, rendered : (h, w, 3) uint8
        The input frame and the output made from it.
    mask : (h, w) bool
        The rendered face; each of its outlines (outer and holes, such as an open mouth) longer than
        ``min_length`` px is measured.

    Returns
    -------
    list of (n,) float
        For each outline, at each of its points, ``|flow(outside) - flow(inside)|`` with the flow from
        ``rendered`` to ``original`` (where each output pixel samples from) taken 4 px either side.
    """
    g = lambda x: cv2.cvtColor(x, cv2.COLOR_BGR2GRAY)  # noqa: E731
    flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(g(rendered), g(original), None)
    h, w = mask.shape
    m8 = mask.astype(np.uint8)
    out = []
    for c in cv2.findContours(m8, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)[0]:
        if len(c) < min_length:
            continue
        c = c.reshape(-1, 2).astype(float)
        tangent = np.roll(c, -3, 0) - np.roll(c, 3, 0)
        n = np.stack([tangent[:, 1], -tangent[:, 0]], 1)
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-9
        a = np.rint(c - 4 * n).astype(int).clip(0, [w - 1, h - 1])
        b = np.rint(c + 4 * n).astype(int).clip(0, [w - 1, h - 1])
        swap = m8[a[:, 1], a[:, 0]] == 0  # a inside the face, b outside
        a[swap], b[swap] = b[swap].copy(), a[swap].copy()
        ok = (m8[a[:, 1], a[:, 0]] > 0) & (m8[b[:, 1], b[:, 0]] == 0)
        out.append(np.linalg.norm(flow[b[ok, 1], b[ok, 0]] - flow[a[ok, 1], a[ok, 0]], axis=1))
    return out


def flicker_rms(outputs, inputs, masks: dict) -> float:
    """How much a change made to a video itself changes from frame to frame, RMS grey levels.

    Parameters
    ----------
    outputs, inputs : sequences of (h, w, 3) uint8
        The frames made and the frames they were made from.
    masks : dict of int to (h, w) bool
        The pixels measured in frame ``i``; a pair of frames counts where both have a mask (the union).

    Returns
    -------
    float
        ``sqrt(mean((out_t - in_t) - (out_t-1 - in_t-1))^2)`` over the masked pixels of every counted
        pair; 0 when the change is the same in every frame (or there is none); NaN without a pair.
    """
    sq = []
    for i in range(1, min(len(outputs), len(inputs))):
        if i in masks and i - 1 in masks:
            m = masks[i] | masks[i - 1]
            change = (outputs[i][m].astype(float) - inputs[i][m]) - (outputs[i - 1][m].astype(float) - inputs[i - 1][m])
            sq.append(np.mean(change ** 2))
    return float(np.sqrt(np.mean(sq))) if sq else float("nan")


def _stream(model, edit, clip: Path, focal: float, background: str, out: Path, keep) -> None:
    """Stream ``clip`` through the editor as shipped into ``out``, and its frames before the encoder into
    ``out``'s ``.lossless.mkv`` sibling; ``keep(i, editor, result)`` sees each frame."""
    from workbench.stream.editor import StreamEditor, StreamSettings
    from workbench.stream.runner import run_stream
    from workbench.stream.sinks import _Tee
    from workbench.stream.sources import FileStream
    from workbench.video.encode import VideoEncoder

    src = FileStream(clip)
    settings = StreamSettings(background=background, focal=focal, report_every=0)
    ed = StreamEditor(model, edit, (src.width, src.height), settings)
    options = settings.encoder_options() if hasattr(settings, "encoder_options") else {}  # older checkouts
    with VideoEncoder(out, src.fps, (src.width, src.height), **options) as enc, \
            VideoEncoder(_lossless(out), src.fps, (src.width, src.height), lossless=True) as exact:
        run_stream(src, ed, _Tee([enc, exact]), report=None, on_frame=lambda i, r: keep(i, ed, r))


def _lossless(out: Path) -> Path:
    return out.with_suffix(".lossless.mkv")


def _hull(ed, X: np.ndarray, shape: tuple, grow: float = 0.0) -> np.ndarray:
    """(h, w) bool: the convex hull of the projected mesh ``X``, grown by ``grow`` of its size."""
    from workbench.render.background import face_hull_mask

    uv = ed._project(X)
    if grow:
        c = uv.mean(0)
        uv = c + (uv - c) * (1 + grow)
    return face_hull_mask(uv, shape)


def face_psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """PSNR (dB) of frame ``a`` against ``b`` (both (h, w, 3) uint8) over the pixels of ``mask``."""
    d = a[mask].astype(float) - b[mask]
    return float(10 * np.log10(255**2 / max(np.mean(d**2), 1e-12)))


def face_ciede2000(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """Mean CIEDE2000 (colour-science) of BGR frame ``a`` against ``b`` over the pixels of ``mask``."""
    import colour

    la, lb = (colour.XYZ_to_Lab(colour.sRGB_to_XYZ(x[mask][:, ::-1] / 255.0)) for x in (a, b))
    return float(colour.delta_E(la, lb, method="CIE 2000").mean())


def _face_pixels(ed, X: np.ndarray, shape: tuple) -> np.ndarray:
    """(h, w) bool: the pixels the mesh ``X`` covers (front faces), as the renderer draws it."""
    from workbench.render.raster import rasterize

    uv = ed._project(X)
    r = rasterize(uv, X[:, 2], ed.F, shape[1], shape[0], bbox="mesh", cull_backfaces=True)
    mask = np.zeros(shape, bool)
    mask[r.slices] = r.mask
    return mask


def stream_quality(model, v: dict, clip: Path, focal: float, out_dir: Path, *, step: int = 10,
                   content: bool = True) -> dict:
    """The quality measures of the module docstring for one clip.

    Parameters
    ----------
    model : SFMModel
    v : dict
        :func:`workbench.evaluate.bench_transfer.edited_video`'s: ``edit`` (the bench edit).
    clip : path
        The H.264 clip streamed (its decoded frames are the reference).
    focal : float
        The clip's focal length, px.
    step : int
        Every ``step``-th frame is measured for the flow jump.
    content : bool
        Also the content distance (dlib descriptors, about 40 ms a frame).

    Returns
    -------
    dict
        ``round_trip_psnr_db``, ``round_trip_ciede2000``, ``flow_jump_px`` (mean), ``flow_jump_p95_px``,
        ``flicker_rms`` (grey levels), ``content_distance``, ``nme``, ``frames``, ``seconds``, and
        ``lossless``: the same figures (but ``nme``) of the stream's frames before the encoder.
    """
    from workbench.model.landmarks import normalised_error
    from workbench.video.io import open_frames

    t_start = time.perf_counter()
    ref = [f for _, f in open_frames(clip).frames()]
    shape = ref[0].shape[:2]
    out_dir.mkdir(parents=True, exist_ok=True)

    # Round trip: the fitted identity rendered unchanged, no background warp.
    noop = copy.copy(v["edit"])
    noop.edited_identity_vertices = noop.identity_vertices
    noop.edited_expression_basis = None
    hulls, nme = {}, []

    def keep_rt(i, ed, r):
        if r.face:
            X, _ = ed.meshes(r.fit)
            hulls[i] = _hull(ed, X, shape)
            nme.append(normalised_error(r.fit.fitted_landmarks[None], r.landmarks[None], model.inner_landmarks)[0])

    def round_trip(path: Path) -> dict:
        psnr, de = [], []
        for i, (_, a) in enumerate(open_frames(path).frames()):
            if i in hulls:
                psnr.append(face_psnr(a, ref[i], hulls[i]))
                if i % step == 0:
                    de.append(face_ciede2000(a, ref[i], hulls[i]))
        return {"round_trip_psnr_db": float(np.mean(psnr)), "round_trip_ciede2000": float(np.mean(de))}


    # The bench edit with the background warp.
    faces, around, marks = {}, {}, {}

    def keep_edit(i, ed, r):
        if r.face:
            _, Xh = ed.meshes(r.fit)
            around[i] = _hull(ed, Xh, shape, grow=0.2)
            marks[i] = r.landmarks.copy()
            if i % step == 0:
                faces[i] = _face_pixels(ed, Xh, shape)

    def edited(path: Path) -> dict:
        outs = [f for _, f in open_frames(path).frames()]
        jumps = []
        for i, m in faces.items():
            per = seam_jumps(ref[i], outs[i], m)
            if per:
                jumps.append(max(per, key=len))  # the outer outline: the longest
        jumps = np.concatenate(jumps) if jumps else np.zeros(0)
        cd = float("nan")
        if content:
            from workbench.evaluate.content import FaceEmbedder, distance_curve, embed_frames

            L = [marks.get(i) for i in range(len(outs))]
            cd = float(np.nanmean(distance_curve(embed_frames(outs, embedder=FaceEmbedder(), landmarks=L))[1:]))
        return {"flow_jump_px": float(jumps.mean()) if jumps.size else float("nan"),
                "flow_jump_p95_px": float(np.percentile(jumps, 95)) if jumps.size else float("nan"),
                "flicker_rms": flicker_rms(outs, ref, around), "content_distance": cd}

    rt_path, edit_path = out_dir / f"{clip.stem}_quality_roundtrip.mp4", out_dir / f"{clip.stem}_quality_edit.mp4"
    try:
        _stream(model, noop, clip, focal, "none", rt_path, keep_rt)
        result, exact = round_trip(rt_path), round_trip(_lossless(rt_path))
        _stream(model, v["edit"], clip, focal, "warp", edit_path, keep_edit)
        result.update(edited(edit_path))
        exact.update(edited(_lossless(edit_path)))
    finally:
        for p in (rt_path, _lossless(rt_path), edit_path, _lossless(edit_path)):
            p.unlink(missing_ok=True)
    return {**result, "nme": float(np.mean(nme)), "lossless": exact, "frames": len(ref),
            "seconds": time.perf_counter() - t_start}
