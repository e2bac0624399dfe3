"""USD (``.usd``, ``.usda``, ``.usdc``) of an :class:`~workbench.export.animation.Animation`, with Pixar's
``pxr`` (the ``usd-core`` package).

The stage (y up, ``metersPerUnit`` from the file's unit, ``timeCodesPerSecond`` the video's fps, one
time code per video frame)::

    /Performance              SkelRoot
        Camera                Camera: the fitted pinhole (focal length against a 36-unit-wide aperture)
        Head                  Xform: the head pose, a time-sampled 4x4 transform
            Skel              Skeleton: one joint, at rest, carrying the animation source
                Animation     SkelAnimation: blendShapes and their time-sampled weights
            Face              Mesh: the identity, UVs (st), the mean isomap as its material
                <shape>       BlendShape per expression shape (and identity_edit)

Blend shapes are UsdSkel's own (``UsdSkelBindingAPI`` on the mesh), so that DCC tools import them as
shape keys. The head pose sits on the Xform above the mesh rather than on the joint: every USD reader
evaluates a time-sampled transform, while joint skinning is an extra step.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from workbench.export.animation import UNITS, Animation

__all__ = ["write_usd", "APERTURE"]

#: The camera's horizontal aperture, in USD's lens units (tenths of a scene unit): a 36-wide film back.
APERTURE = 36.0


def write_usd(anim: Animation, path: str | os.PathLike, *, texture_file: str | None = None,
              file_format: str | None = None) -> None:
    """Write ``anim`` as a USD stage at ``path`` (the caller makes it atomic).

    Parameters
    ----------
    texture_file : str, optional
        The mean isomap's image, referenced by the material (relative to the stage's folder).
    file_format : {"usda", "usdc"}, optional
        Default by the suffix; ``.usd`` is written as crate (binary).
    """
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

    path = Path(path)
    fmt = file_format or ("usda" if path.suffix.lower() == ".usda" else "usdc")
    layer = Sdf.Layer.CreateNew(str(path), args={"format": fmt})
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.001 / UNITS[anim.unit])
    codes = [float(f) for f in anim.frames]
    stage.SetTimeCodesPerSecond(anim.fps)
    stage.SetFramesPerSecond(anim.fps)
    stage.SetStartTimeCode(codes[0])
    stage.SetEndTimeCode(codes[-1])

    root = UsdSkel.Root.Define(stage, "/Performance")
    stage.SetDefaultPrim(root.GetPrim())
    root.GetPrim().SetCustomDataByKey("workbench:invalidFrames", Vt.IntArray([int(f) for f in anim.frames[~anim.valid]]))

    cam = UsdGeom.Camera.Define(stage, "/Performance/Camera")
    w, h = (float(v) for v in anim.image_size)
    px = APERTURE / w  # aperture units per pixel
    cam.CreateFocalLengthAttr(anim.focal * px)
    cam.CreateHorizontalApertureAttr(APERTURE)
    cam.CreateVerticalApertureAttr(h * px)
    # The principal point's offset from the image centre (pixel centres at integers, y down in the image).
    cam.CreateHorizontalApertureOffsetAttr((anim.principal_point[0] - (w - 1) / 2) * px)
    cam.CreateVerticalApertureOffsetAttr(-(anim.principal_point[1] - (h - 1) / 2) * px)
    cam.CreateClippingRangeAttr(Gf.Vec2f(10.0 * UNITS[anim.unit], 1e5 * UNITS[anim.unit]))

    head = UsdGeom.Xform.Define(stage, "/Performance/Head")
    op = head.AddTransformOp()
    for k, code in enumerate(codes):
        M = np.eye(4)
        M[:3, :3], M[:3, 3] = anim.rotation[k], anim.translation[k]
        op.Set(Gf.Matrix4d(M.T.tolist()), code)  # USD's matrices act on row vectors

    skel = UsdSkel.Skeleton.Define(stage, "/Performance/Head/Skel")
    skel.CreateJointsAttr(["head"])
    identity = Gf.Matrix4d(1.0)
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([identity]))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([identity]))
    skel_anim = UsdSkel.Animation.Define(stage, "/Performance/Head/Skel/Animation")
    names = [_token(n) for n in anim.shape_names]
    skel_anim.CreateJointsAttr(["head"])
    skel_anim.CreateTranslationsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0)]))
    skel_anim.CreateRotationsAttr(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0)]))
    skel_anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)]))
    skel_anim.CreateBlendShapesAttr(names)
    weights = skel_anim.CreateBlendShapeWeightsAttr()
    for k, code in enumerate(codes):
        weights.Set(Vt.FloatArray(anim.weights[k].astype(np.float32).tolist()), code)
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([skel_anim.GetPath()])

    mesh = UsdGeom.Mesh.Define(stage, "/Performance/Head/Face")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(anim.base.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(anim.triangles)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(anim.triangles.reshape(-1).tolist()))
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                  UsdGeom.Tokens.vertex)
    st.Set(Vt.Vec2fArray.FromNumpy(np.column_stack([anim.texcoords[:, 0], 1.0 - anim.texcoords[:, 1]])
                                   .astype(np.float32)))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(constant=True, elementSize=1).Set(Vt.IntArray([0]))
    binding.CreateJointWeightsPrimvar(constant=True, elementSize=1).Set(Vt.FloatArray([1.0]))
    binding.CreateGeomBindTransformAttr(identity)
    binding.CreateBlendShapesAttr(names)
    targets = []
    for name, offsets in zip(names, anim.shapes):
        shape = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(name))
        shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(offsets.astype(np.float32)))
        targets.append(shape.GetPath())
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    if texture_file is not None:
        _material(stage, mesh, texture_file)
    layer.Save()


def _token(name: str) -> str:
    """A valid USD prim name / token for a shape name."""
    out = "".join(c if c.isalnum() or c == "_" else "_" for c in name)
    return out if out and not out[0].isdigit() else f"_{out}"


def _material(stage, mesh, texture_file: str) -> None:
    """A UsdPreviewSurface whose diffuse colour is ``texture_file`` read through the mesh's ``st``."""
    from pxr import Sdf, UsdShade

    mat = UsdShade.Material.Define(stage, "/Performance/Face_material")
    surf = UsdShade.Shader.Define(stage, "/Performance/Face_material/Surface")
    surf.CreateIdAttr("UsdPreviewSurface")
    surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    reader = UsdShade.Shader.Define(stage, "/Performance/Face_material/st")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    tex = UsdShade.Shader.Define(stage, "/Performance/Face_material/Texture")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(texture_file)
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.ConnectableAPI(), "result")
    surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(tex.ConnectableAPI(), "rgb")
    mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)
