"""Run inside Blender (not an example itself): import a workbench .glb and render one frame through its camera.

``blender -b --factory-startup --python examples/_blender_render.py -- ARGS.json`` with ARGS.json
``{"glb": ..., "fps": ..., "frame": ..., "size": [w, h], "out": "render.png"}``. The render is RGBA with
a transparent background, for ``blender_export.py`` to lay over the video frame.
"""

import json
import sys

import numpy

numpy.bool = bool  # Blender 3.4's glTF importer still uses numpy.bool, which numpy 1.24 removed

import bpy  # noqa: E402

args = json.loads(open(sys.argv[sys.argv.index("--") + 1]).read())
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
fps = float(args["fps"])
scene.render.fps, scene.render.fps_base = max(1, round(fps)), max(1, round(fps)) / fps
bpy.ops.import_scene.gltf(filepath=args["glb"])
scene.camera = next(o for o in scene.objects if o.type == "CAMERA")
w, h = args["size"]
scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = int(args.get("samples", 16))
scene.cycles.use_denoising = False  # Debian builds Cycles without OpenImageDenoise
scene.render.film_transparent = True
scene.view_settings.view_transform = "Standard"  # the texture's colours as they are, not Filmic's
world = bpy.data.worlds.new("world")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Strength"].default_value = 1.0
scene.world = world
sun = bpy.data.objects.new("key light", bpy.data.lights.new("key light", "SUN"))
sun.data.energy = 3.0
sun.matrix_world = scene.camera.matrix_world  # light from the camera
scene.collection.objects.link(sun)
scene.frame_set(int(args["frame"]))
scene.render.image_settings.file_format = "PNG"
scene.render.image_settings.color_mode = "RGBA"
scene.render.filepath = args["out"]
bpy.ops.render.render(write_still=True)
