"""glTF 2.0 binary (``.glb``) of an :class:`~workbench.export.animation.Animation`, written with pygltflib.

One mesh with the model's UVs; two one-sided morph targets per expression shape, ``NAME+`` and
``NAME-``, with weights in [0, 1] (:meth:`~workbench.export.animation.Animation.one_sided`), and
``identity_edit`` (``mesh.extras.targetNames``, the names Blender gives its shape keys); one node, the head, whose rotation, translation and morph
weights are animated at the video's frame times (LINEAR samplers); the mean isomap as the material's
base colour; a perspective camera at the origin with the fitted field of view and the image's aspect.
glTF's camera has no principal point: the workbench fits it at the image centre, so nothing is lost.
"""

from __future__ import annotations

import os

import numpy as np

from workbench.export.animation import UNITS, Animation

__all__ = ["write_gltf", "quaternions"]


def quaternions(R: np.ndarray) -> np.ndarray:
    """(T, 4) unit quaternions (x, y, z, w) of rotations (T, 3, 3), each on the side of its predecessor
    (so that interpolating between keys takes the short way)."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(R).as_quat()
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


class _Blob:
    """The binary chunk and its buffer views / accessors, appended in order (4-byte aligned)."""

    def __init__(self, gltf):
        self.gltf, self.data = gltf, bytearray()

    def view(self, raw: bytes, target: int | None = None) -> int:
        import pygltflib as g

        self.data += b"\0" * (-len(self.data) % 4)
        self.gltf.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(self.data), byteLength=len(raw),
                                                  target=target))
        self.data += raw
        return len(self.gltf.bufferViews) - 1

    def accessor(self, a: np.ndarray, kind: str, *, target: int | None = None, bounds: bool = False) -> int:
        import pygltflib as g

        ctype = g.UNSIGNED_INT if a.dtype == np.uint32 else g.FLOAT
        a = np.ascontiguousarray(a, np.uint32 if ctype == g.UNSIGNED_INT else np.float32)
        flat = a.reshape(a.shape[0], -1)
        acc = g.Accessor(bufferView=self.view(a.tobytes(), target), componentType=ctype, count=flat.shape[0],
                         type=kind)
        if bounds:  # required for POSITION (also of morph targets) and animation inputs
            acc.min, acc.max = flat.min(0).tolist(), flat.max(0).tolist()
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def write_gltf(anim: Animation, path: str | os.PathLike, *, generator: str = "workbench") -> None:
    """Write ``anim`` as a binary glTF 2.0 file at ``path`` (the caller makes it atomic).

    The morph targets are :meth:`Animation.one_sided`: every weight in [0, 1], as DCC tools expect.
    """
    import cv2
    import pygltflib as g

    anim = anim.one_sided()
    gl = g.GLTF2(asset=g.Asset(version="2.0", generator=generator))
    blob = _Blob(gl)
    prim = g.Primitive(
        attributes=g.Attributes(POSITION=blob.accessor(anim.base, g.VEC3, target=g.ARRAY_BUFFER, bounds=True),
                                TEXCOORD_0=blob.accessor(anim.texcoords, g.VEC2, target=g.ARRAY_BUFFER)),
        indices=blob.accessor(anim.triangles.reshape(-1).astype(np.uint32), g.SCALAR,
                              target=g.ELEMENT_ARRAY_BUFFER),
        targets=[{"POSITION": blob.accessor(d, g.VEC3, target=g.ARRAY_BUFFER, bounds=True)} for d in anim.shapes],
        mode=g.TRIANGLES)
    if anim.texture is not None:
        ok, png = cv2.imencode(".png", anim.texture)
        if not ok:
            raise ValueError("the texture cannot be encoded as PNG")
        gl.images.append(g.Image(bufferView=blob.view(png.tobytes()), mimeType="image/png", name="mean_isomap"))
        gl.samplers.append(g.Sampler(magFilter=g.LINEAR, minFilter=g.LINEAR, wrapS=g.CLAMP_TO_EDGE,
                                     wrapT=g.CLAMP_TO_EDGE))
        gl.textures.append(g.Texture(sampler=0, source=0))
        gl.materials.append(g.Material(name="face", pbrMetallicRoughness=g.PbrMetallicRoughness(
            baseColorTexture=g.TextureInfo(index=0), metallicFactor=0.0, roughnessFactor=1.0), doubleSided=True))
        prim.material = 0
    gl.meshes.append(g.Mesh(name="face", primitives=[prim], weights=anim.weights[0].tolist(),
                            extras={"targetNames": list(anim.shape_names)}))
    q = quaternions(anim.rotation)
    gl.nodes.append(g.Node(name="face", mesh=0, rotation=q[0].tolist(), translation=anim.translation[0].tolist()))
    w, h = (int(v) for v in anim.image_size)
    gl.cameras.append(g.Camera(type="perspective", name="fitted camera", perspective=g.Perspective(
        yfov=anim.yfov(), aspectRatio=w / h, znear=10.0 * UNITS[anim.unit], zfar=1e5 * UNITS[anim.unit])))
    gl.nodes.append(g.Node(name="camera", camera=0))
    times = blob.accessor(anim.times.reshape(-1, 1), g.SCALAR, bounds=True)
    outputs = [blob.accessor(anim.translation, g.VEC3), blob.accessor(q, g.VEC4),
               blob.accessor(anim.weights.reshape(-1, 1), g.SCALAR)]
    gl.animations.append(g.Animation(
        name="performance",
        samplers=[g.AnimationSampler(input=times, output=o, interpolation="LINEAR") for o in outputs],
        channels=[g.AnimationChannel(sampler=i, target=g.AnimationChannelTarget(node=0, path=p))
                  for i, p in enumerate(("translation", "rotation", "weights"))]))
    gl.scenes.append(g.Scene(name="workbench", nodes=[0, 1], extras=_extras(anim)))
    gl.scene = 0
    gl.buffers.append(g.Buffer(byteLength=len(blob.data)))
    gl.set_binary_blob(bytes(blob.data))
    gl.save_binary(str(path))


def _extras(anim: Animation) -> dict:
    """What a reader needs beyond glTF's own fields: the frame rate, frames, unit and validity."""
    return {"fps": anim.fps, "first_frame": int(anim.frames[0]), "last_frame": int(anim.frames[-1]),
            "unit": anim.unit, "image_size": [int(v) for v in anim.image_size],
            "focal_px": anim.focal, "principal_point_px": anim.principal_point.tolist(),
            "invalid_frames": [int(f) for f in anim.frames[~anim.valid]]}
