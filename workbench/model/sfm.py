"""Loader for the Surrey Face Model (SFM) files as published with eos.

The binary files are cereal *binary* archives written by eos. Their layout,
read here without eos:

``sfm_shape_3448.bin`` (``eos::morphablemodel::MorphableModel``)
    uint32 class version; shape ``PcaModel``; colour ``PcaModel``;
    texture coordinates ``vector<array<double, 2>>``.
``PcaModel``
    mean (``VectorXf``), orthonormal basis (``MatrixXf``), eigenvalues
    (``VectorXf``), triangles (``vector<array<int32, 3>>``).
Eigen matrix
    int32 rows, int32 cols, then rows*cols float32 in column-major order.
``vector<T>``
    uint64 count, then the elements.
``expression_blendshapes_3448.bin`` (``vector<Blendshape>``)
    uint64 count; each: name (uint64 length + bytes), deformation (``VectorXf``).

All coordinates are in millimetres in the model frame (x towards the
subject's left, y up, z out of the face towards the viewer).

The SFM is the face-model plugin ``sfm`` (entry-point group
``workbench.face_models``, :func:`factory`); :func:`load_model` loads the plugin
named by its ``name`` argument or ``$WORKBENCH_FACE_MODEL``, the SFM by default.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from workbench.core.errors import ModelFileError
from workbench.core.paths import shared_dir

#: Environment variable naming the model directory.
MODEL_DIR_ENV = "WORKBENCH_MODEL_DIR"
#: Environment variable naming the face-model plugin :func:`load_model` uses (default ``sfm``).
FACE_MODEL_ENV = "WORKBENCH_FACE_MODEL"

SHAPE_FILE = "sfm_shape_3448.bin"
BLENDSHAPE_FILE = "expression_blendshapes_3448.bin"
MAPPING_FILE = "ibug_to_sfm.txt"
CONTOUR_FILE = "sfm_model_contours.json"


def default_model_dir() -> Path:
    """Directory of the face model: ``$WORKBENCH_MODEL_DIR``, else ``../shared/models/sfm``.

    The fallback is resolved by :func:`workbench.core.paths.shared_dir` (so
    tests and CI find it from any working directory inside the checkout).
    """
    env = os.environ.get(MODEL_DIR_ENV)
    if env:
        return Path(env)
    return shared_dir() / "models" / "sfm"


class _Reader:
    """Sequential reader of a cereal binary archive that names the file on errors."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.data = path.read_bytes()
        except FileNotFoundError:
            raise ModelFileError(path, "file not found (set WORKBENCH_MODEL_DIR to the SFM directory)") from None
        except OSError as exc:
            raise ModelFileError(path, f"cannot be read ({exc.strerror})") from None
        self.pos = 0

    def _take(self, n: int, what: str) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise ModelFileError(
                self.path,
                f"truncated or corrupt: needs {n} more bytes for {what} at offset {self.pos}, "
                f"file has {len(self.data)} bytes",
            )
        view = memoryview(self.data)[self.pos : self.pos + n]
        self.pos += n
        return view

    def u32(self, what: str) -> int:
        return struct.unpack("<I", self._take(4, what))[0]

    def u64(self, what: str, limit: int = 10**8) -> int:
        n = struct.unpack("<Q", self._take(8, what))[0]
        if n > limit:
            raise ModelFileError(self.path, f"corrupt: implausible count {n} for {what}")
        return n

    def matrix(self, what: str) -> np.ndarray:
        rows, cols = struct.unpack("<ii", self._take(8, what + " size"))
        if rows < 0 or cols < 0 or rows * cols > 10**8:
            raise ModelFileError(self.path, f"corrupt: implausible size {rows}x{cols} for {what}")
        a = np.frombuffer(self._take(4 * rows * cols, what), "<f4").reshape(cols, rows).T
        return np.ascontiguousarray(a, dtype=np.float64)

    def triangles(self, what: str) -> np.ndarray:
        n = self.u64(what)
        return np.frombuffer(self._take(12 * n, what), "<i4").reshape(n, 3).astype(np.int64)

    def string(self, what: str) -> str:
        n = self.u64(what, limit=4096)
        return bytes(self._take(n, what)).decode("utf-8", errors="replace")

    def expect_end(self) -> None:
        if self.pos != len(self.data):
            raise ModelFileError(
                self.path, f"corrupt: {len(self.data) - self.pos} unexpected trailing bytes at offset {self.pos}"
            )


@dataclass(frozen=True, eq=False)
class FaceModel:
    """The Surrey Face Model with the companion data the workbench needs.

    Attributes
    ----------
    mean : (N, 3) float
        Mean shape in mm.
    identity_basis : (K, N, 3) float
        PCA identity basis, rescaled by the standard deviations, so that a
        coefficient vector ``u`` with unit-variance prior gives
        ``mean + tensordot(u, identity_basis, 1)``.
    eigenvalues : (K,) float
        PCA variances (mm^2) of the orthonormal basis.
    triangles : (F, 3) int
        Vertex indices, counter-clockwise seen from outside.
    texcoords : (N, 2) float
        Texture coordinates in [0, 1], v measured from the top of the isomap.
    blendshapes : (6, N, 3) float
        The SFM expression blendshapes (offsets from the neutral face).
    blendshape_names : tuple of str
    landmark_to_vertex : (68,) int
        iBUG-68 landmark index (0-based) -> vertex index; -1 for the sliding
        jaw-contour points (0-7, 9-16) and the two inner mouth corners (60, 64)
        that the SFM mapping leaves undefined.
    contour_right, contour_left : (17,) int
        Model-contour vertex chains of the subject's right and left face side
        (candidates for the sliding jaw landmarks 0-7 and 9-16).
    boundary_loop : (B,) int
        The mesh's outer boundary loop (the face mask's edge).
    name : str
    checksum : str
        SHA-256 of the shape file (first 16 hex digits).
    directory : pathlib.Path

    Examples
    --------
    >>> from workbench.model import load_model
    >>> model = load_model()  # from $WORKBENCH_MODEL_DIR, else ../shared/models/sfm
    >>> model.name, model.mean.shape, model.triangles.shape
    ('sfm_3448', (3448, 3), (6736, 3))
    >>> model.identity_basis.shape  # 63 identity components, each one standard deviation (mm)
    (63, 3448, 3)
    """

    mean: np.ndarray
    identity_basis: np.ndarray
    eigenvalues: np.ndarray
    triangles: np.ndarray
    texcoords: np.ndarray
    blendshapes: np.ndarray
    blendshape_names: tuple
    landmark_to_vertex: np.ndarray
    contour_right: np.ndarray
    contour_left: np.ndarray
    boundary_loop: np.ndarray
    name: str
    checksum: str
    directory: Path = field(default=Path("."))

    @property
    def n_vertices(self) -> int:
        return self.mean.shape[0]

    @property
    def n_identity(self) -> int:
        return self.identity_basis.shape[0]

    def identity_mesh(self, u: np.ndarray) -> np.ndarray:
        """Neutral identity mesh ``I = mean + sum_k u_k B_k``.

        Parameters
        ----------
        u : (K',) float
            Identity coefficients (standard-deviation units), K' <= K.

        Returns
        -------
        (N, 3) float
        """
        u = np.asarray(u, dtype=np.float64)
        return self.mean + np.tensordot(u, self.identity_basis[: len(u)], axes=1)

    @cached_property
    def inner_landmarks(self) -> np.ndarray:
        """(49,) int: iBUG indices 17-67 that have a fixed vertex."""
        idx = np.arange(17, 68)
        return idx[self.landmark_to_vertex[idx] >= 0]


def _load_mapping(path: Path) -> np.ndarray:
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise ModelFileError(path, "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(path, f"not valid TOML ({exc})") from None
    table = doc.get("landmark_mappings")
    if not isinstance(table, dict) or not table:
        raise ModelFileError(path, "has no [landmark_mappings] table")
    mapping = np.full(68, -1, dtype=np.int64)
    for key, vertex in table.items():
        k = int(key) - 1  # the file is 1-based
        if not 0 <= k < 68:
            raise ModelFileError(path, f"landmark number {key} is outside 1..68")
        mapping[k] = int(vertex)
    return mapping


def _load_contours(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        doc = json.loads(path.read_text())
        mc = doc["model_contour"]
        right = np.asarray(mc["right_contour"], dtype=np.int64)
        left = np.asarray(mc["left_contour"], dtype=np.int64)
    except FileNotFoundError:
        raise ModelFileError(path, "file not found") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(path, f"not a model-contour JSON file ({exc.__class__.__name__}: {exc})") from None
    return right, left


def load_blendshapes(path: str | os.PathLike, n_vertices: int) -> tuple[np.ndarray, tuple]:
    """Read an eos blendshape file.

    Returns
    -------
    deformations : (E, N, 3) float
    names : tuple of str
    """
    r = _Reader(Path(path))
    count = r.u64("blendshape count", limit=1000)
    names, shapes = [], []
    for i in range(count):
        names.append(r.string(f"name of blendshape {i}"))
        d = r.matrix(f"blendshape {i}").ravel()
        if d.size != 3 * n_vertices:
            raise ModelFileError(path, f"blendshape {names[-1]!r} has {d.size // 3} vertices, model has {n_vertices}")
        shapes.append(d.reshape(n_vertices, 3))
    r.expect_end()
    return np.stack(shapes), tuple(names)


def boundary_loop(F: np.ndarray) -> np.ndarray:
    """Longest boundary loop of a triangle mesh (libigl), as vertex indices."""
    import igl

    return np.asarray(igl.boundary_loop(np.ascontiguousarray(F, dtype=np.int64)), dtype=np.int64)


def load_model(directory: str | os.PathLike | None = None, *, name: str | None = None) -> FaceModel:
    """Load the face model: the SFM unless another face-model plugin is chosen.

    Parameters
    ----------
    directory : path-like, optional
        Passed to the plugin's factory; for the SFM its directory (default
        :func:`default_model_dir`).
    name : str, optional
        The face-model plugin (entry-point group ``workbench.face_models``);
        default ``$WORKBENCH_FACE_MODEL``, else ``sfm``, the built-in
        :func:`load_sfm`.

    Raises
    ------
    ModelFileError
        If a file is missing, truncated or inconsistent; the message names it.
    WorkbenchError
        If no face-model plugin of that name is installed, or it does not return a :class:`FaceModel`.
    """
    from workbench.plugins import load

    name = name or os.environ.get(FACE_MODEL_ENV) or "sfm"
    return load("workbench.face_models", name, FaceModel, directory=directory)


def factory(directory: str | os.PathLike | None = None) -> FaceModel:
    """Entry point of the ``sfm`` face model (``workbench.face_models``): :func:`load_sfm`."""
    return load_sfm(directory)


def load_sfm(directory: str | os.PathLike | None = None) -> FaceModel:
    """Load the SFM from ``directory`` (default :func:`default_model_dir`).

    Raises
    ------
    ModelFileError
        If a file is missing, truncated or inconsistent; the message names it.
    """
    d = Path(directory) if directory is not None else default_model_dir()
    shape_path = d / SHAPE_FILE
    r = _Reader(shape_path)
    r.u32("class version")
    mean = r.matrix("shape mean").ravel()
    basis = r.matrix("shape basis")
    eigenvalues = r.matrix("shape eigenvalues").ravel()
    triangles = r.triangles("shape triangles")
    for what in ("colour mean", "colour basis", "colour eigenvalues"):
        r.matrix(what)
    r.triangles("colour triangles")
    n_tc = r.u64("texture coordinate count")
    texcoords = np.frombuffer(r._take(16 * n_tc, "texture coordinates"), "<f8").reshape(n_tc, 2).copy()
    r.expect_end()

    n = mean.size // 3
    if mean.size % 3 or basis.shape[0] != mean.size or eigenvalues.size != basis.shape[1]:
        raise ModelFileError(shape_path, "inconsistent sizes of mean, basis and eigenvalues")
    if triangles.size == 0 or triangles.min() < 0 or triangles.max() >= n:
        raise ModelFileError(shape_path, "triangle indices out of range")
    if n_tc != n:
        raise ModelFileError(shape_path, f"{n_tc} texture coordinates for {n} vertices")
    if np.any(eigenvalues <= 0):
        raise ModelFileError(shape_path, "non-positive PCA eigenvalues")

    k = basis.shape[1]
    rescaled = (basis * np.sqrt(eigenvalues)[None, :]).T.reshape(k, n, 3)
    blendshapes, names = load_blendshapes(d / BLENDSHAPE_FILE, n)
    mapping = _load_mapping(d / MAPPING_FILE)
    if mapping.max() >= n:
        raise ModelFileError(d / MAPPING_FILE, f"vertex index {mapping.max()} beyond the model's {n} vertices")
    right, left = _load_contours(d / CONTOUR_FILE)
    if max(right.max(), left.max()) >= n:
        raise ModelFileError(d / CONTOUR_FILE, "contour vertex index beyond the model's vertices")
    checksum = hashlib.sha256(r.data).hexdigest()[:16]
    return FaceModel(
        mean=mean.reshape(n, 3),
        identity_basis=rescaled,
        eigenvalues=eigenvalues,
        triangles=triangles,
        texcoords=texcoords,
        blendshapes=blendshapes,
        blendshape_names=names,
        landmark_to_vertex=mapping,
        contour_right=right,
        contour_left=left,
        boundary_loop=boundary_loop(triangles),
        name=f"sfm_{n}",
        checksum=checksum,
        directory=d.resolve(),
    )
