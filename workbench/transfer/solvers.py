"""Deforming the identity mesh to landmark targets: deformation transfer (eqs. 9-11) and libigl alternatives.

All solvers share one interface: built once for a mesh, its constraint
points and its fixed vertices (:meth:`prepare`, the expensive part), then
:meth:`solve` maps a (m, 3) array of constraint targets to the deformed
vertices (N, 3) cheaply. So refining the targets for the same constraint set
costs only a solve.

Constraints are points on the mesh: a vertex, or a barycentric point of a
face (refinement constrains points of contour lines). The libigl methods
handle hard vertex constraints only: a barycentric constraint goes to its
largest-weight vertex there.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from workbench.core.errors import WorkbenchError

#: The first-party solvers (entry points of ``workbench.transfer_solvers``; :func:`workbench.plugins.names`
#: lists what is installed).
METHODS = ("dt", "biharmonic", "arap")


@dataclass(frozen=True)
class Constraints:
    """Points on the mesh: ``faces`` (m,) int and ``bary`` (m, 3) float barycentric coordinates."""

    faces: np.ndarray
    bary: np.ndarray

    @staticmethod
    def at_vertices(vertices: np.ndarray, F: np.ndarray) -> "Constraints":
        """Constraints exactly at ``vertices`` (m,), expressed on one incident face each."""
        vertices = np.asarray(vertices, dtype=np.int64)
        face_of = np.full(int(F.max()) + 1, -1)
        corner_of = np.zeros(int(F.max()) + 1, dtype=np.int64)
        for k in range(3):
            face_of[F[:, k]] = np.arange(len(F))
            corner_of[F[:, k]] = k
        faces = face_of[vertices]
        if np.any(faces < 0):
            raise WorkbenchError("a constrained vertex belongs to no triangle")
        bary = np.zeros((len(vertices), 3))
        bary[np.arange(len(vertices)), corner_of[vertices]] = 1.0
        return Constraints(faces, bary)

    def matrix(self, F: np.ndarray, n_columns: int) -> sp.csr_matrix:
        """(m, n_columns) selection matrix: row k is the barycentric combination of its face's vertices."""
        m = len(self.faces)
        rows = np.repeat(np.arange(m), 3)
        return sp.csr_matrix((self.bary.ravel(), (rows, F[self.faces].ravel())), shape=(m, n_columns))

    def nearest_vertices(self, F: np.ndarray) -> np.ndarray:
        """(m,) the largest-weight vertex of each constraint."""
        return F[self.faces, np.argmax(self.bary, axis=1)]

    def points(self, V: np.ndarray, F: np.ndarray) -> np.ndarray:
        """(m, 3) positions of the constraint points on mesh V."""
        return np.einsum("mk,mkd->md", self.bary, V[F[self.faces]])


@dataclass(frozen=True)
class TransferWeights:
    """Weights of eq. 9: smoothness w_s, identity w_r, landmarks w_l (mesh in mm)."""

    smooth: float = 1.0
    identity: float = 0.1
    landmark: float = 1.0


@dataclass
class Timings:
    """Seconds spent in :meth:`prepare` (assembly, factorisation) and the last :meth:`solve`."""

    assemble: float = 0.0
    factorise: float = 0.0
    solve: float = 0.0
    extra: dict = field(default_factory=dict)


def triangle_adjacency(F: np.ndarray) -> np.ndarray:
    """(P, 2) pairs of triangles sharing an edge, each pair once."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    face = np.tile(np.arange(len(F)), 3)
    key = np.sort(e, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, face = key[order], face[order]
    same = np.all(key[1:] == key[:-1], axis=1)
    return np.column_stack([face[:-1][same], face[1:][same]])


def deformation_gradient_operator(V: np.ndarray, F: np.ndarray) -> sp.csr_matrix:
    """Sparse G with ``(G x)[3 i + j] = Q_i[c, j]`` for one coordinate c of the unknowns x.

    Unknowns: the N vertex coordinates, then one extra vertex per triangle
    (Sumner and Popovic's fourth vertex, ``v4 = v1 + n / sqrt(|n|)``).
    ``Q_i = [v2 - v1, v3 - v1, v4 - v1]^ [v2 - v1, v3 - v1, v4 - v1]^-1``.

    Returns
    -------
    (3 F, N + F) sparse
    """
    N, nF = len(V), len(F)
    v1, v2, v3 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(v2 - v1, v3 - v1)
    v4 = v1 + n / np.sqrt(np.linalg.norm(n, axis=1, keepdims=True))
    frame = np.stack([v2 - v1, v3 - v1, v4 - v1], axis=2)  # columns are the edge vectors
    W = np.linalg.inv(frame)  # (F, 3, 3): row k pairs with edge k
    rows = (3 * np.arange(nF)[:, None] + np.arange(3)[None, :])  # (F, 3) one row per column j of Q
    cols = np.column_stack([F, N + np.arange(nF)])  # v1, v2, v3, v4
    # Q[c, j] = sum_k (x_{k+1} - x_1) W[k, j]
    coef = np.concatenate([-W.sum(axis=1)[:, None, :], W], axis=1)  # (F, 4, 3): vertex, j
    r = np.broadcast_to(rows[:, None, :], (nF, 4, 3)).ravel()
    c = np.broadcast_to(cols[:, :, None], (nF, 4, 3)).ravel()
    return sp.csr_matrix((coef.ravel(), (r, c)), shape=(3 * nF, N + nF))


def fourth_vertices(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(F, 3) the extra vertex of each triangle of mesh V."""
    v1, v2, v3 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(v2 - v1, v3 - v1)
    return v1 + n / np.sqrt(np.linalg.norm(n, axis=1, keepdims=True))


class DeformationTransfer:
    """The paper's solver (eqs. 9-11), after Sumner and Popovic 2004.

    Energy over the deformed vertices (and the triangles' fourth vertices)::

        w_s mean_{adjacent i, j} |Q_i - Q_j|_F^2 + w_r / 2 mean_i |Q_i - Id|_F^2
          + w_l / 2 mean_k |c_k(V^) - l~_k|^2 (mm^2),   fixed vertices held exactly,

    c_k being constraint point k (a vertex or a barycentric point). The
    paper writes sums; with sums the balance depends on how many triangles
    and constraints there are (and on the length unit), so we use means
    (docs/transfer.md). The
    normal equations ``M x = w_r G^T b + w_l S^T l~`` are the same for x, y
    and z; the fixed vertices are eliminated and ``M_ff`` is factorised once
    (SuperLU). As the solution is affine in the targets, :meth:`prepare` also
    precomputes ``x_f = C + K l~`` (one back-substitution per constraint),
    so :meth:`solve` is a dense (N x m) product.
    """

    name = "dt"

    def __init__(self, weights: TransferWeights = TransferWeights()):
        self.weights = weights
        self.timings = Timings()

    def prepare(self, V: np.ndarray, F: np.ndarray, constraints: Constraints, fixed: np.ndarray, *,
                response: bool = True) -> None:
        """Assemble and factorise for mesh (V, F), ``constraints`` and ``fixed`` vertex indices.

        ``response=False`` skips the response matrix K (one back-substitution per constraint): for a
        system solved once, such as a refinement's, :meth:`solve` then back-substitutes instead.
        """
        t0 = time.perf_counter()
        w = self.weights
        N, nF = len(V), len(F)
        n = N + nF
        G = deformation_gradient_operator(V, F)
        pairs = triangle_adjacency(F)
        P = len(pairs)
        rows = np.repeat(np.arange(3 * P), 2)
        cols = np.column_stack([3 * pairs[:, 0:1] + np.arange(3), 3 * pairs[:, 1:2] + np.arange(3)])
        cols = np.stack([cols[:, :3], cols[:, 3:]], axis=2).reshape(-1)
        vals = np.tile([1.0, -1.0], 3 * P)
        D = sp.csr_matrix((vals, (rows, cols)), shape=(3 * P, 3 * nF))
        S = constraints.matrix(F, n)
        GtG = (G.T @ G).tocsr()
        DG = D @ G
        # Each term is a mean over its elements (adjacent pairs, triangles, constraints): the balance
        # set by the weights does not change with the mesh resolution or the number of constraints.
        ws, wr, wl = 2 * w.smooth / P, w.identity / nF, w.landmark / max(S.shape[0], 1)
        self._wl = wl
        M = (ws * (DG.T @ DG) + wr * GtG + wl * (S.T @ S)).tocsc()
        fixed = np.unique(np.asarray(fixed, dtype=np.int64))
        free = np.setdiff1d(np.arange(n), fixed)
        x_fixed = V[fixed]
        # Right-hand side parts that do not depend on the targets: the identity term's b and the fixed vertices.
        b = np.zeros((3 * nF, 3))
        for c in range(3):
            b[c::3, c] = 1.0  # row 3i + j of Q_i's column j ... coordinate c selects Q_i[c, j] = delta_cj
        rhs0 = wr * (G.T @ b)
        Mff = M[free][:, free].tocsc()
        Mfk = M[free][:, fixed]
        St = S.T.tocsr()
        self.timings.assemble = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            lu = spla.splu(Mff, permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as exc:
            raise WorkbenchError(f"the transfer system is singular ({exc}): fix at least one vertex "
                                 f"or use a positive identity weight") from None
        self.timings.factorise = time.perf_counter() - t1
        t2 = time.perf_counter()
        C = lu.solve(np.asarray(rhs0[free] - Mfk @ x_fixed))
        K = lu.solve(np.asarray(wl * St[free].toarray())) if response else np.zeros((len(free), 0))
        if not (np.all(np.isfinite(C)) and np.all(np.isfinite(K))):
            raise WorkbenchError("the transfer system is singular (non-finite solution)")
        is_vertex = free < N
        self._vertex_rows = free[is_vertex]
        self._C, self._K = C[is_vertex], (K[is_vertex] if response else None)
        self._lu, self._free, self._rhs0, self._Mfk, self._St = lu, free, rhs0, Mfk, St
        self._fixed, self._x_fixed, self._N = fixed, x_fixed, N
        self.timings.extra["response"] = time.perf_counter() - t2
        self.timings.extra["unknowns"] = int(free.size)
        self.timings.extra["nnz_L+U"] = int(lu.L.nnz + lu.U.nnz)

    def solve(self, targets: np.ndarray) -> np.ndarray:
        """Deformed vertices (N, 3) for constraint targets (m, 3): a dense product (or a back-substitution
        when :meth:`prepare` skipped the response matrix)."""
        t0 = time.perf_counter()
        if self._K is None:
            out = self.backsubstitute(targets)
            self.timings.solve = time.perf_counter() - t0
            return out
        out = np.empty((self._N, 3))
        out[self._fixed[self._fixed < self._N]] = self._x_fixed[self._fixed < self._N]
        out[self._vertex_rows] = self._C + self._K @ targets
        self.timings.solve = time.perf_counter() - t0
        return out

    def backsubstitute(self, targets: np.ndarray) -> np.ndarray:
        """The same as :meth:`solve` through the LU factors (a true back-substitution; slower)."""
        rhs = self._rhs0[self._free] - self._Mfk @ self._x_fixed + self._St[self._free] @ (self._wl * targets)
        x = self._lu.solve(np.asarray(rhs))
        out = np.empty((self._N, 3))
        out[self._fixed[self._fixed < self._N]] = self._x_fixed[self._fixed < self._N]
        out[self._vertex_rows] = x[self._free < self._N]
        return out


def _handles(constraints: Constraints, F: np.ndarray, fixed: np.ndarray) -> tuple:
    """Hard handles of the libigl solvers: the constraints' nearest vertices, then the fixed ones.

    A constraint point off its nearest vertex (a landmark's surface point, a contour point) moves that
    vertex by the point's own displacement (target minus the point's rest position), not onto the target.

    Returns
    -------
    b : (k,) int
        Distinct handle vertices.
    order : (k,) int
        Position of each handle in ``[constraints..., fixed...]``; ``order < m`` marks constraint handles.
    m : int
        Number of constraints.
    """
    handles = constraints.nearest_vertices(F)
    fixed = np.setdiff1d(np.unique(fixed), handles)
    b = np.concatenate([handles, fixed]).astype(np.int64)
    _, first = np.unique(b, return_index=True)
    order = np.sort(first)
    return b[order], order, len(handles)


class _HandleSolver:
    """What the libigl solvers share: hard handles at the constraints' nearest vertices and the fixed ones
    (:func:`_handles`), each constraint handle moved by its point's displacement."""

    name = ""

    def __init__(self, weights: TransferWeights = TransferWeights()):
        self.weights = weights
        self.timings = Timings()

    def prepare(self, V, F, constraints: Constraints, fixed) -> None:
        """Handles of mesh ``V`` (N, 3) mm, ``F`` (M, 3), then the method's own precomputation (:meth:`_factorise`)."""
        t0 = time.perf_counter()
        self.V = np.asarray(V, dtype=np.float64)
        self._b, self._order, self._m = _handles(constraints, F, fixed)
        self._rest = constraints.points(self.V, F)
        self._setup()
        self.timings.assemble = time.perf_counter() - t0
        t1 = time.perf_counter()
        self._factorise(np.asarray(F, dtype=np.int64))
        self.timings.factorise = time.perf_counter() - t1

    def solve(self, targets: np.ndarray) -> np.ndarray:
        """Deformed vertices (N, 3) mm for constraint targets (m, 3) mm."""
        t0 = time.perf_counter()
        disp = np.zeros((len(self._b), 3))
        k = self._order < self._m
        disp[k] = targets[self._order[k]] - self._rest[self._order[k]]
        out = self._deform(disp)
        self.timings.solve = time.perf_counter() - t0
        return out

    def _setup(self) -> None:
        """Per-method set-up, counted as assembly."""

    def _factorise(self, F: np.ndarray) -> None:
        raise NotImplementedError

    def _deform(self, disp: np.ndarray) -> np.ndarray:
        """The mesh with the handles moved by ``disp`` (k, 3) mm (fixed handles: zero)."""
        raise NotImplementedError


class Biharmonic(_HandleSolver):
    """libigl biharmonic deformation: constraint and fixed vertices as handles (``igl.harmonic``, k = 2).

    :meth:`prepare` computes the biharmonic coordinates (one column per
    handle); :meth:`solve` blends the handles' displacements with them.
    """

    name = "biharmonic"

    def _factorise(self, F: np.ndarray) -> None:
        import igl

        self._W = igl.harmonic(self.V, F, self._b, np.eye(len(self._b)), 2)

    def _deform(self, disp: np.ndarray) -> np.ndarray:
        return self.V + self._W @ disp


class Arap(_HandleSolver):
    """libigl as-rigid-as-possible deformation (``igl.arap_precomputation`` / ``igl.arap_solve``)."""

    name = "arap"

    def __init__(self, weights: TransferWeights = TransferWeights(), iterations: int = 10):
        super().__init__(weights)
        self.iterations = iterations

    def _setup(self) -> None:
        import igl

        self.data = igl.ARAPData()
        self.data.max_iter = self.iterations

    def _factorise(self, F: np.ndarray) -> None:
        import igl

        igl.arap_precomputation(self.V, F, 3, self._b.astype(np.int32), self.data)

    def _deform(self, disp: np.ndarray) -> np.ndarray:
        import igl

        return igl.arap_solve(self.V[self._b] + disp, self.data, self.V.copy())


def make_solver(method: str, weights: TransferWeights = TransferWeights()):
    """Transfer-solver plugin ``method`` (group ``workbench.transfer_solvers``): ``dt`` (the paper's
    deformation transfer), ``biharmonic``, ``arap``, or a third party's.

    Raises
    ------
    WorkbenchError
        No such solver installed (the message lists the installed ones), or it breaks the protocol.

    Examples
    --------
    A square of two triangles (mm), vertex 0 held, vertex 3 constrained:

    >>> import numpy as np
    >>> from workbench.transfer import Constraints, make_solver
    >>> V = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0], [10.0, 10.0, 0.0]])
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> solver = make_solver("dt")
    >>> solver.prepare(V, F, Constraints.at_vertices([3], F), fixed=[0])
    >>> bool(np.allclose(solver.solve(V[[3]]), V))  # the rest pose is its own solution
    True
    >>> solver.solve(V[[3]] + [0.0, 0.0, 2.0]).round(2) + 0.0  # vertex 3 lifted 2 mm: the square tilts
    array([[ 0.,  0.,  0.],
           [10.,  0.,  1.],
           [ 0., 10.,  1.],
           [10., 10.,  2.]])
    """
    from workbench.plugins import load

    return load("workbench.transfer_solvers", method, weights=weights)
