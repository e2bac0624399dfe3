"""Render a synthetic performance with known ground truth, fit it with the real pipeline, and compare.

    python examples/synthetic_ground_truth.py [--out DIR] [--small]

writes DIR/video.mp4 and DIR/ground_truth.npz (the synthetic video and its truth, as
`workbench synth` does) and DIR/compare.png (a frame | the fit drawn on it); --small makes
30 frames instead of 60.
"""

import cv2
import numpy as np

from _common import example_args, wrote
from workbench.core.camera import rotation_angle
from workbench.evaluate.synth import make_synthetic, write_synthetic
from workbench.fitting.fit_video import fit_file
from workbench.model.expressions import expression_basis
from workbench.model.landmarks import normalised_error
from workbench.model.sfm import load_model
from workbench.viz.overlay import draw_overlay

args = example_args("synthetic_ground_truth", __doc__, performance=False)
model = load_model()
n = 30 if args.small else 60
syn = make_synthetic(model, expression_basis(model), n_frames=n, still_frames=10, seed=4)
video, gt = write_synthetic(syn, args.out)
wrote(video)
wrote(gt)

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

t = 20 if args.small else 40
frame, _ = syn.render(t)
cv2.imwrite(str(args.out / "compare.png"), np.hstack([frame, draw_overlay(frame, perf, t)]))
wrote(args.out / "compare.png")
