"""Refine an edit from a side view
===============================

Refine an edited identity from a side view (paper sec. 7): erase part of its outline, redraw it, re-solve.

The library calls behind ``workbench contours`` and ``workbench refine``. The demo sketch is
transferred to the identity, the edited face is drawn from yaw = 60 degrees, a stretch of its
silhouette is erased and redrawn 3 mm further out, and the identity is solved again with the
redrawn line as extra constraints.

Run it from the repository root::

    python examples/refine_side_view.py [--out DIR] [--small] [--performance FILE]

writes DIR/before.png and DIR/after.png (the contour maps before and after, the erased stretch
in green and the redrawn stroke in orange) and prints how far the re-extracted outline is from
the redrawn stroke.
"""

import cv2
import numpy as np

from _common import d18_performance, demo_identity_edit, example_args, wrote
from workbench.contours import extract_contours, refine, render_image
from workbench.core.camera import Camera
from workbench.model import load_model

args = example_args("refine_side_view", __doc__)
model = load_model()
perf = d18_performance(args, model)
_, edit = demo_identity_edit(perf, model)

# The view: the edited identity seen from its left (yaw 60), as `workbench contours --view yaw=60`.
size = 800
V = edit.edited_identity_vertices
cam = Camera.look_at(V, 60, 0, size, size)
lines = extract_contours(V, edit.triangles, cam)

# What the user does: erase 40 points of the silhouette (a 12 px wide eraser stroke along it) and
# redraw them pushed 3 mm outwards, away from the face's centre in the image.
sil = max((ln for ln in lines if ln.kind == "silhouette"), key=len)
a = len(sil) // 3
erased = sil.points2d[a:a + 40]
depth = (sil.points3d[a:a + 40] @ cam.R.T + cam.t)[:, 2].mean()
px_per_mm = cam.f / depth  # image scale at the erased stretch's depth
out = erased - cam.project(V).mean(0)
stroke = erased + 3.0 * px_per_mm * out / np.linalg.norm(out, axis=1, keepdims=True)
erase = {"stroke": erased.tolist(), "width": 12}  # the refine command's --erase document

refined = refine(edit, cam, lines, erase, stroke)
new_lines = extract_contours(refined.edited_identity_vertices, refined.triangles, cam)

# How well the new outline follows the redrawn stroke: distance of each stroke point to the
# nearest re-extracted outline point, in mm at the stretch's depth.
outline = np.vstack([ln.points2d for ln in new_lines if ln.kind in ("silhouette", "occluding")])
d = np.linalg.norm(stroke[:, None] - outline[None], axis=2).min(axis=1) / px_per_mm
print(f"redrawn stroke to the re-extracted outline: mean {d.mean():.2f} mm, max {d.max():.2f} mm "
      f"(the stroke is 3 mm from the old outline)")
moved = np.linalg.norm(refined.edited_identity_vertices - V, axis=1).max()
print(f"largest vertex change {moved:.2f} mm; constraint residual {refined.meta['constraint_residual_mm']:.3f} mm")


def draw(polylines, title):
    """The contour map (RGB) with the erased stretch and the redrawn stroke on it, as BGR for OpenCV."""
    img = np.ascontiguousarray(render_image(polylines, size, size)[:, :, ::-1])
    cv2.polylines(img, [np.rint(erased).astype(np.int32)], False, (0, 200, 0), 6, cv2.LINE_AA)
    cv2.polylines(img, [np.rint(stroke).astype(np.int32)], False, (0, 140, 255), 2, cv2.LINE_AA)
    cv2.putText(img, title, (16, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (0, 0, 0), 2, cv2.LINE_AA)
    return img


for name, polylines, title in (("before", lines, "before: erased (green), redrawn (orange)"),
                               ("after", new_lines, f"after: outline {d.mean():.2f} mm from the stroke")):
    cv2.imwrite(str(args.out / f"{name}.png"), draw(polylines, title))
    wrote(args.out / f"{name}.png")
