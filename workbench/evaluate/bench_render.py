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
from typing import Mapping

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


def widescreen_performance(perf, height: int):
    """The Performance of d18 scaled to ``height`` and padded to 16:9 (see :func:`scaled_frame`)."""
    w, h = (int(v) for v in perf.image_size)
    s = height / h
    width = int(round(height * 16 / 9))
    return perf.scaled(s, image_size=(width, height), offset=((width - int(round(w * s))) // 2, 0.0))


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
    from workbench.evaluate.stream_quality import face_ciede2000, face_psnr
    from workbench.render.compose import RenderSettings
    from workbench.render.background import face_hull_mask
    from workbench.render.video_render import render_video
    from workbench.video.io import open_frames

    out = {}
    for mode in ("direct", "isomap"):
        path = out_dir / f"roundtrip_{mode}.mp4"
        render_video(open_frames(video), perf, path, texcoords=model.texcoords,
                     settings=RenderSettings(mode=mode), background="none", lossless=True)
        psnr, de = [], []
        for (t, a), (_, b) in zip(open_frames(path).frames(), open_frames(video).frames()):
            m = face_hull_mask(perf.project(perf.camera_vertices(t)), a.shape)
            psnr.append(face_psnr(a, b, m))
            if t % 20 == 0:
                de.append(face_ciede2000(a, b, m))
        out[mode] = (float(np.mean(psnr)), float(np.mean(de)))
    return out


def speed(perf, edit, video, model, *, heights=(360, 480, 720, 1080), n_frames: int = 60) -> list:
    """Per-frame ms of rendering, background warp and the 2D baseline at each size."""
    from workbench.plugins import load
    from workbench.render.background import VideoAnchors
    from workbench.render.compose import FaceRenderer, RenderSettings
    from workbench.video.io import open_frames
    from workbench.render.propagate import propagate_edit

    frames = [f for _, f in open_frames(video).frames(0, n_frames)]
    warper = load("workbench.warpers_2d", "2d-mls")
    rows = []
    for h in heights:
        p = widescreen_performance(perf, h)
        fr = [scaled_frame(f, h) for f in frames]
        settings = RenderSettings()
        mean = np.full((settings.size_for(h), settings.size_for(h), 3), 128, np.float32)
        renderer = FaceRenderer(p.triangles, model.texcoords, mean, settings)
        t_render = t_bg = t_2d = 0.0
        anchors = VideoAnchors()
        size = tuple(int(v) for v in perf.image_size)
        L0, L0h = scale_points(edit.landmarks, h, size), scale_points(edit.edited_landmarks, h, size)
        for t, frame in enumerate(fr):
            X = p.camera_vertices(t)
            Xh = p.camera_vertices(t, edit.edited_identity_vertices)
            t0 = time.perf_counter()
            pts = anchors.update(frame, p.project(X))
            renderer.render(frame, X, Xh, p.focal, p.principal_point, anchors=pts)
            t2 = time.perf_counter()
            renderer.render(frame, X, Xh, p.focal, p.principal_point)
            t3 = time.perf_counter()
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


#: Methods whose content distance is compared: ours, the paper's 2D baseline and the exact 2D warp.
CONTENT_METHODS = ("3d", "2d-mls", "2d-tps")
#: A control on d18 with the demo edit: the 2D baseline with the edit's landmark displacements
#: scaled by this factor. It measures a lower distance than the edit as drawn while its warp
#: visibly buckles, which shows what the metric rewards (docs/render.md).
CONTROL_SCALE = 2.0
CONTROL = f"2d-mls x{CONTROL_SCALE:g}"


def content_cases(model, fitted: Mapping | None = None) -> list:
    """The edits the content distance is measured with: dicts of name, video, perf, edit label, edit, t0.

    ``demo``: the demo's built-in strokes (bigger mouth, raised right brow, larger left eye) on d18
    frame 40, as ``workbench demo`` maps them; on d13 their landmark edit is carried to its most
    frontal frame by the similarity between the two frames' landmarks (:func:`propagate_edit`, the
    2D baseline's own propagation). ``bench``: the bench's sketch (bigger mouth, raised brow, wider
    jaw; :func:`workbench.evaluate.bench_transfer.demo_edit`) on each video's most frontal frame.
    ``fitted`` maps a video's file name to its Performance where the caller has fitted it already.
    """
    from workbench.core.paths import demo_strokes
    from workbench.evaluate.bench_transfer import edited_video
    from workbench.sketch.sketch_edit import map_sketch
    from workbench.sketch.strokes import load_sketch
    from workbench.transfer.identity_edit import transfer_edit
    from workbench.render.propagate import propagate_edit

    cases, demo = [], None
    for name in ("liveportrait_d18.mp4", "liveportrait_d13.mp4"):
        v = edited_video(name, model, (fitted or {}).get(name))
        perf = v["perf"]
        if demo is None:  # d18 comes first: the strokes were drawn on its frame 40
            demo = map_sketch(perf.landmarks[40], load_sketch(demo_strokes()))
        t0 = 40 if name == "liveportrait_d18.mp4" else v["t0"]
        L = perf.landmarks[t0]
        edit = transfer_edit(perf, t0, L, propagate_edit(demo.landmarks, demo.edited_landmarks, L), demo.edited,
                             model.boundary_loop)
        base = {"name": name, "video": v["video"], "perf": perf}
        cases += [{**base, "edit_name": "demo", "edit": edit, "t0": t0},
                  {**base, "edit_name": "bench", "edit": v["edit"], "t0": v["t0"]}]
    return cases


#: Frames turned more than this from the first frame (degrees) count as "turned" in the content distance.
TURNED_DEG = 6.0


def turn_from_first(rotation: np.ndarray) -> np.ndarray:
    """Angle (T,) in degrees of each frame's head rotation relative to the first frame's (geodesic).

    Parameters
    ----------
    rotation : (T, 3, 3) float
        Per-frame rotations (a Performance's ``rotation``).
    """
    from workbench.core.camera import rotation_angle

    R = np.asarray(rotation, np.float64)
    return rotation_angle(R, R[0])


def content_distances(model, out_dir: Path, *, max_frames: int | None = None,
                      fitted: Mapping | None = None) -> list:
    """Content distance of ours and of the 2D warps on d18 and d13, with the demo's and the bench's edit.

    Each render is lossless (encoder noise would otherwise move the curves by about as much as the
    methods differ) and deleted once embedded. Per case and method: the mean distance to the first
    frame (``mean``, the paper's Content Distance) and the edit's strength (``strength``: the mean
    distance of each edited frame's descriptor to the unedited frame's: how much each method changes
    the face); and the mean over the frames whose head turned more than
    :data:`TURNED_DEG` from the first frame's (``turned``, with their count ``n_turned``), where the
    paper claims its advantage. For d18 with the demo edit, also :data:`CONTROL`. The curves are
    written as PNG and CSV. ``fitted``: as in :func:`content_cases`.
    """
    from workbench.evaluate.content import FaceEmbedder, distance_curve, embed_frames, write_curves
    from workbench.render.video_render import render_video
    from workbench.video.io import open_frames

    emb = FaceEmbedder()
    originals, rows = {}, []
    for case in content_cases(model, fitted):
        name, video, perf = case["name"], case["video"], case["perf"]
        stop = perf.n_frames if max_frames is None else min(max_frames, perf.n_frames)
        if name not in originals:
            originals[name] = embed_frames((f for _, f in open_frames(video).frames(0, stop)), embedder=emb)
        E0 = originals[name]
        stem = f"{Path(name).stem}_{case['edit_name']}"
        curves, strength = {}, {}
        runs = [(method, method, case["edit"]) for method in CONTENT_METHODS]
        if name == "liveportrait_d18.mp4" and case["edit_name"] == "demo":
            scaled = copy.copy(case["edit"])
            scaled.edited_landmarks = scaled.landmarks + CONTROL_SCALE * (scaled.edited_landmarks - scaled.landmarks)
            runs.append((CONTROL, "2d-mls", scaled))
        for label, method, edit in runs:
            path = out_dir / f"{stem}_{method}.mp4"
            render_video(open_frames(video), perf, path, texcoords=model.texcoords, edit=edit,
                         method=method, frames=(0, stop), lossless=True)
            E = embed_frames((f for _, f in open_frames(path).frames()), embedder=emb)
            path.unlink()
            curves[label] = distance_curve(E)
            strength[label] = float(np.nanmean(np.linalg.norm(E - E0, axis=1)))
        curves["original"] = distance_curve(E0)
        write_curves(curves, out_dir / f"{stem}_content.png", out_dir / f"{stem}_content.csv")
        turned = turn_from_first(perf.rotation[:stop]) > TURNED_DEG
        turned[0] = False
        rows.append({"name": name, "edit": case["edit_name"], "t0": case["t0"],
                     "mean": {k: float(np.nanmean(c[1:])) for k, c in curves.items()}, "strength": strength,
                     "turned": {k: float(np.nanmean(c[turned])) if turned.any() else float("nan")
                                for k, c in curves.items()},
                     "n_turned": int(turned.sum())})
    return rows


def run(args) -> int:
    from workbench.core.paths import demo_video
    from workbench.evaluate.bench_transfer import bench_edit
    from workbench.fitting.fit_video import fit_file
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
        rows = content_distances(model, out_dir, fitted={demo_video().name: perf})
        print("\n== content distance (dlib face embedding, mean L2 to the first frame; lower = more consistent) ==")
        print("   lossless renders; strength: mean L2 of each edited frame to the unedited frame (how much the "
              "edit changes the face)")
        print(f"{'video':>18s} {'edit':>6s} {'t0':>4s} {'original':>9s}" +
              "".join(f" {m:>7s} {'(str.)':>7s}" for m in CONTENT_METHODS) + "  ours lowest")
        for r in rows:
            m = r["mean"]
            lowest = m["3d"] < min(m[k] for k in CONTENT_METHODS if k != "3d")
            print(f"{r['name'][:-4]:>18s} {r['edit']:>6s} {r['t0']:4d} {m['original']:9.4f}" +
                  "".join(f" {m[k]:7.4f} {r['strength'][k]:7.3f}" for k in CONTENT_METHODS) +
                  f"  {'yes' if lowest else 'no'}")
        print(f"  the same, over the frames whose head turned more than {TURNED_DEG:g} deg from the first frame's "
              "(where the paper claims the 3D method's advantage):")
        for r in rows:
            m = r["turned"]
            print(f"{r['name'][:-4]:>18s} {r['edit']:>6s} {r['n_turned']:4d} {m['original']:9.4f}" +
                  "".join(f" {m[k]:7.4f} {'':>7s}" for k in CONTENT_METHODS) +
                  f"  {'yes' if m['3d'] < min(m[k] for k in CONTENT_METHODS if k != '3d') else 'no'}")
        print("  (the third column is the number of turned frames)")
        for r in rows:
            if CONTROL in r["mean"]:
                print(f"  control, {r['name'][:-4]} {r['edit']}: {CONTROL} (the edit's landmark displacements "
                      f"x{CONTROL_SCALE:g}) {r['mean'][CONTROL]:.4f} (str. {r['strength'][CONTROL]:.3f}), against "
                      f"{r['mean']['2d-mls']:.4f} as drawn "
                      f"({'lower' if r['mean'][CONTROL] < r['mean']['2d-mls'] else 'not lower'}; "
                      "how that warp looks: docs/render.md)")
        print(f"  curves: {out_dir}/*_content.png, *.csv")
    print(f"\n(bench took {time.perf_counter() - t_start:.0f} s)")
    return 0
