"""Carrying a 2D landmark edit made on frame t0 to any frame t (the 2D baseline of sec. 9.3).

The paper's 2D baseline warps every frame, but the user edits one. :func:`propagate_edit` moves
each landmark of frame t by t0's displacement of it, rotated and scaled by the similarity transform
(Procrustes, :func:`similarity_transform`) that aligns t0's landmarks with t's. The 2D-warper plugins
(``workbench.warpers_2d``) and ``workbench render --method 2d-*`` use it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["similarity_transform", "propagate_edit"]


def similarity_transform(A: np.ndarray, B: np.ndarray) -> tuple:
    """Least-squares similarity ``B ~ A @ S.T + t`` (Umeyama 1991, no reflection).

    Parameters
    ----------
    A, B : (n, 2) float
        Corresponding points; rows with a NaN in either are ignored.

    Returns
    -------
    S : (2, 2) float
        Scale times rotation.
    t : (2,) float
    """
    A = np.asarray(A, np.float64)
    B = np.asarray(B, np.float64)
    ok = np.isfinite(A).all(1) & np.isfinite(B).all(1)
    if ok.sum() < 2:
        raise ValueError("a similarity transform needs at least two finite point pairs")
    A, B = A[ok], B[ok]
    ma, mb = A.mean(0), B.mean(0)
    A0, B0 = A - ma, B - mb
    var = (A0 ** 2).sum()
    if var <= 0:
        return np.eye(2), mb - ma
    U, sig, Vt = np.linalg.svd(B0.T @ A0)  # cross-covariance (target x source)
    D = np.diag([1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    R = U @ D @ Vt
    s = float((sig * np.diag(D)).sum() / var)
    S = s * R
    return S, mb - ma @ S.T


def propagate_edit(L_t0: np.ndarray, L_t0_edited: np.ndarray, L_t: np.ndarray) -> np.ndarray:
    """Edited landmarks of frame t (68, 2): t's landmarks plus t0's edit carried by the t0 -> t similarity.

    ``L_t + (L_t0_edited - L_t0) @ S.T`` with ``S`` from
    :func:`similarity_transform` ``(L_t0, L_t)``; exactly ``S L_t0_edited + t``
    when frame t is a similarity transform of frame t0. Landmarks that are
    NaN in ``L_t`` stay NaN; a landmark whose edit is NaN is not moved.
    """
    L_t0 = np.asarray(L_t0, np.float64)
    L_e = np.asarray(L_t0_edited, np.float64)
    L_t = np.asarray(L_t, np.float64)
    if not (L_t0.shape == L_e.shape == L_t.shape) or L_t.ndim != 2 or L_t.shape[1] != 2:
        raise ValueError(f"landmark arrays must have one (n, 2) shape, got {L_t0.shape}, {L_e.shape}, {L_t.shape}")
    S, _ = similarity_transform(L_t0, L_t)
    delta = L_e - L_t0
    delta[~np.isfinite(delta).all(1)] = 0.0
    return L_t + delta @ S.T
