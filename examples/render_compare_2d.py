"""Our 3D render against the 2D baseline
=====================================

Render one edit two ways: our 3D re-rendering (sec. 8) and the paper's 2D baseline (MLS warp, sec. 9.3).

The library calls behind ``workbench render --method 3d`` and ``--method 2d-mls``. The demo
sketch is transferred to the identity; both methods render it into the same frames of d18,
and the content distance (how far each frame's face embedding drifts from the first frame's;
lower = the identity stays more consistent) is printed for the original and both renders,
over every 4th frame.

Run it from the repository root::

    python examples/render_compare_2d.py [--out DIR] [--small] [--performance FILE]

writes DIR/ours_3d.mp4 and DIR/baseline_2d.mp4 (the two renders), DIR/compare.mp4 (original |
ours | 2D baseline), DIR/compare.png (that row for frame 40 and a later frame) and
DIR/eye_closeup.png (the sketch's larger left eye at frame 40, magnified: original | ours | 2D
baseline; MLS pins the image at each landmark, so the lid bends between them).
"""

import cv2
import numpy as np

from _common import SKETCH_FRAME, d18_performance, demo_identity_edit, example_args, wrote
from workbench.core.paths import demo_video
from workbench.evaluate import FaceEmbedder, content_distance, summarize
from workbench.model import load_model
from workbench.render import render_video
from workbench.video import VideoEncoder, open_frames

args = example_args("render_compare_2d", __doc__)
model = load_model()
perf = d18_performance(args, model)
_, edit = demo_identity_edit(perf, model)

# The frames to render (rows of the Performance): a short stretch around the sketched frame
# with --small, else the whole fit.
start, stop = (SKETCH_FRAME - 6, SKETCH_FRAME + 10) if args.small else (0, perf.n_frames)
video = demo_video()
renders = {"ours_3d": "3d", "baseline_2d": "2d-mls"}
for name, method in renders.items():
    s = render_video(open_frames(video), perf, args.out / f"{name}.mp4", texcoords=model.texcoords,
                     edit=edit, method=method, frames=(start, stop))
    print(f"{method:7s}: {s.edited}/{s.frames} frames re-rendered, {s.ms['render']:.1f} ms per frame")
    wrote(args.out / f"{name}.mp4")

# Original | ours | 2D baseline, frame by frame; keep two rows for the still.
first = perf.first_frame  # video frame of the Performance's row 0
original = open_frames(video)
streams = [original.frames(first + start, first + stop)] + [open_frames(args.out / f"{n}.mp4").frames()
                                                              for n in renders]
labels = ("original", "ours (3D)", "2D MLS baseline")
EVERY = 4  # content distance on every 4th frame: a face embedding takes about 0.1 s
stills = {SKETCH_FRAME, min(140, stop - 1)}  # the sketched frame and one with the mouth wide open
rows, panels = [], {label: [] for label in labels}
with VideoEncoder(args.out / "compare.mp4", original.fps, (3 * original.width, original.height)) as enc:
    for t, frames in zip(range(start, stop), zip(*streams)):
        row = []
        for label, (_, frame) in zip(labels, frames):
            if (t - start) % EVERY == 0:
                panels[label].append(frame)
            frame = frame.copy()
            cv2.putText(frame, f"{label}, frame {t}", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 255, 255), 1,
                        cv2.LINE_AA)
            row.append(frame)
        enc.write(np.hstack(row))
        if t in stills:
            rows.append(np.hstack(row))
        if t == SKETCH_FRAME:
            eyes = [f for _, f in frames]
wrote(args.out / "compare.mp4")
cv2.imwrite(str(args.out / "compare.png"), np.vstack(rows))
wrote(args.out / "compare.png")

# The left eye (landmarks 42-47, the subject's left) of frame 40, 3x: 1.6x its width around its centre.
L = perf.landmarks[SKETCH_FRAME][42:48]  # rows are frames here, as in _common
c, half = L.mean(0), 0.8 * np.ptp(L[:, 0])
x0, y0 = int(c[0] - half), int(c[1] - 1.0 * half)  # the raised lid needs room above
x1, y1 = int(c[0] + half), int(c[1] + 0.6 * half)
crops = [cv2.resize(f[y0:y1, x0:x1], None, fx=3, fy=3, interpolation=cv2.INTER_CUBIC) for f in eyes]
cv2.imwrite(str(args.out / "eye_closeup.png"), np.hstack(crops))
wrote(args.out / "eye_closeup.png")

# Content distance of each video (dlib face embeddings of every EVERY-th rendered frame).
embedder = FaceEmbedder()
for label, frames in panels.items():
    c = summarize(content_distance(frames, embedder=embedder))
    print(f"content distance, {label:16s} mean {c['mean']:.3f}  max {c['max']:.3f}")
