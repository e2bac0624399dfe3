"""Writing triangle meshes as OBJ or PLY (ASCII), atomically."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from workbench.core.errors import InputFileError
from workbench.core.io import atomic_path


def write_mesh(path: str | os.PathLike, V: np.ndarray, F: np.ndarray, *, texcoords: np.ndarray | None = None) -> None:
    """Write vertices (N, 3) and triangles (F, 3) to ``.obj`` or ``.ply`` (chosen by the suffix).

    OBJ gets per-vertex texture coordinates (N, 2) when given (v measured from
    the top in the workbench, so written as ``1 - v`` as OBJ expects).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    if suffix == ".obj":
        lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in V]
        if texcoords is not None:
            lines += [f"vt {u:.6f} {1 - v:.6f}" for u, v in texcoords]
            lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in F + 1]
        else:
            lines += [f"f {a} {b} {c}" for a, b, c in F + 1]
    elif suffix == ".ply":
        lines = ["ply", "format ascii 1.0", f"element vertex {len(V)}", "property float x", "property float y",
                 "property float z", f"element face {len(F)}", "property list uchar int vertex_indices",
                 "end_header"]
        lines += [f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in V]
        lines += [f"3 {a} {b} {c}" for a, b, c in F]
    else:
        raise InputFileError(path, "mesh files must end in .obj or .ply")
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")


def read_obj(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and triangles (F, 3) of an OBJ file (texture/normal indices ignored)."""
    V, F = [], []
    for line in Path(path).read_text().splitlines():
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            F.append([int(tok.split("/")[0]) - 1 for tok in line.split()[1:4]])
    return np.array(V), np.array(F, dtype=np.int64)
