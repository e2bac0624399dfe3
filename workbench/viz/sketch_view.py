"""Picture of a sketch mapping: original landmarks, strokes coloured by group, deformed landmarks."""

from __future__ import annotations

import cv2
import numpy as np

#: One BGR colour per landmark group, in the order of ``landmark_groups.json``.
GROUP_COLOURS = [
    (180, 180, 180), (0, 140, 255), (0, 200, 255), (60, 200, 60), (40, 140, 40), (255, 120, 0), (255, 200, 60),
    (200, 60, 200), (255, 120, 255), (255, 0, 255), (255, 255, 0), (120, 0, 160), (0, 255, 255),
]
REJECTED = (128, 128, 128)
ORIGINAL = (0, 220, 0)
EDITED = (0, 0, 255)
_SUB = 4  # fixed-point bits for sub-pixel drawing


def _pts(p: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(p) * (1 << _SUB)).astype(np.int32)


def _dashed(img, p: np.ndarray, colour, dash: float = 6.0) -> None:
    """Draw a polyline (m, 2) with dashes of ``dash`` pixels."""
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    arc = np.concatenate(([0.0], np.cumsum(seg)))
    at = np.arange(0.0, arc[-1], dash)
    q = np.column_stack([np.interp(at, arc, p[:, 0]), np.interp(at, arc, p[:, 1])])
    for a, b in zip(q[0::2], q[1::2]):
        cv2.line(img, tuple(_pts(a)), tuple(_pts(b)), colour, 2, cv2.LINE_AA, _SUB)


def draw_sketch(frame: np.ndarray, edit) -> np.ndarray:
    """Draw a sketch edit on its frame.

    Parameters
    ----------
    frame : (h, w, 3) uint8
    edit : SketchEdit
        From :func:`workbench.sketch.sketch_edit.map_strokes` or :func:`~workbench.sketch.sketch_edit.load_sketch_edit`.

    Returns
    -------
    (h, w, 3) uint8
        Strokes in their group's colour (rejected: grey, dashed, with the
        reason), original landmarks green, deformed landmarks red joined to
        their originals.
    """
    out = frame.copy()
    L, Lh = edit.landmarks, edit.edited_landmarks
    for k, (s, m) in enumerate(zip(edit.sketch.strokes, edit.matches)):
        p = np.asarray(s.points, dtype=float).reshape(-1, 2)
        if len(p) < 2 or not np.all(np.isfinite(p)):
            continue
        if m.group is None:
            _dashed(out, p, REJECTED)
            label, colour = f"{k}: rejected", REJECTED
        else:
            colour = GROUP_COLOURS[m.group % len(GROUP_COLOURS)]
            cv2.polylines(out, [_pts(p)], False, colour, 2, cv2.LINE_AA, _SUB)
            label = f"{k}: {edit.groups.names[m.group]}"
        cv2.putText(out, label, tuple(int(v) for v in p[0] + [4, -4]), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1,
                    cv2.LINE_AA)
    for a, b in zip(L, Lh):
        if np.linalg.norm(a - b) > 0.5:
            cv2.line(out, tuple(_pts(a)), tuple(_pts(b)), EDITED, 1, cv2.LINE_AA, _SUB)
    for p in L:
        cv2.circle(out, tuple(_pts(p)), 2 << _SUB, ORIGINAL, -1, cv2.LINE_AA, _SUB)
    for i in np.flatnonzero(edit.edited):
        cv2.circle(out, tuple(_pts(Lh[i])), 3 << _SUB, EDITED, -1, cv2.LINE_AA, _SUB)
    return out
