"""Choosing the face to fit where the first frame has several: a dialog that shows them, numbered.

The numbers are those of ``workbench fit --face N`` (left to right, from 1), so that what the user
clicks is what the command line would fit. The boxes come from
:func:`workbench.fitting.fit_video.find_faces`, the detection the fit itself makes.
"""

from __future__ import annotations

import numpy as np
from qtpy.QtCore import QPointF, QRectF, Qt, Signal
from qtpy.QtGui import QColor, QFont, QImage, QPainter, QPen, QPixmap
from qtpy.QtWidgets import QDialog, QDialogButtonBox, QLabel, QVBoxLayout, QWidget

#: Box colours: the face under the pointer, and the others.
HOVER, OTHER = QColor(255, 200, 0), QColor(0, 200, 255)


class FaceCanvas(QWidget):
    """The frame, scaled to fit, with every face's box and number; a click on a box chooses it.

    Parameters
    ----------
    frame : (h, w, 3) uint8
        BGR frame.
    boxes : (n, 4) float
        ``[x0, y0, x1, y1]`` frame pixels, left to right.
    max_size : (int, int)
        Largest display size (width, height) in screen pixels.
    """

    chosen = Signal(int)  # the face's number, from 1

    def __init__(self, frame: np.ndarray, boxes: np.ndarray, max_size=(960, 640), parent=None):
        super().__init__(parent)
        h, w = frame.shape[:2]
        self.scale = min(max_size[0] / w, max_size[1] / h, 1.0)
        rgb = np.ascontiguousarray(frame[:, :, ::-1])
        image = QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()
        self.pixmap = QPixmap.fromImage(image).scaled(round(w * self.scale), round(h * self.scale),
                                                      Qt.AspectRatioMode.IgnoreAspectRatio,
                                                      Qt.TransformationMode.SmoothTransformation)
        self.boxes = np.asarray(boxes, float)
        self.hover: int | None = None
        self.setFixedSize(self.pixmap.size())
        self.setMouseTracking(True)
        self.setCursor(Qt.CursorShape.PointingHandCursor)

    def box_rect(self, k: int) -> QRectF:
        """Where face ``k`` (from 0) is drawn, in widget pixels."""
        x0, y0, x1, y1 = self.boxes[k] * self.scale
        return QRectF(x0, y0, x1 - x0, y1 - y0)

    def face_at(self, x: float, y: float) -> int | None:
        """The face (from 0) whose box holds widget point (x, y), the smallest if boxes overlap."""
        p = np.array([x, y]) / self.scale
        inside = np.flatnonzero((self.boxes[:, 0] <= p[0]) & (p[0] <= self.boxes[:, 2])
                                & (self.boxes[:, 1] <= p[1]) & (p[1] <= self.boxes[:, 3]))
        if inside.size == 0:
            return None
        area = (self.boxes[inside, 2] - self.boxes[inside, 0]) * (self.boxes[inside, 3] - self.boxes[inside, 1])
        return int(inside[np.argmin(area)])

    def paintEvent(self, _event) -> None:
        qp = QPainter(self)
        qp.drawPixmap(0, 0, self.pixmap)
        font = QFont()
        font.setBold(True)
        font.setPixelSize(14)
        qp.setFont(font)
        for k in range(len(self.boxes)):
            colour = HOVER if k == self.hover else OTHER
            qp.setPen(QPen(colour, 3 if k == self.hover else 2))
            r = self.box_rect(k)
            qp.drawRect(r)
            qp.drawText(QPointF(r.left() + 3, r.top() + 16), str(k + 1))
        qp.end()

    def mouseMoveEvent(self, event) -> None:
        pos = event.position() if hasattr(event, "position") else event.pos()
        k = self.face_at(pos.x(), pos.y())
        if k != self.hover:
            self.hover = k
            self.update()

    def mousePressEvent(self, event) -> None:
        pos = event.position() if hasattr(event, "position") else event.pos()
        k = self.face_at(pos.x(), pos.y())
        if event.button() == Qt.MouseButton.LeftButton and k is not None:
            self.chosen.emit(k + 1)


class FacePicker(QDialog):
    """A dialog: "N faces found: click the one to fit". ``choice`` is the number clicked (from 1), or
    ``"largest"`` when the user takes the default; the dialog is rejected on Cancel.

    Parameters
    ----------
    frame : (h, w, 3) uint8
    boxes : (n, 4) float
    index : int
        The frame's index, for the title.
    """

    def __init__(self, frame: np.ndarray, boxes: np.ndarray, index: int = 0, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Choose the face to fit")
        self.choice: int | str | None = None
        lay = QVBoxLayout(self)
        lay.addWidget(QLabel(f"{len(boxes)} faces found on frame {index}: click the one to fit "
                             f"(numbered left to right, as workbench fit --face N)."))
        self.canvas = FaceCanvas(frame, boxes, parent=self)
        self.canvas.chosen.connect(self._choose)
        lay.addWidget(self.canvas)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Cancel)
        self.btn_largest = buttons.addButton("Fit the largest", QDialogButtonBox.ButtonRole.AcceptRole)
        buttons.accepted.connect(lambda: self._choose("largest"))
        buttons.rejected.connect(self.reject)
        lay.addWidget(buttons)

    def _choose(self, choice) -> None:
        self.choice = choice
        self.accept()
