"""Isomaps
=======

The isomaps of sec. 8 on d18: one frame's isomap, its visibility mask, the mean isomap, the refined isomap.

An isomap is the face's texture unwrapped with the model's texture coordinates. The renderer
fills the texels a frame cannot see (turned away, occluded) from the video's mean isomap.

Run it from the repository root::

    python examples/isomaps.py [--out DIR] [--small] [--performance FILE]

writes DIR/isomaps.jpg (four 256x256 panels) for frame 140 (frame 59 with --small).
"""

import cv2
import numpy as np

from _common import d18_performance, example_args, wrote
from workbench.core.paths import demo_video
from workbench.model import load_model
from workbench.render import extract_isomap, mean_isomap, refine_isomap
from workbench.video import open_frames

args = example_args("isomaps", __doc__)
model = load_model()
perf = d18_performance(args, model)
src = open_frames(demo_video())
mean, seen = mean_isomap(src, perf, model.texcoords, 256)  # from up to 60 frames spread over the fit

t = min(140, perf.n_frames - 1)  # mouth wide open (the last frame of a --small fit)
first = perf.first_frame  # video frame of the Performance's row 0
X = perf.camera_vertices(t)  # frame t's mesh in camera space (mm)
iso, mask = extract_isomap(src.read(first + t), X, perf.project(X), perf.triangles, model.texcoords, 256)
refined = refine_isomap(iso, mask, mean, sigma=3.0)  # the frame's texels where seen, the mean elsewhere

panels = [iso, np.repeat(mask[..., None] * 255.0, 3, axis=2), mean, refined]
labels = [f"frame {t} isomap", "visible texels", "mean isomap", "refined isomap"]
tiles = []
for p, label in zip(panels, labels):
    tile = np.clip(p, 0, 255).astype(np.uint8).copy()
    cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1, cv2.LINE_AA)
    tiles.append(tile)
cv2.imwrite(str(args.out / "isomaps.jpg"), np.hstack(tiles), [cv2.IMWRITE_JPEG_QUALITY, 90])
print(f"visible texels in frame {t}: {mask.mean():.1%}; seen over the video: {seen.mean():.1%}")
wrote(args.out / "isomaps.jpg")
