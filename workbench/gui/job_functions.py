"""The functions the window's worker jobs run (library calls only: no Qt, no VTK).

Each runs in a :class:`~workbench.gui.workers.Job`'s thread and reports
through the ``progress`` callable the job passes (:class:`~workbench.gui.workers.Progress`);
the window (:mod:`workbench.gui.app`) starts them and shows their results.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def fit_video(video, output, *, progress, face="largest") -> Path:
    """Fit ``video`` (as ``workbench fit --face FACE``) and save the Performance to ``output``."""
    from workbench.fitting.fit_video import fit_file
    from workbench.video.io import open_frames

    n = open_frames(video).frame_count
    progress(0, 2 * n, "tracking landmarks")
    result, _ = fit_file(video, face=face, on_frame=lambda: progress(text="tracking landmarks"),
                         on_fit=lambda k: progress(n + k, 2 * n, "fitting"))
    result.performance.save(output)
    return Path(output)


def render_edit(video, perf, output, edit, params, texcoords, *, progress):
    """Render the edited video (as ``workbench render``); returns the output path and the summary."""
    from workbench.render.compose import RenderSettings
    from workbench.render.video_render import render_video
    from workbench.video.io import open_frames

    progress(0, perf.n_frames, "rendering")
    summary = render_video(open_frames(video), perf, output, texcoords=texcoords, edit=edit,
                           settings=RenderSettings(mode=params.mode), background=params.background,
                           progress=lambda: progress(text="rendering"))
    return Path(output), summary


def contour_lines(V, F, camera, features):
    """The contour lines of one mesh and camera (:func:`workbench.contours.drawing.extract_contours`)."""
    from workbench.contours.drawing import extract_contours

    t0 = time.perf_counter()
    lines = extract_contours(V, F, camera, features=features)
    return lines, camera, time.perf_counter() - t0


def anchor_tracks(video, perf, first_frame, start, stop, *, progress) -> list:
    """Background control points tracked over frames start..stop-1 (their positions per frame)."""
    from workbench.render.background import VideoAnchors
    from workbench.video.io import open_frames

    src = open_frames(video)
    anchors, tracks = VideoAnchors(), {}
    for i, frame in src.frames(first_frame + start, first_frame + stop):
        t = i - first_frame
        progress(t - start + 1, stop - start, "tracking background points")
        pts = anchors.update(frame, perf.project(perf.camera_vertices(t)) if perf.valid[t] else None)
        for k, p in zip(anchors.tracker.ids.tolist(), pts):
            tracks.setdefault(k, []).append(p)
    return [np.array(v) for v in tracks.values()]
