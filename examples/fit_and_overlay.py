"""Fit the face model to the shared d18 video and save an overlay picture of frame 140 (mouth wide open).

    python examples/fit_and_overlay.py            # writes out/examples/d18_fit_140.png
"""

from pathlib import Path

import cv2
import numpy as np

from workbench.core.paths import demo_video
from workbench.fitting.pipeline import fit_file, summary
from workbench.video.io import open_frames
from workbench.viz.overlay import draw_overlay

out = Path("out/examples")
out.mkdir(parents=True, exist_ok=True)
result, track = fit_file(demo_video())
perf = result.performance
print(summary(perf, result.timings))
t = 140
frame = open_frames(demo_video()).read(t)
side_by_side = np.hstack([frame, draw_overlay(frame, perf, t)])
cv2.imwrite(str(out / "d18_fit_140.png"), side_by_side)
print(f"wrote {out / 'd18_fit_140.png'}; expression of frame {t}:")
for name, value in zip(perf.meta["expression_names"], perf.expression[t]):
    if value > 0.05:
        print(f"  {name:20s} {value:.2f}")
