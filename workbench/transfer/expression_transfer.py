"""Optional: carry the expression offsets over to the edited identity (Sumner and Popovic's own use).

By default every frame is ``V^_t = I^ + E_t`` with the *original* expression
offsets E_t, so an expression moves each vertex by the same millimetres as
before the edit. With expression transfer each expression shape S_k (the
offset ``I -> I + S_k``) is re-expressed on I^ by deformation transfer: the
per-triangle deformation gradients of ``I -> I + S_k`` are applied to I^'s
triangles and the vertices solved in least squares,

    S^_k = argmin_x sum_i |Q_i(I^ + x) - Q_i^k|_F^2 + eps |x - S_k|^2,

the small ``eps`` term fixing the translation that gradients leave free (and
keeping unchanged regions' offsets). So a mouth made 20 % wider also opens 20
% wider, as the paper's full-head method would give. One factorisation serves
all E shapes.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from workbench.transfer.solvers import deformation_gradient_operator, fourth_vertices

EPS = 1e-3


def transfer_expressions(I: np.ndarray, I_hat: np.ndarray, F: np.ndarray, shapes: np.ndarray,
                         eps: float = EPS) -> np.ndarray:
    """Expression offsets (E, N, 3) for I^ that reproduce ``shapes`` (E, N, 3)'s deformation gradients.

    With ``I_hat == I`` the result equals ``shapes`` (up to solver precision).
    """
    N, nF = len(I), len(F)
    G_src = deformation_gradient_operator(I, F)
    G_dst = deformation_gradient_operator(I_hat, F)
    reg = sp.diags(np.r_[np.full(N, eps), np.zeros(nF)])
    A = (G_dst.T @ G_dst + reg).tocsc()
    # The fourth vertices need a little regularisation too (they are otherwise only tied to Q).
    A = A + sp.diags(np.r_[np.zeros(N), np.full(nF, eps * 1e-3)]).tocsc()
    lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A")
    out = np.empty_like(shapes)
    for k, S in enumerate(shapes):
        Q = G_src @ np.vstack([I + S, fourth_vertices(I + S, F)])  # (3F, 3) target gradients
        rhs = G_dst.T @ Q + reg @ np.vstack([I_hat + S, np.zeros((nF, 3))]) \
            + eps * 1e-3 * np.vstack([np.zeros((N, 3)), fourth_vertices(I_hat + S, F)])
        x = lu.solve(np.asarray(rhs))
        out[k] = x[:N] - I_hat
    return out
