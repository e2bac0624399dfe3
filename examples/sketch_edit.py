"""Sketch an edit and transfer it to the identity
==============================================

Sketch an edit on a frame of d18 from a stroke file, transfer it to the identity, draw both.

The library calls behind ``workbench sketch`` and ``workbench edit``: the strokes are matched
to landmark groups (the HMM of sec. 5), the matched groups deformed (eq. 7), and the landmark
edit lifted to 3D and transferred to the identity mesh (sec. 6).

Run it from the repository root::

    python examples/sketch_edit.py [--strokes FILE.json] [--out DIR] [--small] [--performance FILE]

The default stroke file is the demo's, drawn on frame 40 (docs/formats.md describes the format).
Writes DIR/sketch_<frame>.png (the strokes in their group's colour, landmarks before in green
and after in red | the edited mesh on that frame | the edited mesh on a later frame) and
DIR/identity_edit.npz, the file `workbench render` and `workbench contours` take.
"""

from pathlib import Path

import cv2
import numpy as np

from _common import d18_performance, example_args, wrote
from workbench.core.paths import demo_strokes, demo_video
from workbench.model import load_model
from workbench.sketch import load_sketch, map_strokes
from workbench.transfer import edit_identity
from workbench.video import open_frames
from workbench.viz.overlay import draw_overlay
from workbench.viz.sketch_view import draw_sketch

args = example_args("sketch_edit", __doc__, options=lambda p: p.add_argument(
    "--strokes", type=Path, default=demo_strokes(), help="stroke file (default: the demo's, on frame 40)"))
model = load_model()
perf = d18_performance(args, model)
strokes = load_sketch(args.strokes)  # a stroke file as the GUI writes it
t0 = strokes.frame  # the frame it was drawn on (a row of the Performance)

# 1. Map: each stroke to a landmark group, then deform the matched groups towards their strokes.
sketch = map_strokes(perf, strokes)
groups = sketch.groups
for k, m in enumerate(sketch.matches):
    print(f"stroke {k}: " + (f"{groups.names[m.group]} (d = {m.distance:.3f})" if m.group is not None
                             else f"rejected: {m.reason}"))

# 2. Transfer: lift the landmark edit with frame t0's depth and deform the neutral identity.
edit = edit_identity(perf, sketch, model.boundary_loop)
print(f"largest vertex move {edit.displacement.max():.1f} mm; landmark residual at frame {t0}: "
      f"{edit.meta['residual_px_edited']:.2f} px")  # how well the edited mesh meets the edited landmarks
edit.save(args.out / "identity_edit.npz")
wrote(args.out / "identity_edit.npz")

# 3. Draw: the mapping on t0, and the edited identity posed in t0 and in a later frame, where it
#    moves with that frame's expression and head pose.
src = open_frames(demo_video())
first = perf.first_frame  # video frame of the Performance's row 0
later = min(140, perf.n_frames - 1)  # mouth wide open (the last frame of a --small fit)
panels = [draw_sketch(src.read(first + t0), sketch)]
for t in (t0, later):
    panel = draw_overlay(src.read(first + t), perf, t, identity_vertices=edit.edited_identity_vertices)
    cv2.putText(panel, f"edited mesh, frame {t}", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 255, 255), 1,
                cv2.LINE_AA)
    panels.append(panel)
cv2.imwrite(str(args.out / f"sketch_{t0}.png"), np.hstack(panels))
wrote(args.out / f"sketch_{t0}.png")
