"""What the content distance rewards
=================================

What the content distance rewards: the 2D baseline with the demo edit as drawn and doubled.

The demo sketch is transferred to the identity; ours renders it, and the paper's 2D baseline
(MLS from the landmarks to the edited landmarks) renders it once with the landmark displacements
as drawn and once with them doubled. The doubled warp buckles the lids and brows between their
landmarks, yet its content distance (how far each frame's face embedding drifts from the first
frame's) comes out lower; docs/render.md discusses it.

Run it from the repository root::

    python examples/content_control.py [--out DIR] [--small] [--performance FILE]

writes DIR/control.png (original | ours | 2D MLS | 2D MLS x2 at frame 40 and, without --small,
frame 95) and prints the content distance of each over every 4th frame (lossless renders).
"""

import copy

import cv2
import numpy as np

from _common import SKETCH_FRAME, d18_performance, demo_identity_edit, example_args, wrote
from workbench.core.paths import demo_video
from workbench.evaluate import FaceEmbedder, distance_curve, embed_frames
from workbench.model import load_model
from workbench.render import render_video
from workbench.video import open_frames

SCALE = 2.0  # the control's factor on the landmark displacements
EVERY = 4  # content distance on every 4th frame: a face embedding takes about 0.1 s

args = example_args("content_control", __doc__)
model = load_model()
perf = d18_performance(args, model)
_, edit = demo_identity_edit(perf, model)
doubled = copy.copy(edit)
doubled.edited_landmarks = edit.landmarks + SCALE * (edit.edited_landmarks - edit.landmarks)

start, stop = (SKETCH_FRAME - 6, SKETCH_FRAME + 10) if args.small else (0, perf.n_frames)
stills = [SKETCH_FRAME] + ([] if args.small else [95])  # 95: eyes shut, mouth open
video = demo_video()
first = perf.first_frame  # video frame of the Performance's row 0
runs = {"ours": ("3d", edit), "2D MLS": ("2d-mls", edit), f"2D MLS x{SCALE:g}": ("2d-mls", doubled)}
keep = lambda t: (t - start) % EVERY == 0 or t in stills  # noqa: E731  (only these frames are held)
original = open_frames(video).frames(first + start, first + stop)
frames = {"original": {t: f for t, (_, f) in zip(range(start, stop), original) if keep(t)}}
for label, (method, e) in runs.items():
    path = args.out / "render.mp4"  # lossless scratch file, deleted below
    render_video(open_frames(video), perf, path, texcoords=model.texcoords, edit=e, method=method,
                 frames=(start, stop), lossless=True)
    frames[label] = {t: f for t, (_, f) in zip(range(start, stop), open_frames(path).frames()) if keep(t)}
    path.unlink()

# The face's box over the stills (the landmarks' box grown by a quarter, more above for the brows).
L = perf.landmarks[stills].reshape(-1, 2)
(x0, y0), (x1, y1) = L.min(0), L.max(0)
m = 0.25 * max(x1 - x0, y1 - y0)
x0, y0, x1, y1 = int(max(x0 - m, 0)), int(max(y0 - 1.6 * m, 0)), int(x1 + m), int(y1 + m)
rows = []
for t in stills:
    panels = []
    for label, fr in frames.items():
        crop = fr[t][y0:y1, x0:x1].copy()
        cv2.putText(crop, label, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 255, 255), 1, cv2.LINE_AA)
        panels.append(crop)
    rows.append(np.hstack(panels))
cv2.imwrite(str(args.out / "control.png"), np.vstack(rows))
wrote(args.out / "control.png")

embedder = FaceEmbedder()
for label, fr in frames.items():
    E = embed_frames([fr[t] for t in range(start, stop, EVERY)], embedder=embedder)
    print(f"content distance, {label:12s} mean {np.nanmean(distance_curve(E)[1:]):.4f}")
