"""Benchmarks, synthetic ground truth and peers run side by side.

The measures a script needs: the content distance of sec. 9.3
(:class:`FaceEmbedder`, :func:`content_distance`, :func:`plot_curves`),
synthetic face videos with exact ground truth (:func:`make_synthetic`,
:func:`write_synthetic`, ``workbench synth``) and the fit judged in 3D
(:func:`identity_error`, :func:`similarity_align`; where the fitted mesh lies in the image,
:func:`mesh_image_error`). The ``workbench bench``
commands live in the ``bench_*`` modules and are run from the command line;
the eos-py peer (:mod:`workbench.evaluate.eos_peer`, extra ``bench``) is not
imported here.
"""

from workbench.evaluate.content import (
    SAME_PERSON_THRESHOLD,
    FaceEmbedder,
    content_distance,
    distance_curve,
    embed_frames,
    plot_curves,
    summarize,
    write_curves,
)
from workbench.evaluate.fit3d import (halves_agreement, identity_error, mesh_image_error, render_and_track,
                                     similarity_align, size_gauge)
from workbench.evaluate.synth import Synthetic, default_texture_image, make_synthetic, write_synthetic

__all__ = [
    "FaceEmbedder", "SAME_PERSON_THRESHOLD", "Synthetic", "content_distance", "default_texture_image",
    "distance_curve", "embed_frames", "halves_agreement", "identity_error", "make_synthetic", "mesh_image_error",
    "plot_curves", "render_and_track", "similarity_align", "size_gauge", "summarize", "write_curves",
    "write_synthetic",
]
