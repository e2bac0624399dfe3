"""Stream an edit: the demo sketch made on d18, applied frame by frame to a new stream (d13).

The library calls behind ``workbench stream --edit EDIT.npz --input VIDEO -o OUT.mp4``. The
demo sketch (bigger mouth, raised brow, a lid stroke) is mapped on frame 40 of d18 and
transferred to d18's identity once; then d13 is read as a stream: landmarks tracked, pose and
expression fitted with that identity fixed, the edited face rendered, frame by frame, with
decoding and encoding in their own threads. Once a second a line reports the FPS and the
per-step times.

    python examples/stream_edit.py [--out DIR] [--small] [--performance FILE] [--background warp]

writes DIR/d13_stream.mp4 (the edited stream, H.264) and DIR/d13_stream.png (original | edited,
first and last streamed frame).
"""

import argparse
import sys

import cv2
import numpy as np

from _common import d18_performance, demo_identity_edit, example_args, wrote
from workbench.core.paths import shared_dir
from workbench.model.sfm import load_model
from workbench.stream.editor import StreamEditor, StreamSettings
from workbench.stream.runner import run_stream
from workbench.stream.sources import FileStream
from workbench.video.encode import VideoEncoder

extra = argparse.ArgumentParser(add_help=False)
extra.add_argument("--background", default="none", choices=("none", "warp"))
bg, rest = extra.parse_known_args()
sys.argv = [sys.argv[0], *rest]
args = example_args("stream_edit", __doc__)
model = load_model()
perf = d18_performance(args, model)
_, edit = demo_identity_edit(perf, model)  # sketch mapping + transfer: once, not per frame

video = shared_dir() / "data" / "videos" / "liveportrait_d13.mp4"
n = 24 if args.small else None  # --small: the first 24 frames (a few seconds)
source = FileStream(video, max_frames=n)
settings = StreamSettings(background=bg.background)
editor = StreamEditor(model, edit, (source.width, source.height), settings)
keep = {}


def on_frame(i, res):
    """Keep the first and the latest frame (original, edited) for the picture."""
    if i == 0 or res.face:
        keep[0 if i == 0 else 1] = res.image


out = args.out / "d13_stream.mp4"
with VideoEncoder(out, source.fps, (source.width, source.height)) as enc:
    summary = run_stream(source, editor, enc, on_frame=on_frame)
wrote(out)

# Original | edited for the first and the last frame, scaled to 480 px high.
cap = cv2.VideoCapture(str(video))
originals = []
for i in range(summary.frames_in):
    ok, frame = cap.read()
    if i in (0, summary.frames_in - 1):
        originals.append(frame)
cap.release()
rows = []
for orig, edited in zip(originals, (keep[0], keep.get(1, keep[0]))):
    s = 480 / orig.shape[0]
    pair = [cv2.resize(x, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) for x in (orig, edited)]
    rows.append(np.hstack(pair))
cv2.imwrite(str(args.out / "d13_stream.png"), np.vstack(rows))
wrote(args.out / "d13_stream.png")
print(f"{summary.frames_out} frames at {summary.fps:.1f} FPS; median ms: "
      + ", ".join(f"{k} {v:.1f}" for k, v in summary.ms.items()))
