"""Render a synthetic performance with known ground truth, fit it, and compare.

    python examples/synthetic_ground_truth.py     # writes out/examples/synthetic/{video.mp4,ground_truth.npz,compare.png}
"""

from pathlib import Path

import cv2
import numpy as np

from workbench.core.camera import rotation_angle
from workbench.evaluate.synth import make_synthetic, write_synthetic
from workbench.fitting.pipeline import fit_file
from workbench.model.expressions import expression_basis
from workbench.model.landmarks import normalised_error
from workbench.model.sfm import load_model
from workbench.viz.overlay import draw_overlay

out = Path("out/examples/synthetic")
model = load_model()
syn = make_synthetic(model, expression_basis(model), n_frames=60, still_frames=10, seed=4)
video, gt = write_synthetic(syn, out)
result, _ = fit_file(video, model=model)  # the real pipeline: dlib tracking, then fitting
perf = result.performance
ok = perf.valid
err_id = np.linalg.norm(perf.identity_vertices - model.identity_mesh(syn.identity), axis=1).mean()
err_rot = np.median(rotation_angle(perf.rotation[ok], syn.rotation[ok]))
nme = np.nanmean(normalised_error(perf.landmarks, syn.landmarks, model.inner_landmarks))
# dlib on a rendered mask (no hair, ears or neck) is itself off the true points, and the fit follows it:
# compare with `workbench bench fit`, which fits the true projections plus 1 px noise.
print(f"{ok.sum()}/{len(ok)} frames tracked; dlib vs true inner landmarks NME {nme:.3f}")
print(f"identity error {err_id:.2f} mm; median rotation error {err_rot:.2f} deg")
t = 40
frame, _ = syn.render(t)
cv2.imwrite(str(out / "compare.png"), np.hstack([frame, draw_overlay(frame, perf, t)]))
print(f"wrote {video}, {gt} and {out / 'compare.png'}")
