"""Export a performance for Blender and render it there
=====================================================

Fit d18, make the demo's identity edit, export both as one glTF file (``workbench export``), then let
Blender (Debian's ``blender`` package, headless) import it with its own glTF importer and render the
edited face through the exported camera. Laid over the video frame, the render shows that the camera,
the pose and the blend shapes all came across: the face lies where the video's face is.

Run it from the repository root::

    python examples/blender_export.py [--out DIR] [--small] [--performance FILE]

writes DIR/d18.glb and DIR/d18_blender.png (frame 40 | Blender's render of the edited face over it);
without Blender on the PATH only the .glb is written.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np

import _common
from _common import SKETCH_FRAME, d18_performance, demo_identity_edit, example_args, wrote
from workbench.core.paths import demo_video
from workbench.export import export
from workbench.model import load_model
from workbench.video import open_frames

args = example_args("blender_export", __doc__)
model = load_model()
perf = d18_performance(args, model)
_, edit = demo_identity_edit(perf, model)
glb = args.out / "d18.glb"
summary = export(perf, glb, edit=edit, texcoords=model.texcoords)
print(f"{summary.frames} frames, {summary.shapes} blend shapes, texture: {summary.texture}")
wrote(glb)

if shutil.which("blender") is None:
    print("Blender is not on the PATH (apt-get install blender python3-numpy): no render")
else:
    frame = open_frames(demo_video()).read(SKETCH_FRAME)
    h, w = frame.shape[:2]
    job = args.out / "blender_args.json"
    render = args.out / "blender_render.png"
    job.write_text(json.dumps({"glb": str(glb.resolve()), "fps": perf.meta["fps"], "frame": SKETCH_FRAME,
                               "size": [w, h], "out": str(render.resolve()), "samples": 8 if args.small else 32}))
    # Debian's Blender takes its Python's home from the first python3 on the PATH: put the system's first.
    env = dict(os.environ, PATH=f"/usr/bin:/bin:{os.environ.get('PATH', '')}")
    script = Path(_common.__file__).resolve().parent / "_blender_render.py"  # beside the examples
    subprocess.run(["blender", "-b", "--factory-startup", "--python", str(script), "--", str(job)], check=True,
                   capture_output=True, env=env)
    rgba = cv2.imread(str(render), cv2.IMREAD_UNCHANGED).astype(np.float32)
    alpha = rgba[..., 3:] / 255.0
    over = (rgba[..., :3] * alpha + frame * (1 - alpha)).astype(np.uint8)
    out = args.out / "d18_blender.png"
    cv2.imwrite(str(out), np.hstack([frame, over]))
    wrote(out)
