"""The fitted 3D identities
========================

The fitted 3D identities, seen: real clips before and after, synthetic renders with the truth beside them.

Each identity (the neutral face the fit finds for a whole video) is drawn shaded, with its line
drawing (``workbench contours``) on it, from the front and from the side (yaw 70). "before" is the fit that takes
dlib's points to lie on the SFM landmark vertices, with the priors counted once
(``EXACT_LANDMARKS``, the defaults until issue 15); "after" is the shipped fit (dlib's learnt
offsets, per-keyframe priors, the identity fitted to the mean of dlib's and MediaPipe's points). The synthetic rows are bench renders (90 frames, head turns up to
40 degrees of yaw, tracked by dlib) with the true neutral face first; each fitted face is aligned
to the truth (similarity) and its error is written under it.

Run it from the repository root::

    python examples/fitted_identities.py [--out DIR] [--small]

writes DIR/fitted_identities.png (docs/images/fit3d_identities.jpg is the full run). ``--small`` draws d18
only (its first 60 frames) and one render.
"""

import cv2
import numpy as np

from _common import SMALL_FRAMES, example_args, wrote
from workbench.core.camera import Camera
from workbench.core.paths import shared_dir
from workbench.evaluate import identity_error, render_and_track, similarity_align
from workbench.fitting import EXACT_LANDMARKS, FitOptions, fit_file, fit_landmarks
from workbench.model import load_model
from workbench.model.expressions import expression_basis
from workbench.viz.panels import line_drawing, shaded_mesh

args = example_args("fitted_identities", __doc__, performance=False)
model = load_model()
basis = expression_basis(model, "extended")
data = shared_dir() / "data"
CELL = 260  # pixels per drawing
OPTIONS = {"before": EXACT_LANDMARKS, "after": FitOptions()}


def drawing(V: np.ndarray, yaw: float, caption: str) -> np.ndarray:
    """Mesh V (N, 3) from ``yaw`` degrees, BGR: shaded by a light at the camera (so that folds and spikes
    show), with its silhouette and feature lines (``workbench contours``) and a caption."""
    cam = Camera.look_at(V, yaw, 0, CELL, CELL)
    img = np.minimum(shaded_mesh(V, model.triangles, cam), line_drawing(V, model.triangles, cam))
    cv2.putText(img, caption, (6, CELL - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 160), 1, cv2.LINE_AA)
    return img


def identity(track, size, options) -> tuple[np.ndarray, float]:
    """Neutral face (N, 3) fitted to a landmark track, and its |u|."""
    perf = fit_landmarks(model, basis, track.landmarks, track.valid, size, options=options,
                         confidence=track.confidence,
                         companion=track.companion if options.identity_companion else None).performance
    return perf.identity_vertices, float(np.linalg.norm(perf.identity))


rows = []
clips = ["liveportrait_d18.mp4"] if args.small else ["liveportrait_d13.mp4", "liveportrait_d18.mp4"]
for clip in clips:
    result, track = fit_file(data / "videos" / clip, model=model, frames=SMALL_FRAMES if args.small else None)
    size = result.performance.image_size
    cells = []
    for label, opt in OPTIONS.items():
        V, norm = identity(track, size, opt)
        for yaw in (0, 70):
            cells.append(drawing(V, yaw, f"{clip[13:16]} {label}: |u| {norm:.1f}"))
    rows.append(cells)

renders = [(21, "faces/eos_300w/image_0010.png")] if args.small else \
    [(21, "faces/eos_300w/image_0010.png"), (22, "portraits/face_recognition_obama.jpg")]
for seed, texture in renders:
    syn, track = render_and_track(model, basis, seed=seed, texture=data / texture,
                                  n_frames=30 if args.small else 90)
    truth = model.identity_mesh(syn.identity)
    mean_err = identity_error(model.mean, truth)["mean_mm"]
    cells = [drawing(truth, yaw, f"seed {seed} truth (mean face {mean_err:.2f} mm)") for yaw in (0, 70)]
    for label, opt in OPTIONS.items():
        V, _ = identity(track, syn.image_size, opt)
        aligned, _ = similarity_align(V, truth)
        err = identity_error(V, truth)["mean_mm"]
        cells += [drawing(aligned, yaw, f"{label}: {err:.2f} mm") for yaw in (0, 70)]
    rows.append(cells)

width = max(len(r) for r in rows)
blank = np.full((CELL, CELL, 3), 255, np.uint8)
sheet = np.vstack([np.hstack(r + [blank] * (width - len(r))) for r in rows])
path = args.out / "fitted_identities.png"
cv2.imwrite(str(path), sheet)
wrote(path)
