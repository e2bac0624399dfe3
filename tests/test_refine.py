"""Contour-based refinement (paper sec. 7): erase a line in a side view, redraw it, re-solve."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.contours.drawing import extract_contours
from workbench.contours.refinement import refine, undo_refinement
from workbench.core.camera import Camera
from workbench.core.errors import WorkbenchError
from workbench.transfer.identity_edit import reprojection_residual


@pytest.fixture(scope="module")
def setup(d18_fit, d18_bench_edit):
    perf = d18_fit[0].performance
    sk, edit = d18_bench_edit
    cam = Camera.look_at(edit.edited_identity_vertices, 60, 0, 800, 800)
    lines = extract_contours(edit.edited_identity_vertices, edit.triangles, cam)
    sil = max((ln for ln in lines if ln.kind == "silhouette"), key=len)
    a, b = len(sil) // 3, len(sil) // 3 + 40
    seg = sil.points2d[a:b]
    X = sil.points3d[a:b] @ cam.R.T + cam.t
    px_per_mm = cam.f / X[:, 2].mean()
    out = seg - cam.project(edit.edited_identity_vertices).mean(0)
    stroke = seg + 3.0 * px_per_mm * out / np.linalg.norm(out, axis=1, keepdims=True)  # 3 mm outwards
    erase = {"stroke": seg.tolist(), "width": 12}
    refined = refine(edit, cam, lines, erase, stroke)
    return perf, sk, edit, cam, lines, sil, (a, b), stroke, px_per_mm, refined, erase


def _to_lines(points: np.ndarray, lines: list) -> np.ndarray:
    """Distance (n,) from each image point to the nearest segment of the polylines."""
    a = np.vstack([ln.points2d[:-1] for ln in lines])
    d = np.vstack([np.diff(ln.points2d, axis=0) for ln in lines])
    t = np.clip(np.einsum("psk,sk->ps", points[:, None] - a[None], d) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
    return np.linalg.norm(points[:, None] - (a[None] + t[..., None] * d[None]), axis=2).min(axis=1)


def test_redrawn_contour_follows_the_stroke(setup):
    perf, sk, edit, cam, lines, sil, (a, b), stroke, px_per_mm, refined, _ = setup
    new = [ln for ln in extract_contours(refined.edited_identity_vertices, refined.triangles, cam)
           if ln.kind in ("silhouette", "occluding")]
    d = _to_lines(stroke, new) / px_per_mm
    print(f"redrawn stroke to the re-extracted contour: mean {d.mean():.3f} mm, max {d.max():.3f} mm")
    assert d.mean() < 0.5
    # The parts of the line not erased stay put (< 0.3 mm) beyond 12 mm from the erased run (closer, the
    # line bends from its held part to the redrawn one). Measured on d18's fit: 0.34 mm at 10-12 mm, 0.14
    # at 12-15, 0.09 at 15-20, 0.04 at 20-40 (the fit of the landmarks on their vertices, whose identity
    # was bent and whose silhouette half as long: 0.12 mm beyond 10 mm).
    far = np.linalg.norm(sil.points2d[:, None, :] - sil.points2d[None, a:b], axis=2).min(axis=1) > 12 * px_per_mm
    e = _to_lines(sil.points2d[far], new) / px_per_mm
    print(f"outline 12 mm or more from the erased run moved at most {e.max():.3f} mm "
          f"(mean {e.mean():.3f} mm, {far.sum()} points)")
    assert e.max() < 0.3
    assert refined.meta["refinements"][0]["held"] > 50


def test_sketch_constraints_still_hold_and_undo(setup):
    perf, sk, edit, cam, lines, sil, (a, b), stroke, _, refined, erase = setup
    res, ids = reprojection_residual(perf, refined, 40)
    edited = sk.edited[ids]
    print(f"t0 residual of the sketch's landmarks after refining: {res[edited].mean():.3f} px")
    assert res[edited].mean() < 1.0
    assert refined.meta["refinements"][0]["constraints"] > 10
    # A second refinement of the same line, now where the first put it (at the stroke): 1.5 mm further out.
    further = stroke + 0.5 * (stroke - sil.points2d[a:b])
    twice = refine(refined, cam, extract_contours(refined.edited_identity_vertices, refined.triangles, cam),
                   {"stroke": stroke.tolist(), "width": 12}, further)
    assert len(twice.meta["refinements"]) == 2 and len(twice.targets) > len(refined.targets)
    back = undo_refinement(undo_refinement(twice))
    np.testing.assert_allclose(back.edited_identity_vertices, edit.edited_identity_vertices, atol=1e-8)


def test_refinement_bad_input(setup):
    perf, sk, edit, cam, lines, sil, _, stroke, _, refined, erase = setup
    with pytest.raises(WorkbenchError, match="covers no contour"):
        refine(edit, cam, lines, {"polygon": [[0, 0], [5, 0], [5, 5]]}, stroke)
    with pytest.raises(WorkbenchError, match="at least two distinct"):
        refine(edit, cam, lines, erase, stroke[:1])
    behind = Camera(R=cam.R, t=cam.t - [0, 0, 2000.0], width=800, height=800, f=cam.f)
    with pytest.raises(WorkbenchError, match="behind the camera"):
        refine(edit, behind, lines, erase, stroke)
    with pytest.raises(WorkbenchError, match="no refinement"):
        undo_refinement(edit)


def test_refine_command(tmp_path, setup, capsys):
    from workbench.cli import main

    perf, sk, edit, cam, lines, sil, _, stroke, _, refined, erase = setup
    ep = tmp_path / "edit.npz"
    edit.save(ep)
    (tmp_path / "erase.json").write_text(json.dumps(erase))
    (tmp_path / "redraw.json").write_text(json.dumps({"points": stroke.tolist()}))
    out = tmp_path / "refined.npz"
    assert main(["refine", str(ep), "--view", "yaw=60", "--erase", str(tmp_path / "erase.json"),
                 "--redraw", str(tmp_path / "redraw.json"), "-o", str(out)]) == 0
    assert "1 refinement(s)" in capsys.readouterr().out
    assert main(["refine", str(out), "--undo", "-o", str(tmp_path / "undone.npz")]) == 0
