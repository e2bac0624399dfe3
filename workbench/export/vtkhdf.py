"""A transient VTKHDF file (``.vtkhdf``) of an :class:`~workbench.export.animation.Animation`, for ParaView.

VTK's own ``vtkHDFWriter`` writes every time step of a temporal pipeline into one file. The pipeline's
source (:class:`_FrameSource`) serves the fitted mesh of the requested time: a pyvista ``PolyData``
in the exports' world (y up, the camera at the origin), with per-vertex arrays

``expression_displacement`` (N, 3)
    The expression's displacement of each vertex at that frame, file unit, model frame.
``edit_displacement`` (N, 3)
    I^ - I, file unit, model frame (zeros without an edit).
``isomap_color`` (N, 3) uint8
    RGB of the mean isomap at the vertex's texture coordinate (grey without a texture).
``valid`` (field data)
    1 where the frame was fitted.

The time values are seconds from the first exported frame.
"""

from __future__ import annotations

import os

import numpy as np
from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase

from workbench.export.animation import Animation

__all__ = ["write_vtkhdf", "vertex_colors", "frame_polydata"]


def vertex_colors(anim: Animation) -> np.ndarray:
    """(N, 3) uint8 RGB of the mean isomap at each vertex's (u, v) (v from the top); grey without one."""
    if anim.texture is None:
        return np.full((anim.base.shape[0], 3), 128, np.uint8)
    h, w = anim.texture.shape[:2]
    x = np.clip(np.round(anim.texcoords[:, 0] * (w - 1)).astype(int), 0, w - 1)
    y = np.clip(np.round(anim.texcoords[:, 1] * (h - 1)).astype(int), 0, h - 1)
    return np.ascontiguousarray(anim.texture[y, x, ::-1])


def frame_polydata(anim: Animation, t: int, colors: np.ndarray | None = None):
    """Row ``t`` as a pyvista PolyData with the module's point arrays."""
    import pyvista as pv

    n_expr = len(anim.shape_names) - (anim.shape_names[-1:] == ["identity_edit"])
    expression = np.tensordot(anim.weights[t, :n_expr], anim.shapes[:n_expr], axes=1)
    edit = np.tensordot(anim.weights[t, n_expr:], anim.shapes[n_expr:], axes=1) if n_expr < len(anim.shape_names) \
        else np.zeros_like(anim.base)
    faces = np.hstack([np.full((len(anim.triangles), 1), 3), anim.triangles]).ravel()
    mesh = pv.PolyData(anim.to_world(t, anim.base + expression + edit), faces)
    mesh.point_data["expression_displacement"] = expression
    mesh.point_data["edit_displacement"] = edit
    mesh.point_data["isomap_color"] = vertex_colors(anim) if colors is None else colors
    mesh.field_data["valid"] = np.array([int(anim.valid[t])])
    mesh.field_data["frame"] = np.array([int(anim.frames[t])])
    return mesh


class _FrameSource(VTKPythonAlgorithmBase):
    """A temporal VTK source: the Animation's mesh at each of its key times."""

    def __init__(self, anim: Animation):
        super().__init__(nInputPorts=0, nOutputPorts=1, outputType="vtkPolyData")
        self.anim, self.colors = anim, vertex_colors(anim)

    def RequestInformation(self, request, inInfo, outInfo):
        from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp

        info = outInfo.GetInformationObject(0)
        times = self.anim.times
        info.Set(sddp.TIME_STEPS(), times.tolist(), len(times))
        info.Set(sddp.TIME_RANGE(), [float(times[0]), float(times[-1])], 2)
        return 1

    def RequestData(self, request, inInfo, outInfo):
        from vtkmodules.vtkCommonDataModel import vtkPolyData
        from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp

        info = outInfo.GetInformationObject(0)
        now = info.Get(sddp.UPDATE_TIME_STEP()) if info.Has(sddp.UPDATE_TIME_STEP()) else 0.0
        t = int(np.argmin(np.abs(self.anim.times - now)))
        vtkPolyData.GetData(outInfo).ShallowCopy(frame_polydata(self.anim, t, self.colors))
        return 1


def write_vtkhdf(anim: Animation, path: str | os.PathLike) -> None:
    """Write ``anim`` as one transient VTKHDF file (every frame a time step) at ``path``."""
    from vtkmodules.vtkIOHDF import vtkHDFWriter

    source = _FrameSource(anim)  # held here: the pipeline does not keep the Python object alive
    writer = vtkHDFWriter()
    writer.SetInputConnection(source.GetOutputPort())
    writer.SetFileName(str(path))
    writer.SetWriteAllTimeSteps(True)
    if not writer.Write():
        raise OSError(f"{path}: VTK could not write the VTKHDF file")
