"""Re-rendering an edited face into the video (paper sec. 8), and the 2D baseline's image warps.

:func:`render_video` renders an :class:`~workbench.transfer.IdentityEdit`
into every frame of a video, streaming (a :class:`RenderSummary` comes
back). Its pieces: the z-buffer rasteriser (:func:`rasterize`,
:class:`Raster`), isomaps (:func:`extract_isomap`, :func:`render_textured`,
:func:`mean_isomap`, :func:`refine_isomap`), the per-frame
:class:`FaceRenderer`, the background warp that moves the frame around the
face's outline (:class:`VideoAnchors`, :func:`warp_background`), and
moving-least-squares image deformation (:func:`mls_deform`,
:func:`warp_region`), the base of the 2D baseline, which carries the
landmark edit to every frame with :func:`propagate_edit`. A 2D warper plugin
implements :class:`Warper2D` (docs/plugins.md).
"""

from workbench.protocols import Warper2D
from workbench.render.background import BackgroundAnchors, VideoAnchors, background_map, warp_background
from workbench.render.compose import FaceRenderer, FrameRender, MeanIsomap, RenderSettings, refine_isomap
from workbench.render.isomap import extract_isomap, fill_holes, render_textured
from workbench.render.mls import grid_nodes, inverse_map, mls_deform, mls_displacement, remap, upsample, warp_region
from workbench.render.propagate import propagate_edit, similarity_transform
from workbench.render.raster import Raster, mesh_bbox, rasterize
from workbench.render.video_render import RenderSummary, mean_isomap, render_video

__all__ = [
    "BackgroundAnchors", "FaceRenderer", "FrameRender", "MeanIsomap", "Raster", "RenderSettings", "RenderSummary",
    "VideoAnchors", "Warper2D", "background_map", "extract_isomap", "fill_holes", "grid_nodes", "inverse_map",
    "mean_isomap", "mesh_bbox", "mls_deform", "mls_displacement", "propagate_edit", "rasterize", "refine_isomap",
    "remap", "render_textured", "render_video", "similarity_transform", "upsample", "warp_background",
    "warp_region",
]
