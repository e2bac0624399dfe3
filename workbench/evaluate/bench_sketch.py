"""``workbench bench sketch``: the stroke benchmark (paper sec. 9.4) for the HMM and both baselines.

Strokes are generated (:mod:`workbench.sketch.generate`) over the detected
landmarks of real frames of d18 and d13, in four sets: clean, noisy,
ambiguous and invalid. Accuracy is per scored stroke: the right group for
clean, noisy and ambiguous strokes, rejection for invalid ones.
"""

from __future__ import annotations

import time

import numpy as np

from workbench.model.landmarks import LandmarkGroups, load_groups
from workbench.sketch.deform import WEIGHT, deform_group, segment_angle_error
from workbench.sketch.generate import distinct_groups, generate_sketch
from workbench.sketch.keypoints import face_frame, normalise
from workbench.sketch.mapping import SIGMA, load_matcher

SETS = ("clean", "noisy", "ambiguous", "invalid")
TARGETS = {"clean": 0.99, "noisy": 0.95, "ambiguous": 0.90, "invalid": 0.95}
MATCHERS = ("hmm", "geometry", "learned")


def stroke_benchmark(frames_landmarks: list, *, groups: LandmarkGroups | None = None, matchers=MATCHERS,
                     n_per_frame: int = 20, seed: int = 0, sigma: float = SIGMA, weight: float = WEIGHT) -> dict:
    """Accuracy of each matcher on each set, and the shape-prior effect on noisy strokes.

    Parameters
    ----------
    frames_landmarks : list of (68, 2) float
        Detected landmarks (pixels) of the frames strokes are drawn over.
    n_per_frame : int
        Sketches generated per frame and set.

    Returns
    -------
    dict
        ``accuracy[matcher][set]``, ``counts[set]``, ``angle_error`` (stroke, deformed) in
        radians for noisy strokes the HMM mapped right.
    """
    groups = groups or load_groups()
    ms = {name: load_matcher(name, groups, sigma) for name in matchers}
    rng = np.random.default_rng(seed)
    correct = {m: {s: 0 for s in SETS} for m in ms}
    counts = {s: 0 for s in SETS}
    angles = []
    for lm_px in frames_landmarks:
        lm = normalise(lm_px, *face_frame(lm_px))
        G = [lm[idx] for idx in groups.indices]
        allowed = distinct_groups(lm, groups)
        for kind in SETS:
            for _ in range(n_per_frame):
                sk = generate_sketch(lm, groups, kind, rng, allowed)
                for name, m in ms.items():
                    res = m.match(sk.strokes, G)
                    for k, scored in enumerate(sk.scored):
                        if scored:
                            correct[name][kind] += int(res[k].group == sk.truth[k])
                            if name == "hmm" and kind == "noisy" and res[k].group == sk.truth[k]:
                                g = G[res[k].group]
                                deformed, _, _ = deform_group(res[k].keypoints, g, weight=weight)
                                angles.append((segment_angle_error(res[k].keypoints, g),
                                               segment_angle_error(deformed, g)))
                counts[kind] += sum(sk.scored)
    acc = {m: {s: correct[m][s] / max(counts[s], 1) for s in SETS} for m in ms}
    a = np.array(angles) if angles else np.zeros((0, 2))
    return {"accuracy": acc, "counts": counts,
            "angle_error": (float(a[:, 0].mean()), float(a[:, 1].mean())) if len(a) else (np.nan, np.nan)}


def sketch_time(landmarks: np.ndarray, *, n_strokes: int = 6, repeats: int = 200, seed: int = 0) -> float:
    """Mean ms to map and deform a sketch of ``n_strokes`` clean strokes with the HMM (pixels in, pixels out)."""
    from workbench.sketch.sketch_edit import map_sketch
    from workbench.sketch.generate import clean_stroke
    from workbench.sketch.keypoints import denormalise
    from workbench.sketch.mapping import HMMMatcher
    from workbench.sketch.strokes import Sketch, Stroke

    groups = load_groups()
    rng = np.random.default_rng(seed)
    origin, scale = face_frame(landmarks)
    lm = normalise(landmarks, origin, scale)
    picks = rng.choice(len(groups), size=n_strokes, replace=False)
    sketch = Sketch(0, (1000, 1000), tuple(Stroke(denormalise(clean_stroke(lm[groups.indices[j]], rng), origin, scale))
                                           for j in picks))
    matcher = HMMMatcher(groups)
    map_sketch(landmarks, sketch, matcher=matcher, groups=groups)  # warm-up (numba)
    t0 = time.perf_counter()
    for _ in range(repeats):
        map_sketch(landmarks, sketch, matcher=matcher, groups=groups)
    return 1000 * (time.perf_counter() - t0) / repeats


def _real_frames(every: int) -> list:
    from workbench.core.paths import shared_dir
    from workbench.fitting.tracking import track_frames
    from workbench.fitting.fit_video import default_detector
    from workbench.model.sfm import load_model
    from workbench.video.io import open_frames

    model = load_model()
    out = []
    for name in ("liveportrait_d18.mp4", "liveportrait_d13.mp4"):
        src = open_frames(shared_dir() / "data" / "videos" / name)
        track = track_frames(src.frames(), src.frame_count, default_detector(), model)
        out += [track.landmarks[i] for i in np.flatnonzero(track.valid)[::every]]
    return out


def run(args) -> int:
    """Print the stroke benchmark table."""
    t0 = time.perf_counter()
    frames = _real_frames(args.every)
    res = stroke_benchmark(frames, n_per_frame=args.sketches, seed=args.seed)
    print(f"stroke benchmark: {len(frames)} real frames (d18, d13), sigma {SIGMA}, shape weight {WEIGHT}")
    print("scored strokes: " + ", ".join(f"{s} {res['counts'][s]}" for s in SETS))
    print(f"\n{'matcher':10s}" + "".join(f"{s:>11s}" for s in SETS))
    for m, acc in res["accuracy"].items():
        print(f"{m:10s}" + "".join(f"{100 * acc[s]:10.1f}%" for s in SETS))
    print(f"{'target':10s}" + "".join(f"{100 * TARGETS[s]:10.0f}%" for s in SETS) + "   (HMM)")
    a, b = res["angle_error"]
    print(f"\nnoisy strokes, mean segment-angle error to the original shape: stroke {np.degrees(a):.1f} deg, "
          f"deformed group {np.degrees(b):.1f} deg")
    ms = sketch_time(frames[0])
    print(f"time per sketch (6 strokes, map + deform, HMM): {ms:.3f} ms   (paper 1.4-2.1 ms; target <= 1 ms)")
    print(f"\n(bench took {time.perf_counter() - t0:.0f} s)")
    return 0
