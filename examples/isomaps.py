"""The isomaps of sec. 8 on d18: one frame's isomap, its visibility mask, the mean isomap, the refined isomap.

    python examples/isomaps.py        # writes out/examples/isomaps.jpg (four 256x256 panels)
"""

from pathlib import Path

import cv2
import numpy as np

from workbench.core.paths import demo_video
from workbench.fitting.pipeline import fit_file
from workbench.model.sfm import load_model
from workbench.render.compose import refine_isomap
from workbench.render.isomap import extract_isomap
from workbench.render.pipeline import mean_isomap
from workbench.video.io import open_frames

out = Path("out/examples")
out.mkdir(parents=True, exist_ok=True)
model = load_model()
perf = fit_file(demo_video(), model=model)[0].performance
src = open_frames(demo_video())
mean, seen = mean_isomap(src, perf, model.texcoords, 256)
t = 140
X = perf.camera_vertices(t)
iso, mask = extract_isomap(src.read(t), X, perf.project(X), perf.triangles, model.texcoords, 256)
refined = refine_isomap(iso, mask, mean, sigma=3.0)
panels = [iso, np.repeat(mask[..., None] * 255.0, 3, axis=2), mean, refined]
labels = [f"frame {t} isomap", "visible texels", "mean isomap", "refined isomap"]
tiles = []
for p, label in zip(panels, labels):
    tile = np.clip(p, 0, 255).astype(np.uint8).copy()
    cv2.putText(tile, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1, cv2.LINE_AA)
    tiles.append(tile)
cv2.imwrite(str(out / "isomaps.jpg"), np.hstack(tiles), [cv2.IMWRITE_JPEG_QUALITY, 90])
print(f"visible texels in frame {t}: {mask.mean():.1%}; seen over the video: {seen.mean():.1%}")
print(f"wrote {out / 'isomaps.jpg'}")
