"""Fit the face model to the shared d18 video and inspect the fit on one frame (mouth wide open).

The library calls behind ``workbench fit`` and ``workbench show``.

    python examples/fit_and_overlay.py [--out DIR] [--small]

writes DIR/d18.perf.npz (the Performance file; the other examples take it with --performance)
and DIR/d18_fit_140.png (frame 140 | the same frame with the detected landmarks in green, the
fitted landmarks in red and the fitted mesh in blue); with --small only frames 0-59 are fitted
and frame 40 is drawn.
"""

import cv2
import numpy as np

from _common import SMALL_FRAMES, example_args, wrote
from workbench.core.paths import demo_video
from workbench.fitting.fit_video import fit_file, summary
from workbench.video.io import open_frames
from workbench.viz.overlay import draw_overlay

args = example_args("fit_and_overlay", __doc__, performance=False)
# Track the landmarks in every frame, then fit one identity and per-frame expression and pose.
result, track = fit_file(demo_video(), frames=SMALL_FRAMES if args.small else None)
perf = result.performance
s = summary(perf, result.timings)
print(f"{s['fitted']}/{s['frames']} frames fitted, reprojection error {s['reprojection_px']:.2f} px, "
      f"focal length {s['focal_px']:.0f} px")
perf.save(args.out / "d18.perf.npz")
wrote(args.out / "d18.perf.npz")

t = 40 if args.small else 140
frame = open_frames(demo_video()).read(t)  # the fit starts at frame 0, so row t is video frame t
out = args.out / f"d18_fit_{t}.png"
cv2.imwrite(str(out), np.hstack([frame, draw_overlay(frame, perf, t)]))
wrote(out)
# The fitted expression coefficients of that frame (the extended basis: SFM blendshapes + more).
print(f"expression of frame {t}:")
for name, value in zip(perf.meta["expression_names"], perf.expression[t]):
    if value > 0.05:
        print(f"  {name:20s} {value:.2f}")
