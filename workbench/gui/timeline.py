"""The confidence strip under the timeline: where tracking was poor, at a glance.

One column per frame, spread over the strip's width like the slider's
range: green where the landmarks are trusted (brighter the higher the
confidence), orange where they are valid but below the Performance's
threshold (render passes those frames through unedited), dark grey where
there is no face. A click or drag on the strip moves to that frame.
"""

from __future__ import annotations

import numpy as np
from qtpy.QtCore import QRect, Qt, Signal
from qtpy.QtGui import QColor, QImage, QPainter, QPen
from qtpy.QtWidgets import QWidget

#: RGB of the three states.
TRUSTED, LOW, NO_FACE = (40, 170, 70), (235, 130, 20), (70, 70, 70)


def strip_colours(confidence: np.ndarray, valid: np.ndarray, threshold: float) -> np.ndarray:
    """(T, 3) uint8 RGB of each frame's column (see the module docstring)."""
    conf = np.clip(np.asarray(confidence, np.float64), 0.0, 1.0)
    out = np.empty((len(conf), 3))
    trusted = valid & (conf >= threshold)
    # Trusted frames fade from half to full brightness as the confidence rises from the threshold to 1.
    k = 0.5 + 0.5 * (conf - threshold) / max(1.0 - threshold, 1e-6)
    out[:] = NO_FACE
    out[valid & ~trusted] = LOW
    out[trusted] = np.outer(np.clip(k[trusted], 0.5, 1.0), TRUSTED)
    return out.astype(np.uint8)


class ConfidenceStrip(QWidget):
    """A thin bar of per-frame landmark confidence; emits :attr:`frameClicked` with a frame index."""

    frameClicked = Signal(int)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setMinimumHeight(10)
        self.setMaximumHeight(12)
        self.setToolTip("landmark confidence per frame: green trusted, orange low (rendered unedited), "
                        "grey no face; click to go there")
        self._image: QImage | None = None
        self._rgb = None
        self._n = 0
        self._frame = 0

    def set_performance(self, perf) -> None:
        """Colour the strip from ``perf.confidence``, ``perf.valid`` and its threshold."""
        self._rgb = np.ascontiguousarray(strip_colours(perf.confidence, perf.valid, perf.confidence_threshold)[None])
        self._n = perf.n_frames
        h, w = self._rgb.shape[:2]
        self._image = QImage(self._rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888)
        self.update()

    def set_frame(self, t: int) -> None:
        self._frame = int(t)
        self.update()

    def frame_at(self, x: float) -> int:
        """The frame under widget x coordinate ``x``."""
        if self._n == 0:
            return 0
        return int(np.clip(x / max(self.width(), 1) * self._n, 0, self._n - 1))

    def paintEvent(self, event):  # noqa: N802 (Qt's name)
        p = QPainter(self)
        if self._image is None:
            p.fillRect(self.rect(), QColor(*NO_FACE))
            return
        # Nearest-neighbour scaling keeps one frame's colour sharp even on a wide strip.
        p.drawImage(QRect(0, 0, self.width(), self.height()), self._image)
        x = int((self._frame + 0.5) / max(self._n, 1) * self.width())
        p.setPen(QPen(QColor(255, 255, 255), 2))
        p.drawLine(x, 0, x, self.height())

    def mousePressEvent(self, event):  # noqa: N802
        self.frameClicked.emit(self.frame_at(event.position().x()))

    def mouseMoveEvent(self, event):  # noqa: N802
        if event.buttons() & Qt.MouseButton.LeftButton:
            self.frameClicked.emit(self.frame_at(event.position().x()))
