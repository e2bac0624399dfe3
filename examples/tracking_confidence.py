"""Tracking confidence
===================

Track the landmarks of the hard clip d12, check them against fresh detection, and plot their confidence.

The library calls behind ``workbench bench track`` for one clip and one detector.

Run it from the repository root::

    python examples/tracking_confidence.py [--out DIR] [--small] [--detector dlib|mediapipe]

writes DIR/d12_confidence.png (per frame: the tracked landmarks' distance from a fresh
detection on the same frame, and the confidence with the threshold below which render and
stream leave a frame unedited) and DIR/d12_contact.jpg (every 10th frame, tracked landmarks
green, the fresh detection red). With --small: d18 frames 0-59 instead of d12.
"""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from _common import SMALL_FRAMES, example_args, wrote  # noqa: E402
from workbench.core.paths import demo_video, shared_dir  # noqa: E402
from workbench.evaluate.bench_track import contact_sheet, fresh_track  # noqa: E402
from workbench.fitting import LOW_CONFIDENCE, default_detector, track_frames  # noqa: E402
from workbench.fitting.confidence import INNER  # noqa: E402
from workbench.model import load_model  # noqa: E402
from workbench.model.landmarks import normalised_error  # noqa: E402
from workbench.video import open_frames  # noqa: E402

args = example_args("tracking_confidence", __doc__, performance=False,
                    options=lambda p: p.add_argument("--detector", default="dlib"))
video, stop = (demo_video(), SMALL_FRAMES[1]) if args.small else \
    (shared_dir() / "data" / "videos" / "liveportrait_d12.mp4", None)
name = "d18" if args.small else "d12"
src = open_frames(video)
frames = [f for _, f in src.frames(0, stop or src.frame_count)]

# Track: each frame's box from the last frame's rigid points, a fresh check on a crop every few frames.
track = track_frames(enumerate(frames), len(frames), default_detector(args.detector), load_model())
# The reference: the detector alone on every frame (dlib: HOG with upsample 1 on the whole frame).
fresh_detector = default_detector(args.detector, **({"upsample": 1} if args.detector == "dlib" else {}))
fresh = fresh_track(fresh_detector, frames)
err = normalised_error(track.landmarks, fresh, INNER)
ok = np.isfinite(err)
print(f"{name}, {args.detector}: tracked vs fresh median {np.median(err[ok]):.4f}, "
      f"{100 * np.mean(err[ok] > 0.05):.1f} % of frames off by > 0.05, {track.n_reanchors} re-anchors, "
      f"{1000 * track.seconds / len(frames):.2f} ms per frame")
low = track.valid & (track.confidence < LOW_CONFIDENCE)
print(f"confidence: median {np.median(track.confidence[track.valid]):.2f}, {int(low.sum())} frames below "
      f"{LOW_CONFIDENCE} (render and stream pass them through unedited)")

fig, ax = plt.subplots(2, 1, figsize=(9, 4.8), sharex=True)
t = np.arange(len(frames))
ax[0].plot(t, err, lw=1, color="k")
ax[0].axhline(0.05, color="tab:red", ls="--", lw=1, label="0.05")
ax[0].set_ylabel("NME vs fresh")
ax[0].legend(loc="upper right")
ax[1].plot(t, track.confidence, lw=1, color="tab:green")
ax[1].axhline(LOW_CONFIDENCE, color="tab:orange", ls="--", lw=1, label=f"threshold {LOW_CONFIDENCE}")
ax[1].scatter(t[low], track.confidence[low], s=12, color="tab:orange", zorder=3)
ax[1].scatter(t[track.reanchored], np.full(track.reanchored.sum(), 1.02), marker="v", s=10, color="tab:blue",
              label="re-anchor")
ax[1].set_ylim(0, 1.08)
ax[1].set_ylabel("confidence")
ax[1].set_xlabel("frame")
ax[1].legend(loc="lower right", fontsize=8)
fig.suptitle(f"{name}: {args.detector} landmarks, tracked")
fig.tight_layout()
out = args.out / f"{name}_confidence.png"
fig.savefig(out, dpi=100)
wrote(out)
sheet = args.out / f"{name}_contact.jpg"
contact_sheet(frames, [(track.landmarks, (0, 255, 0)), (fresh, (0, 0, 255))], sheet)
wrote(sheet)
