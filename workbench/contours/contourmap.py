"""Contour maps on disk: PNG and SVG drawings, and a JSON file of the lines with their surface coordinates.

Styles (:data:`STYLES`, colours as RGB), drawn bottom to top in the order
suggestive, feature, boundary, occluding, silhouette:

============  ==============  =========  ===========================
kind          colour          width      stroke
============  ==============  =========  ===========================
silhouette    black #000000   3 px       solid
occluding     #282828         2 px       solid
suggestive    #6e6e6e         1 px       dashed (4 px on, 3 px off)
boundary      blue #1e50dc    2 px       solid
feature       red #dc1e1e     2 px       solid
============  ==============  =========  ===========================

JSON layout (version 1)::

    {"version": 1, "view": {...}, "image_size": [w, h],
     "polylines": [{"kind": "occluding", "points2d": [[x, y], ...],
                    "faces": [f, ...], "barycentric": [[a, b, c], ...],
                    "name": "..."}]}

``view`` is free-form (e.g. the yaw and pitch and :meth:`Camera.to_dict`);
``name`` is optional (feature lines carry their vertex chain's name).
Pixel coordinates have their centres at integers.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from workbench.contours.polyline import KINDS, Polyline
from workbench.core.errors import FormatVersionError, InputFileError
from workbench.core.io import atomic_path, read_json

#: JSON format version written and read.
FORMAT_VERSION = 1

#: Drawing style of each kind: RGB colour, width in px, dash pattern (on, off) in px or None.
STYLES = {
    "silhouette": {"color": (0, 0, 0), "width": 3, "dash": None},
    "occluding": {"color": (40, 40, 40), "width": 2, "dash": None},
    "suggestive": {"color": (110, 110, 110), "width": 1, "dash": (4.0, 3.0)},
    "boundary": {"color": (30, 80, 220), "width": 2, "dash": None},
    "feature": {"color": (220, 30, 30), "width": 2, "dash": None},
}

#: Drawing order, bottom first.
DRAW_ORDER = ("suggestive", "feature", "boundary", "occluding", "silhouette")

_SHIFT = 4  # sub-pixel bits of cv2's fixed-point drawing


def _dashes(q: np.ndarray, on: float, off: float) -> list:
    """Cut a 2D polyline into dash pieces along its arc length."""
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    out = []
    a = 0.0
    while a < total:
        b = min(a + on, total)
        inner = q[(s > a) & (s < b)]
        pa = np.array([np.interp(a, s, q[:, 0]), np.interp(a, s, q[:, 1])])
        pb = np.array([np.interp(b, s, q[:, 0]), np.interp(b, s, q[:, 1])])
        out.append(np.vstack([pa, inner, pb]))
        a = b + off
    return out


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(int(c) for c in rgb)


def _by_draw_order(polylines: list) -> list:
    rank = {k: i for i, k in enumerate(DRAW_ORDER)}
    return sorted(polylines, key=lambda p: rank[p.kind])


def render_image(polylines: list, width: int, height: int) -> np.ndarray:
    """The contour map as an RGB image (height, width, 3) uint8: antialiased lines on white, styled per kind."""
    import cv2

    img = np.full((int(height), int(width), 3), 255, dtype=np.uint8)
    for p in _by_draw_order(polylines):
        st = STYLES[p.kind]
        q = np.asarray(p.points2d, dtype=np.float64)
        q = q[np.all(np.isfinite(q), axis=1)]
        if len(q) < 2:
            continue
        pieces = _dashes(q, *st["dash"]) if st["dash"] else [q]
        pts = [np.rint(c * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2) for c in pieces if len(c) >= 2]
        if pts:
            cv2.polylines(img, pts, False, tuple(int(c) for c in st["color"]), int(st["width"]), cv2.LINE_AA,
                          _SHIFT)
    return img


def render_png(polylines: list, width: int, height: int, path: str | os.PathLike) -> Path:
    """Draw the contour map (:func:`render_image`) into a PNG file, atomically."""
    import cv2

    img = render_image(polylines, width, height)
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        if not cv2.imwrite(str(tmp), img[:, :, ::-1]):
            raise OSError(f"{path}: cannot write the PNG")
    return path


def svg_text(polylines: list, width: int, height: int) -> str:
    """The contour map as SVG: one ``<polyline>`` per line, its class the kind (styles in a ``<style>`` element)."""
    w, h = int(width), int(height)
    css = ["polyline{fill:none;stroke-linecap:round;stroke-linejoin:round}"]
    for k in KINDS:
        st = STYLES[k]
        rule = f".{k}{{stroke:{_hex(st['color'])};stroke-width:{st['width']}"
        if st["dash"]:
            rule += f";stroke-dasharray:{st['dash'][0]:g} {st['dash'][1]:g}"
        css.append(rule + "}")
    # Pixel centres are at integers, so the image spans [-0.5, w - 0.5] x [-0.5, h - 0.5].
    lines = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="-0.5 -0.5 {w} {h}">',
             f"<style>{' '.join(css)}</style>",
             f'<rect x="-0.5" y="-0.5" width="{w}" height="{h}" fill="#ffffff"/>']
    for p in _by_draw_order(polylines):
        q = np.asarray(p.points2d, dtype=np.float64)
        q = q[np.all(np.isfinite(q), axis=1)]
        if len(q) < 2:
            continue
        pts = " ".join(f"{x:.2f},{y:.2f}" for x, y in q)
        lines.append(f'<polyline class="{p.kind}" points="{pts}"/>')
    lines.append("</svg>")
    return "\n".join(lines) + "\n"


def write_svg(polylines: list, width: int, height: int, path: str | os.PathLike) -> Path:
    """Write :func:`svg_text` to ``path`` atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(svg_text(polylines, width, height))
    return path


def _plain(x):
    """JSON-ready copy of a view description (numpy arrays and scalars to lists and numbers)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x


def to_json(polylines: list, view: dict, width: int, height: int) -> dict:
    """The JSON document (version 1, see the module docstring) of a contour map."""
    out = []
    for p in polylines:
        d = {"kind": p.kind,
             "points2d": np.round(np.asarray(p.points2d, dtype=np.float64), 4).tolist(),
             "faces": np.asarray(p.faces, dtype=np.int64).tolist(),
             "barycentric": np.round(np.asarray(p.bary, dtype=np.float64), 7).tolist()}
        if getattr(p, "name", ""):
            d["name"] = p.name
        out.append(d)
    return {"version": FORMAT_VERSION, "view": _plain(dict(view or {})), "image_size": [int(width), int(height)],
            "polylines": out}


def write_json(polylines: list, view: dict, width: int, height: int, path: str | os.PathLike) -> Path:
    """Write :func:`to_json` to ``path`` atomically."""
    path = Path(path)
    doc = to_json(polylines, view, width, height)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(doc, separators=(",", ":")) + "\n")
    return path


def validate(doc, path: str | os.PathLike = "<contour map>") -> dict:
    """Check a contour-map document; return it with each polyline's arrays as numpy arrays.

    Raises
    ------
    FormatVersionError
        ``version`` is not 1.
    InputFileError
        Anything else malformed; the message names ``path`` and the offending polyline.
    """
    if not isinstance(doc, dict):
        raise InputFileError(path, "not a contour map: the top level is not a JSON object")
    if "version" not in doc:
        raise InputFileError(path, "not a contour map: no 'version'")
    if doc["version"] != FORMAT_VERSION:
        raise FormatVersionError(path, f"contour-map version {doc['version']!r} is not supported "
                                       f"(this workbench reads version {FORMAT_VERSION})")
    missing = [k for k in ("view", "image_size", "polylines") if k not in doc]
    if missing:
        raise InputFileError(path, f"contour map lacks {', '.join(repr(k) for k in missing)}")
    if not isinstance(doc["view"], dict):
        raise InputFileError(path, "contour map: 'view' must be an object")
    size = doc["image_size"]
    if (not isinstance(size, list) or len(size) != 2 or not all(isinstance(v, int) and v > 0 for v in size)):
        raise InputFileError(path, f"contour map: 'image_size' must be [width, height] > 0, got {size!r}")
    if not isinstance(doc["polylines"], list):
        raise InputFileError(path, "contour map: 'polylines' must be a list")
    polys = []
    for i, p in enumerate(doc["polylines"]):
        where = f"polyline {i}"
        if not isinstance(p, dict):
            raise InputFileError(path, f"contour map: {where} is not an object")
        miss = [k for k in ("kind", "points2d", "faces", "barycentric") if k not in p]
        if miss:
            raise InputFileError(path, f"contour map: {where} lacks {', '.join(repr(k) for k in miss)}")
        if p["kind"] not in KINDS:
            raise InputFileError(path, f"contour map: {where} has unknown kind {p['kind']!r} "
                                       f"(one of {', '.join(KINDS)})")
        try:
            q = np.asarray(p["points2d"], dtype=np.float64)
            f = np.asarray(p["faces"], dtype=np.float64)
            b = np.asarray(p["barycentric"], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputFileError(path, f"contour map: {where} has non-numeric or ragged arrays ({exc})") from None
        n = len(q)
        if q.ndim != 2 or q.shape[1:] != (2,) or n < 1:
            raise InputFileError(path, f"contour map: {where} 'points2d' must be a non-empty list of [x, y]")
        if f.shape != (n,) or np.any(f < 0) or np.any(f != np.round(f)):
            raise InputFileError(path, f"contour map: {where} 'faces' must be {n} non-negative integers")
        if b.shape != (n, 3):
            raise InputFileError(path, f"contour map: {where} 'barycentric' must be {n} rows of 3 numbers")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(b))):
            raise InputFileError(path, f"contour map: {where} has non-finite coordinates")
        polys.append({"kind": p["kind"], "points2d": q, "faces": f.astype(np.int64), "barycentric": b,
                      "name": str(p.get("name", ""))})
    return {"version": doc["version"], "view": doc["view"], "image_size": list(size), "polylines": polys}


def load_json(path: str | os.PathLike) -> dict:
    """Read and validate (:func:`validate`) a contour-map JSON file.

    Raises
    ------
    InputFileError
        Missing, not JSON, or malformed (the message names the file).
    FormatVersionError
        Another format version.
    """
    path = Path(path)
    doc = read_json(path, "not a contour-map JSON file")
    return validate(doc, path)


def from_json(doc: dict, V: np.ndarray, F: np.ndarray) -> list[Polyline]:
    """Polylines of a loaded contour map on the mesh ``(V, F)`` it was made from (3D points from the barycentrics)."""
    V, F = np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)
    out = []
    for p in doc["polylines"]:
        if p["faces"].max(initial=-1) >= len(F):
            raise ValueError(f"contour map names face {p['faces'].max()} but the mesh has {len(F)} faces")
        P = np.einsum("nk,nkc->nc", p["barycentric"], V[F[p["faces"]]])
        out.append(Polyline(p["kind"], P, p["points2d"], p["faces"], p["barycentric"], p.get("name", "")))
    return out
