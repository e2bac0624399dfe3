"""The frame view's pictures (no Qt here): decoded frames, the edit rendered on the fly, the wireframe.

Scrubbing asks for frames in any order, and decoding by index means a seek
(about 30 ms for 480p H.264 here). :class:`FrameCache` keeps one decoder open
and reads on without seeking when the next frame is asked for (playing,
dragging the slider forward), and keeps recently shown frames in memory up
to a byte budget; :func:`decode_frames`, run in a worker when a video is
opened, fills that memory ahead of time (:meth:`FrameCache.put`), so that
scrubbing backwards or jumping does not seek either.
"""

from __future__ import annotations

from collections import OrderedDict

import cv2
import numpy as np

from workbench.core.errors import InputFileError
from workbench.render.compose import FaceRenderer, RenderSettings
from workbench.viz.overlay import MESH


class FrameCache:
    """Frames of one :class:`~workbench.video.io.FrameSource` by index, for the GUI thread only.

    Parameters
    ----------
    source : FrameSource
    budget_mb : float
        Memory for decoded frames kept (least recently used dropped first).
    """

    def __init__(self, source, budget_mb: float = 600.0):
        self.source = source
        self.budget = int(budget_mb * 2**20)
        self._frames: OrderedDict[int, np.ndarray] = OrderedDict()
        self._bytes = 0
        self._cap = None
        self._next = -1  # index the open decoder returns on its next read

    def get(self, index: int) -> np.ndarray:
        """Frame ``index`` of the video (BGR uint8, read-only: do not draw on it)."""
        if index in self._frames:
            self._frames.move_to_end(index)
            return self._frames[index]
        if self.source.is_image:
            frame = self.source.read(0)
        else:
            frame = self._decode(index)
        frame.setflags(write=False)
        self._frames[index] = frame
        self._bytes += frame.nbytes
        while self._bytes > self.budget and len(self._frames) > 1:
            _, old = self._frames.popitem(last=False)
            self._bytes -= old.nbytes
        return frame

    def _decode(self, index: int) -> np.ndarray:
        if self._cap is None:
            self._cap = cv2.VideoCapture(str(self.source.path))
        if index != self._next:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, frame = self._cap.read()
        self._next = index + 1 if ok else -1
        if not ok or frame is None:
            raise InputFileError(self.source.path, f"frame {index} cannot be decoded")
        return frame

    @property
    def full(self) -> bool:
        return self._bytes >= self.budget

    def put(self, index: int, frame: np.ndarray) -> bool:
        """Keep a frame decoded elsewhere (the prefetch); False once the budget is used up."""
        if index in self._frames:
            return True
        if self._bytes + frame.nbytes > self.budget:
            return False
        frame.setflags(write=False)
        self._frames[index] = frame
        self._frames.move_to_end(index, last=False)  # prefetched: the first to go when memory is needed
        self._bytes += frame.nbytes
        return True

    def clear(self) -> None:
        """Forget the decoded frames (the decoder stays open)."""
        self._frames.clear()
        self._bytes = 0

    def close(self) -> None:
        self.clear()
        if self._cap is not None:
            self._cap.release()
            self._cap = None


def decode_frames(path, start: int, stop: int, budget_bytes: int, *, progress) -> int:
    """Decode frames start..stop-1 in order and hand each to the GUI thread (``progress.deliver``).

    Stops when ``budget_bytes`` of frames were delivered (what the cache can keep). Returns the
    number delivered. Runs in a worker with its own decoder.
    """
    from workbench.video.io import open_frames

    n, used = 0, 0
    for i, frame in open_frames(path).frames_tolerant(start, stop):
        if frame is None:
            continue
        if used + frame.nbytes > budget_bytes:
            break
        progress.deliver((i, frame))
        used += frame.nbytes
        n += 1
    return n


def front_faces(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(F,) bool: the triangles of camera-space mesh ``X`` that face the camera."""
    n = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
    return np.einsum("ij,ij->i", n, X[F[:, 0]]) < 0


def draw_wireframe(image: np.ndarray, uv: np.ndarray, triangles: np.ndarray, colour=MESH,
                   alpha: float = 0.35) -> None:
    """Blend the outlines of projected ``triangles`` (k, 3) into ``image`` in place (only their box is touched).

    The triangles go to OpenCV as one (k, 3, 2) array: a list of per-edge arrays (as
    :func:`workbench.viz.overlay.draw_overlay` builds) costs several times more at 720p, which
    matters when scrubbing. Shared edges are drawn twice, on one layer, so they look the same.
    """
    h, w = image.shape[:2]
    if not len(triangles):
        return
    P = uv[triangles]
    if not np.all(np.isfinite(P)):
        P = P[np.all(np.isfinite(P), axis=(1, 2))]
    x0, y0 = np.clip(np.floor(P.reshape(-1, 2).min(0)).astype(int) - 2, 0, [w, h])
    x1, y1 = np.clip(np.ceil(P.reshape(-1, 2).max(0)).astype(int) + 3, 0, [w, h])
    if x1 <= x0 or y1 <= y0:
        return
    box = image[y0:y1, x0:x1]
    layer = box.copy()
    sub = 4  # fixed-point sub-pixel bits of cv2's drawing
    cv2.polylines(layer, np.round((P - [x0, y0]) * (1 << sub)).astype(np.int32), True, colour, 1, cv2.LINE_AA, sub)
    cv2.addWeighted(layer, alpha, box, 1 - alpha, 0.0, dst=box)


class FrameComposer:
    """The picture of the frame view for a frame: the frame (or the edited frame) and the wireframe.

    The picture can be made at a ``scale`` below 1 (the view's size): the edit is then rendered
    into the downscaled frame with the camera scaled to match, which costs a fraction of a
    full-resolution render (the frame view never shows more pixels than it has).

    Parameters
    ----------
    session : workbench.gui.project.Session
    """

    def __init__(self, session):
        self.session = session
        self.cache = FrameCache(session.source)
        self.settings = RenderSettings(mode=session.params.mode)
        # the on-the-fly edit uses the same smoothed poses as the rendered video
        self.stable = session.perf.smoothed(self.settings.sigma_for(session.perf))
        self._renderer: FaceRenderer | None = None
        self._renderer_key = None
        self._scaled: dict = {}

    def frame(self, t: int) -> np.ndarray:
        return self.cache.get(self.session.first_frame + t)

    def renderer(self) -> FaceRenderer | None:
        """The face renderer once the mean isomap is known (rebuilt when it or the mode changes)."""
        s = self.session
        if s.mean_isomap is None:
            return None
        key = (id(s.mean_isomap), s.params.mode)
        if key != self._renderer_key:
            self.settings = RenderSettings(mode=s.params.mode)
            self._renderer = FaceRenderer(s.perf.triangles, s.model.texcoords, s.mean_isomap[0], self.settings)
            self._renderer_key = key
        return self._renderer

    def display_scale(self, width: int, height: int) -> float:
        """The scale (at most 1) at which the frame fits ``width`` x ``height`` pixels; exact in y."""
        w, h = self.session.source.width, self.session.source.height
        k = min(1.0, width / w, height / h)
        return 1.0 if k >= 1.0 else max(round(k * h), 1) / h

    def _perfs(self, k: float) -> tuple:
        """(the stabilised, the raw Performance) with cameras for images at scale k."""
        if k == 1.0:
            return self.stable, self.session.perf
        if k not in self._scaled:
            self._scaled = {k: (self.stable.scaled(k), self.session.perf.scaled(k))}
        return self._scaled[k]

    def frame_at(self, t: int, k: float) -> np.ndarray:
        """Frame t at scale k (read-only at k = 1: the cached frame itself)."""
        frame = self.frame(t)
        if k == 1.0:
            return frame
        h, w = frame.shape[:2]
        # bilinear: a preview, and several times cheaper than INTER_AREA at non-integer scales
        return cv2.resize(frame, (int(round(w * k)), int(round(h * k))), interpolation=cv2.INTER_LINEAR)

    def edited_frame(self, t: int, k: float = 1.0) -> np.ndarray | None:
        """Frame t (at scale k) with the edit rendered into it (no background warp); None if it cannot be yet."""
        s, r = self.session, self.renderer()
        if s.edit is None or r is None or not s.perf.trusted[t]:  # render leaves untrusted frames as they are
            return None
        frame, p = self.frame_at(t, k), self._perfs(k)[0]
        X = p.camera_vertices(t)
        X_hat = p.camera_vertices(t, s.edit.edited_identity_vertices, s.edit.edited_expression_basis)
        if self.settings.mode == "isomap":
            r.set_frame_isomap(frame, X, p.project(X))
        return r.render(frame, X, X_hat, p.focal, p.principal_point).image

    def compose(self, t: int, *, edited: bool, wireframe: bool, scale: float = 1.0) -> tuple[np.ndarray, bool]:
        """(BGR image at ``scale``, whether the edit is rendered in it) for frame t."""
        s = self.session
        out = self.edited_frame(t, scale) if edited else None
        rendered = out is not None
        if out is None:
            out = self.frame_at(t, scale)
        if wireframe and s.perf.valid[t]:
            out = out if out.flags.writeable else out.copy()
            e = s.edit if edited else None
            p = self._perfs(scale)[1]
            X = p.camera_vertices(t, None if e is None else e.edited_identity_vertices,
                                  None if e is None else e.edited_expression_basis)
            F = s.perf.triangles
            draw_wireframe(out, p.project(X), F[front_faces(X, F)])
        return out, rendered
