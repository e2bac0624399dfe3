"""``workbench bench render``: re-rendering quality and speed, beside the paper and the 2D baseline.

* Round trip without an edit on d18 (lossless): face-region PSNR and mean
  CIEDE2000 (colour-science) in direct and isomap modes.
* Speed at 360p/480p/720p/1080p: d18 frames scaled to each height and padded
  to 16:9, the Performance scaled with them (exact: intrinsics scale, the
  pad shifts the principal point); rendering, background warp, the 2D
  baseline, and the whole per-frame pipeline's FPS (tracking + fit, one
  transfer solve, rendering, with and without the background), beside the
  paper's Table 2.
* Content distance (sec. 9.3) of our render and of the 2D baseline on the
  same edit, on d18 and d13: mean L2 distance of each frame's dlib face
  embedding to the first frame's.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import cv2
import numpy as np

PAPER_RENDER_MS = {360: 16.6, 480: 20.5, 720: 82.6, 1080: 98.6}
PAPER_BG_MS = {360: 18.8, 480: 21.6, 720: 28.1, 1080: 34.2}
PAPER_FPS = {360: 29.3, 480: 26.9, 720: 9.7, 1080: 8.4}
PAPER_FPS_BG = {360: 19.2, 480: 16.8, 720: 7.6, 1080: 6.2}


def scale_points(points: np.ndarray, height: int, size: tuple) -> np.ndarray:
    """Pixel positions (..., 2) in a frame of ``size`` (w, h) -> in that frame scaled to ``height`` and padded."""
    w, h = size
    s = height / h
    pad = (int(round(height * 16 / 9)) - int(round(w * s))) // 2
    return (np.asarray(points) + 0.5) * s - 0.5 + np.array([pad, 0.0])


def scaled_performance(perf, height: int):
    """The Performance of d18 scaled to ``height`` and padded to 16:9 (see :func:`scaled_frame`)."""
    size = tuple(int(v) for v in perf.image_size)
    p = copy.copy(perf)
    p.focal = perf.focal * height / size[1]
    p.principal_point = scale_points(perf.principal_point, height, size)
    p.image_size = np.array([int(round(height * 16 / 9)), height])
    p.landmarks = scale_points(perf.landmarks, height, size)
    p.fitted_landmarks = scale_points(perf.fitted_landmarks, height, size)
    return p


def scaled_frame(frame: np.ndarray, height: int) -> np.ndarray:
    """A frame scaled to ``height`` lines and padded (edge colour) to 16:9."""
    h, w = frame.shape[:2]
    s = height / h
    f = cv2.resize(frame, (int(round(w * s)), height), interpolation=cv2.INTER_LINEAR)
    width = int(round(height * 16 / 9))
    pad = (width - f.shape[1]) // 2
    return cv2.copyMakeBorder(f, 0, 0, pad, width - f.shape[1] - pad, cv2.BORDER_REPLICATE)


def round_trip(perf, video, model, out_dir: Path) -> dict:
    """Face-region PSNR and mean CIEDE2000 of a no-edit round trip, per mode (lossless, no background warp)."""
    import colour

    from workbench.render.compose import RenderSettings
    from workbench.render.pipeline import face_hull_mask, render_video
    from workbench.video.io import open_frames

    out = {}
    for mode in ("direct", "isomap"):
        path = out_dir / f"roundtrip_{mode}.mp4"
        render_video(open_frames(video), perf, path, texcoords=model.texcoords,
                     settings=RenderSettings(mode=mode), background="none", lossless=True)
        psnr, de = [], []
        for (t, a), (_, b) in zip(open_frames(path).frames(), open_frames(video).frames()):
            m = face_hull_mask(perf.project(perf.camera_vertices(t)), a.shape)
            d = a[m].astype(float) - b[m]
            psnr.append(10 * np.log10(255**2 / max(np.mean(d**2), 1e-12)))
            if t % 20 == 0:
                la, lb = (colour.XYZ_to_Lab(colour.sRGB_to_XYZ(x[m][:, ::-1] / 255.0)) for x in (a, b))
                de.append(colour.delta_E(la, lb, method="CIE 2000").mean())
        out[mode] = (float(np.mean(psnr)), float(np.mean(de)))
    return out


def speed(perf, edit, video, model, *, heights=(360, 480, 720, 1080), n_frames: int = 60) -> list:
    """Per-frame ms of rendering, background warp and the 2D baseline at each size."""
    from workbench.plugins import load
    from workbench.render.background import BackgroundAnchors
    from workbench.render.compose import FaceRenderer, RenderSettings
    from workbench.render.pipeline import face_hull_mask
    from workbench.video.io import open_frames
    from workbench_plugins.warp2d import propagate_edit

    frames = [f for _, f in open_frames(video).frames(0, n_frames)]
    warper = load("workbench.warpers_2d", "2d-mls")
    rows = []
    for h in heights:
        p = scaled_performance(perf, h)
        fr = [scaled_frame(f, h) for f in frames]
        settings = RenderSettings()
        mean = np.full((settings.size_for(h), settings.size_for(h), 3), 128, np.float32)
        renderer = FaceRenderer(p.triangles, model.texcoords, mean, settings)
        t_render = t_bg = t_2d = 0.0
        anchors = None
        for t, frame in enumerate(fr):
            X = p.camera_vertices(t)
            Xh = p.camera_vertices(t, edit.edited_identity_vertices)
            t0 = time.perf_counter()
            gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
            face = face_hull_mask(p.project(X), frame.shape)
            if anchors is None:
                anchors = BackgroundAnchors(gray, face)
            pts = anchors.update(gray, face)
            t1 = time.perf_counter()
            renderer.render(frame, X, Xh, p.focal, p.principal_point, anchors=pts)
            t2 = time.perf_counter()
            renderer.render(frame, X, Xh, p.focal, p.principal_point)
            t3 = time.perf_counter()
            size = tuple(int(v) for v in perf.image_size)
            L0, L0h = scale_points(edit.landmarks, h, size), scale_points(edit.edited_landmarks, h, size)
            warper.warp(frame, p.landmarks[t], propagate_edit(L0, L0h, p.landmarks[t]))
            t4 = time.perf_counter()
            if t >= 2:  # the first frames compile numba kernels and build the SIFT anchors
                # background: the anchors' tracking and what rendering with the warp costs over rendering
                # without it (the outline handles, the MLS map, the larger remap)
                t_render += t3 - t2
                t_bg += (t2 - t0) - (t3 - t2)
                t_2d += t4 - t3
        n = len(fr) - 2
        rows.append({"height": h, "width": int(p.image_size[0]), "render_ms": 1000 * t_render / n,
                     "background_ms": 1000 * t_bg / n, "baseline_2d_ms": 1000 * t_2d / n})
    return rows


def content_distances(model, out_dir: Path, *, max_frames: int | None = None) -> dict:
    """Mean content distance of ours and of the 2D baseline, on d18 and d13, with the bench's sketch."""
    from workbench.evaluate.bench_transfer import edited_video
    from workbench.evaluate.content import FaceEmbedder, content_distance, write_curves
    from workbench.render.pipeline import render_video
    from workbench.video.io import open_frames

    emb = FaceEmbedder()
    out = {}
    for name in ("liveportrait_d18.mp4", "liveportrait_d13.mp4"):
        v = edited_video(name, model)
        video, perf, edit, t0 = v["video"], v["perf"], v["edit"], v["t0"]
        stop = perf.n_frames if max_frames is None else min(max_frames, perf.n_frames)
        curves = {}
        for method in ("3d", "2d-mls"):
            path = out_dir / f"{Path(name).stem}_{method}.mp4"
            render_video(open_frames(video), perf, path, texcoords=model.texcoords,
                         edit=edit, method=method, frames=(0, stop))
            curves[method] = content_distance((f for _, f in open_frames(path).frames()), embedder=emb)
        curves["original"] = content_distance((f for _, f in open_frames(video).frames(0, stop)), embedder=emb)
        write_curves(curves, out_dir / f"{Path(name).stem}_content.png", out_dir / f"{Path(name).stem}_content.csv")
        out[name] = {k: float(np.nanmean(v[1:])) for k, v in curves.items()}
        out[name]["t0"] = t0
    return out


def run(args) -> int:
    from workbench.core.paths import demo_video
    from workbench.evaluate.bench_transfer import bench_edit
    from workbench.fitting.pipeline import fit_file
    from workbench.model.sfm import load_model

    t_start = time.perf_counter()
    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = load_model()
    result, _ = fit_file(demo_video(), model=model)
    perf = result.performance
    _, edit = bench_edit(perf, 40, model)

    rt = round_trip(perf, demo_video(), model, out_dir)
    print("== no-edit round trip on d18 (all 216 frames, lossless, background warp off) ==")
    print(f"  direct: face PSNR {rt['direct'][0]:.1f} dB (target >= 40), mean CIEDE2000 {rt['direct'][1]:.3f} "
          f"(target <= 1.0)")
    print(f"  isomap: face PSNR {rt['isomap'][0]:.1f} dB (target >= 30), mean CIEDE2000 {rt['isomap'][1]:.3f}")

    from workbench.evaluate.bench_fit import speed as fit_speed

    fit_rows = {r["height"]: r for r in fit_speed(model, None, n_frames=60)}
    rows = speed(perf, edit, demo_video(), model)
    # One transfer solve after factorisation, measured here (the per-frame share of deformation transfer).
    from workbench.evaluate.bench_transfer import solve_times

    transfer_ms = 1000 * float(np.median(solve_times(edit, 20)[0]))
    print("\n== speed, ms per frame (d18 scaled and padded to 16:9; the bench sketch) ==")
    print(f"{'size':>10s} {'render':>7s} {'paper':>6s} {'bg':>6s} {'paper':>6s} {'2D MLS':>7s} "
          f"{'fit':>6s} {'FPS':>6s} {'paper':>6s} {'FPS+bg':>7s} {'paper':>6s}")
    for r in rows:
        h = r["height"]
        fit_ms = fit_rows[h]["total_ms"]
        fps = 1000 / (fit_ms + transfer_ms + r["render_ms"])
        fps_bg = 1000 / (fit_ms + transfer_ms + r["render_ms"] + r["background_ms"])
        print(f"{r['width']:>5d}x{h:<4d} {r['render_ms']:7.2f} {PAPER_RENDER_MS[h]:6.1f} {r['background_ms']:6.2f} "
              f"{PAPER_BG_MS[h]:6.1f} {r['baseline_2d_ms']:7.2f} {fit_ms:6.2f} {fps:6.1f} {PAPER_FPS[h]:6.1f} "
              f"{fps_bg:7.1f} {PAPER_FPS_BG[h]:6.1f}")
    print(f"FPS = 1000 / (fit + transfer solve {transfer_ms:.2f} ms + render [+ bg]); decode and encode excluded")
    print("targets at 720p: render <= 8 ms, background <= 10 ms, FPS >= 40, FPS with background >= 25")

    if not args.no_content:
        cd = content_distances(model, out_dir)
        print("\n== content distance (dlib face embedding, mean L2 to the first frame; lower = more consistent) ==")
        for name, v in cd.items():
            print(f"  {name} (edit on frame {v['t0']}): ours {v['3d']:.3f}, 2D MLS baseline {v['2d-mls']:.3f}, "
                  f"unedited original {v['original']:.3f}")
        print(f"  curves: {out_dir}/*_content.png, *.csv")
    print(f"\n(bench took {time.perf_counter() - t_start:.0f} s)")
    return 0
