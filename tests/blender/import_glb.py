"""Run inside Blender: ``blender -b --factory-startup --python import_glb.py -- ARGS.json``.

Imports a workbench .glb with Blender's own glTF importer and writes what Blender sees to the
``out`` file named in ARGS.json: the shape keys, the animations' frame ranges, the scene's fps, and
the evaluated world-space vertex positions at the requested frames (glTF's axes: Blender's importer
turns +y up into +z up, and this script turns it back).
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
scene.render.fps = max(1, round(fps))
scene.render.fps_base = scene.render.fps / fps
bpy.ops.import_scene.gltf(filepath=args["glb"])
meshes = [o for o in bpy.data.objects if o.type == "MESH"]
cameras = [o for o in bpy.data.objects if o.type == "CAMERA"]
obj = meshes[0]
keys = obj.data.shape_keys
ranges = {}
if obj.animation_data and obj.animation_data.action:
    ranges["object"] = list(obj.animation_data.action.frame_range)
if keys is not None and keys.animation_data and keys.animation_data.action:
    ranges["shape_keys"] = list(keys.animation_data.action.frame_range)
out = {"blender": bpy.app.version_string, "meshes": len(meshes), "cameras": len(cameras),
       "shape_keys": [k.name for k in keys.key_blocks] if keys is not None else [],
       "ranges": ranges, "scene_frames": [scene.frame_start, scene.frame_end], "vertices": {}}
if cameras:
    cam = cameras[0].data
    out["camera"] = {"angle_y": cam.angle_y, "sensor_fit": cam.sensor_fit, "lens": cam.lens,
                     "world": [list(r) for r in cameras[0].matrix_world]}
for frame in args["frames"]:
    scene.frame_set(frame)
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    M = ev.matrix_world
    # Blender z up -> glTF y up: (x, y, z)_blender = (x, -z, y)_gltf
    out["vertices"][str(frame)] = [[w.x, w.z, -w.y] for w in (M @ v.co for v in mesh.vertices)]
    ev.to_mesh_clear()
with open(args["out"], "w") as fh:
    json.dump(out, fh)
