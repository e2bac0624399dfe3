"""The top-level API (workbench/api.py): a script that imports only ``workbench`` runs every stage."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import workbench as wb
from conftest import D18

STROKES = Path(__file__).resolve().parents[1] / "workbench" / "sketch" / "data" / "demo_strokes_d18.json"


def test_fit_sketch_edit_render_from_the_top_level(tmp_path):
    model = wb.load_model()
    perf = wb.fit_video(D18, frames=(0, 60), model=model)
    assert perf.n_frames == 60 and perf.valid.all() and perf.first_frame == 0
    sketch = wb.map_strokes(perf, STROKES, frame=40)
    assert sketch.frame == 40 and sketch.edited.sum() >= 10
    edit = wb.edit_identity(perf, sketch, model=model)
    moved = np.linalg.norm(edit.edited_identity_vertices - edit.identity_vertices, axis=1)
    assert moved.max() > 3.0  # mm: the bigger mouth and raised brow
    out = tmp_path / "edited.mp4"
    summary = wb.render_video(D18, perf, edit, out, background="none", model=model)
    assert out.is_file() and summary.frames == 60 and summary.edited == 60
    # The edited frame differs from the original around the mouth, not in the corner.
    import cv2

    cap = cv2.VideoCapture(str(out))
    cap.set(cv2.CAP_PROP_POS_FRAMES, 40)
    edited = cap.read()[1].astype(float)
    cap = cv2.VideoCapture(str(D18))
    cap.set(cv2.CAP_PROP_POS_FRAMES, 40)
    original = cap.read()[1].astype(float)
    x0, y0 = np.nanmin(perf.landmarks[40, 48:60], axis=0).astype(int)
    x1, y1 = np.nanmax(perf.landmarks[40, 48:60], axis=0).astype(int)
    mouth = np.abs(edited - original)[y0 - 10:y1 + 10, x0 - 10:x1 + 10].mean()
    corner = np.abs(edited - original)[:40, :40].mean()
    print(f"mean change around the mouth {mouth:.1f}, in the corner {corner:.1f} grey levels")
    assert mouth > 4.0 and corner < 2.0
    # Contours from a side view, and a refinement that pushes part of the outline out by 3 mm.
    cam = wb.view(edit.edited_identity_vertices, yaw=60)
    lines = wb.contour_lines(edit, cam)
    sil = max((ln for ln in lines if ln.kind == "silhouette"), key=len)
    # 40 outline points on the cheek, away from the face mask's edge (which the transfer holds fixed).
    rim = edit.edited_identity_vertices[model.boundary_loop]
    far = np.linalg.norm(sil.points3d[:, None] - rim[None], axis=2).min(axis=1)
    a = int(np.argmax(np.convolve(far, np.ones(40), "valid")))
    seg = sil.points2d[a:a + 40]
    out_dir = seg - cam.project(edit.edited_identity_vertices).mean(0)
    px_per_mm = cam.f / (sil.points3d[a:a + 40] @ cam.R.T + cam.t)[:, 2].mean()
    redraw = seg + 3.0 * px_per_mm * out_dir / np.linalg.norm(out_dir, axis=1, keepdims=True)
    refined = wb.refine(edit, cam, {"stroke": seg.tolist(), "width": 12}, redraw)
    outline = np.vstack([ln.points2d for ln in wb.contour_lines(refined, cam) if ln.kind in ("silhouette", "occluding")])
    before = np.linalg.norm(redraw[:, None] - sil.points2d[None], axis=2).min(axis=1).mean() / px_per_mm
    after = np.linalg.norm(redraw[:, None] - outline[None], axis=2).min(axis=1).mean() / px_per_mm
    print(f"redrawn stroke to the outline: {before:.2f} mm before, {after:.2f} mm after the refinement")
    assert before > 2.0 and after < 0.5
