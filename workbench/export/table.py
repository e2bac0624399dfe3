"""Per-frame pose and coefficient tables (``.csv``, ``.json``) of a Performance: for pandas, matplotlib,
spreadsheets (columns in docs/formats.md, "Pose and coefficient tables").

The values are the fit's own, in the workbench's camera space (x right, y down, z forward, as OpenCV),
with the translation in the file's unit; a frame that was not fitted has ``valid`` 0 and empty (CSV)
or null (JSON) values, never held ones.
"""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np

from workbench.core.camera import head_angles, rotation_vector
from workbench.export.animation import UNITS

__all__ = ["pose_table", "table_text", "TABLE_COLUMNS"]

#: The leading columns; the expression coefficients ``e_<name>`` follow, one per basis vector.
TABLE_COLUMNS = ("frame", "time_s", "valid", "confidence", "yaw_deg", "pitch_deg", "roll_deg",
                 "rx_rad", "ry_rad", "rz_rad", "tx", "ty", "tz", "focal_px")


def pose_table(perf, *, frames: tuple | None = None, unit: str = "mm") -> dict:
    """Columns (name -> (T,) array) of rows ``frames`` (default all) of ``perf``; NaN where not fitted."""
    a, b = (0, perf.n_frames) if frames is None else (int(frames[0]), int(frames[1]))
    rows = slice(a, b)
    valid = perf.valid[rows]
    nan = np.where(valid, 1.0, np.nan)
    fps = float(perf.meta.get("fps") or 25.0)
    frame = np.arange(a, b) + perf.first_frame
    angles = head_angles(perf.rotation[rows])
    rvec = np.array([rotation_vector(R) for R in perf.rotation[rows]])
    t = perf.translation[rows] * UNITS[unit]
    out = {"frame": frame, "time_s": frame / fps, "valid": valid.astype(int),
           "confidence": perf.confidence[rows], "yaw_deg": angles[:, 0] * nan, "pitch_deg": angles[:, 1] * nan,
           "roll_deg": angles[:, 2] * nan, "rx_rad": rvec[:, 0] * nan, "ry_rad": rvec[:, 1] * nan,
           "rz_rad": rvec[:, 2] * nan, "tx": t[:, 0] * nan, "ty": t[:, 1] * nan, "tz": t[:, 2] * nan,
           "focal_px": np.full(b - a, float(perf.focal))}
    E = perf.expression.shape[1]
    names = list(perf.meta.get("expression_names") or [f"{i:02d}" for i in range(E)])
    for k, name in enumerate(names):
        out[f"e_{name}"] = perf.expression[rows, k] * nan
    return out


def table_text(columns: dict, suffix: str, *, unit: str = "mm") -> str:
    """The table as CSV (a header row) or JSON (``{"unit", "columns", "rows"}``) text."""
    names = list(columns)
    T = len(columns[names[0]])

    def cell(v):
        v = v.item() if isinstance(v, np.generic) else v
        return None if isinstance(v, float) and math.isnan(v) else v

    rows = [[cell(columns[n][i]) for n in names] for i in range(T)]
    if suffix == ".json":
        return json.dumps({"format": "workbench.pose_table", "version": 1, "unit": unit, "columns": names,
                           "rows": rows}, indent=None)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(names)
    w.writerows([["" if v is None else v for v in r] for r in rows])
    return buf.getvalue()
