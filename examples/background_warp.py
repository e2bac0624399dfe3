"""The background warp (sec. 8): the frame around a widened face, without and with it.

The bench's sketch (bigger mouth, raised brow, 8 % wider jaw) is drawn on d18 frame 40 and
transferred to the identity. Frames 40 and 140 (mouth wide open) are rendered with
``background="none"`` and ``background="warp"``. Without the warp, the widened jaw is painted
over the old one and the frame's own jaw line still shows beside it; the open mouth's interior
stays as it was while the lips around it widen. With it, the background follows the face's
outline and the mouth interior follows the lips (the warp's handles are the rendered face's
outlines, docs/render.md).

    python examples/background_warp.py [--out DIR] [--small] [--performance FILE]

writes DIR/background_warp.jpg: one row per frame, original | no background warp | background
warp, cropped to the lower face (frame 40 only with --small).
"""

import cv2
import numpy as np

from _common import SKETCH_FRAME, d18_performance, example_args, wrote
from workbench.core.paths import demo_video
from workbench.evaluate.bench_transfer import bench_edit
from workbench.model.sfm import load_model
from workbench.render.video_render import render_video
from workbench.video.io import open_frames

args = example_args("background_warp", __doc__)
model = load_model()
perf = d18_performance(args, model)
_, edit = bench_edit(perf, SKETCH_FRAME, model)

rows = []
for t in (SKETCH_FRAME,) if args.small else (SKETCH_FRAME, 140):
    panels = [open_frames(demo_video()).read(t)]
    for background in ("none", "warp"):
        path = args.out / f"frame{t}_{background}.png"
        render_video(open_frames(demo_video()), perf, path.with_suffix(""), texcoords=model.texcoords, edit=edit,
                     background=background, frames=(t, t + 1))
        panels.append(cv2.imread(str(next(path.with_suffix("").glob("*.png")))))
    # The lower face: from the nose down, the jaw line on both sides.
    L = perf.landmarks[t]
    x0, x1 = int(L[0, 0] - 40), int(L[16, 0] + 40)
    y0, y1 = int(L[30, 1]), int(L[8, 1] + 30)
    row = []
    for label, p in zip(("original", "no background warp", "background warp"), panels):
        crop = np.ascontiguousarray(p[max(y0, 0):y1, max(x0, 0):x1])
        cv2.putText(crop, f"{label}, frame {t}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1,
                    cv2.LINE_AA)
        row.append(crop)
    rows.append(np.hstack(row))
w = min(r.shape[1] for r in rows)
cv2.imwrite(str(args.out / "background_warp.jpg"), np.vstack([r[:, :w] for r in rows]),
            [cv2.IMWRITE_JPEG_QUALITY, 92])
wrote(args.out / "background_warp.jpg")
