"""``workbench bench contours``: contour extraction time per view and refinement solve time (SFM mesh)."""

from __future__ import annotations

import time

import numpy as np


def run(args) -> int:
    from workbench.contours.drawing import extract_contours
    from workbench.contours.refinement import refine
    from workbench.core.camera import Camera
    from workbench.core.paths import demo_video
    from workbench.evaluate.bench_transfer import bench_edit
    from workbench.fitting.fit_video import fit_file
    from workbench.model.sfm import load_model

    model = load_model()
    V, F = model.mean, model.triangles
    print(f"contour extraction, SFM mean face ({len(F)} triangles), {args.size}x{args.size}, all kinds:")
    for yaw, pitch in ((0, 0), (30, -10), (60, 0), (90, 0)):
        cam = Camera.look_at(V, yaw, pitch, args.size, args.size)
        extract_contours(V, F, cam)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            lines = extract_contours(V, F, cam)
            times.append(time.perf_counter() - t0)
        kinds = {}
        for ln in lines:
            kinds[ln.kind] = kinds.get(ln.kind, 0) + 1
        print(f"  yaw {yaw:3d} pitch {pitch:4d}: {1000 * np.median(times):6.1f} ms  "
              + ", ".join(f"{k} {n}" for k, n in sorted(kinds.items())))
    print("  target: <= 30 ms for all kinds at 800x800 (interactive)")

    perf = fit_file(demo_video(), model=model)[0].performance
    _, edit = bench_edit(perf, 40, model)
    cam = Camera.look_at(edit.edited_identity_vertices, 60, 0, args.size, args.size)
    lines = extract_contours(edit.edited_identity_vertices, F, cam)
    sil = max((ln for ln in lines if ln.kind == "silhouette"), key=len)
    a, b = len(sil) // 3, len(sil) // 3 + 40
    seg = sil.points2d[a:b]
    out = seg - cam.project(edit.edited_identity_vertices).mean(0)
    stroke = seg + 10.0 * out / np.linalg.norm(out, axis=1, keepdims=True)
    t0 = time.perf_counter()
    refine(edit, cam, lines, {"stroke": seg.tolist(), "width": 12}, stroke)
    print(f"\nrefinement (40 contour points redrawn from yaw 60, new factorisation + solve): "
          f"{1000 * (time.perf_counter() - t0):.0f} ms")
    return 0
