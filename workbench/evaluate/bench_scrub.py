"""Scrubbing speed of the window at 720p with the edit on: ``python -m workbench.evaluate.bench_scrub``.

d18 is scaled to 720 lines and padded to 1280x720 (the render benchmark's
:func:`~workbench.evaluate.bench_render.scaled_frame`), its Performance
scaled to match, and the demo sketch applied. Then the timeline is moved
frame by frame, as a slider drag does, and each step waits until the frame
view has painted the new frame (the edit rendered into it, wireframe and
landmarks on); the mesh view renders at most every 0.1 s meanwhile. Reported:
frames shown per second, forwards and in random order, with the frames the
window prefetched on opening and without them (decoded on demand: forwards
reads on, random order seeks), and where the time goes. Run it under a screen or ``xvfb-run``.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np


def make_720p(out_dir: Path, height: int = 720) -> Path:
    """The scaled d18 video (MJPG, quick to decode and seek) with its scaled Performance beside it."""
    import cv2

    from workbench.core.paths import demo_video
    from workbench.evaluate.bench_render import scaled_frame, widescreen_performance
    from workbench.fitting.performance import load_performance
    from workbench.gui.project import find_performance
    from workbench.video.io import open_frames

    out_dir.mkdir(parents=True, exist_ok=True)
    video = out_dir / f"d18_{height}p.avi"
    perf_path = video.with_suffix(".perf.npz")
    if video.is_file() and perf_path.is_file():
        return video
    src_path = demo_video()
    src_perf = find_performance(src_path)
    if src_perf is None:
        from workbench.fitting.fit_video import fit_file

        perf = fit_file(src_path)[0].performance
    else:
        perf = load_performance(src_perf)
    src = open_frames(src_path)
    w = int(round(height * 16 / 9))
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), src.fps, (w, height))
    for _, f in src.frames():
        vw.write(scaled_frame(f, height))
    vw.release()
    p = widescreen_performance(perf, height)
    p.residual = p.landmarks - p.fitted_landmarks
    # The window checks that a Performance belongs to its footage: fingerprint the scaled video.
    from workbench.video.io import footage_fingerprint

    first = perf.first_frame
    p.meta = dict(copy.deepcopy(perf.meta), video=str(video.resolve()),
                  footage=footage_fingerprint(open_frames(video), first, first + p.n_frames))
    p.save(perf_path)
    return video


def scaled_strokes(path: Path, height: int, size: tuple) -> Path:
    """The demo stroke file moved into the scaled frame."""
    from workbench.core.paths import demo_strokes
    from workbench.evaluate.bench_render import scale_points

    doc = json.loads(demo_strokes().read_text())
    for s in doc["strokes"]:
        s["points"] = scale_points(np.asarray(s["points"], float), height, size).tolist()
    doc["image_size"] = [int(round(height * 16 / 9)), height]
    path.write_text(json.dumps(doc))
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--frames", type=int, default=120, help="frames per scrub")
    ap.add_argument("--out", default="out/gui_bench")
    ap.add_argument("--screenshot", help="also save the window after the scrub")
    args = ap.parse_args(argv)

    from qtpy.QtWidgets import QApplication

    from workbench.gui.app import MainWindow

    out = Path(args.out)
    video = make_720p(out, args.height)
    app = QApplication.instance() or QApplication([])
    win = MainWindow()
    win.resize(1600, 900)
    win.show()
    if not win.open_path(video):
        print(win.last_error)
        return 2
    s = win.session
    win.load_strokes(scaled_strokes(out / "strokes.json", args.height, (480, 480)))
    win.apply()
    win.wait_idle(300)
    win.refresh_now()
    if s.edit is None or not win.frame_rendered:
        print("the edit did not apply:", win.last_error)
        return 2

    def show(t: int) -> None:
        if win.slider.value() == t:  # no change, nothing to paint
            return
        n = win.frame_view.paint_count
        win.slider.setValue(t)
        while win.frame_view.paint_count == n:  # until the new frame is on screen
            app.processEvents()

    n = min(args.frames, s.perf.n_frames - 1)
    for t in range(n, n + 10):  # warm up (the first renders at this size)
        show(t)
    results = {}
    rng = np.random.default_rng(1)
    for cold in (False, True):
        for name, order in (("forwards", np.arange(1, n + 1)),
                            ("random order", rng.permutation(np.arange(1, s.perf.n_frames))[:n])):
            show(0)
            if cold:  # without the prefetched frames: every frame decoded on demand
                win.composer.cache.clear()
            t0 = time.perf_counter()
            for t in order:
                show(int(t))
            results[f"{name}, {'decoded on demand' if cold else 'prefetched'}"] = n / (time.perf_counter() - t0)
    # where the time goes, per frame, outside the event loop
    fv = win.frame_view
    scale = win.composer.display_scale(fv.width(), fv.height())
    parts = {"compose (decode + render the edit + wireframe)": lambda t: win.composer.compose(
                 t, edited=True, wireframe=True, scale=scale),
             "  of which the edit at full resolution": lambda t: win.composer.edited_frame(t, 1.0),
             "  of which the edit at the view's scale": lambda t: win.composer.edited_frame(t, scale),
             "mesh view update + render": lambda t: (win.meshes(t), win._update_mesh_view(t),  # noqa: SLF001
                                                      win.mesh_view.plotter._render()),  # noqa: SLF001
             "frame view paint": lambda t: win.frame_view.repaint()}
    ms = {}
    for k, fn in parts.items():
        t0 = time.perf_counter()
        for t in range(1, 31):
            fn(t)
        ms[k] = (time.perf_counter() - t0) / 30 * 1000
    w, h = s.source.width, s.source.height
    print(f"scrubbing {w}x{h} with the edit rendered on the fly (window 1600x900, frame view "
          f"{fv.width()}x{fv.height()}, preview scale {scale:.3f}, {n} frames):")
    for k, v in results.items():
        print(f"  {k:34s} {v:6.1f} frames/s")
    for k, v in ms.items():
        print(f"  {k:48s} {v:6.1f} ms")
    if args.screenshot:
        win.save_screenshot(args.screenshot)
    win.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
