"""Debug overlay: detected landmarks, fitted landmarks and the fitted mesh drawn on a frame."""

from __future__ import annotations

import cv2
import numpy as np

from workbench.fitting.performance import Performance

DETECTED = (0, 220, 0)  # BGR green
FITTED = (0, 0, 255)  # red
MESH = (255, 160, 0)  # light blue


def mesh_edges(F: np.ndarray) -> np.ndarray:
    """Unique undirected edges (M, 2) of triangles (F, 3)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    return np.unique(np.sort(e, axis=1), axis=0)


def draw_overlay(frame: np.ndarray, perf: Performance, t: int, *, edges: np.ndarray | None = None,
                 mesh: bool = True, identity_vertices: np.ndarray | None = None,
                 expression_basis: np.ndarray | None = None) -> np.ndarray:
    """Frame ``t`` with the fit drawn on it.

    Parameters
    ----------
    frame : (h, w, 3) uint8
    perf : Performance
    t : int
    edges : (M, 2) int, optional
        Precomputed :func:`mesh_edges` of ``perf.triangles``.
    mesh : bool
        Draw the projected mesh wireframe (front-facing triangles' edges).
    identity_vertices : (N, 3) float, optional
        An edited identity I^: draw ``I^ + E_t`` posed with the frame's
        camera, and its landmark vertices instead of the fitted landmarks.
    expression_basis : (E, N, 3) float, optional
        Expression shapes carried over to I^ (replaces the Performance's).

    Returns
    -------
    (h, w, 3) uint8
        A copy with the half-transparent wireframe (blue), fitted landmarks (red) and detected
        landmarks (green); invalid frames get a red note.
    """
    out = frame.copy()
    if not perf.valid[t]:
        reason = perf.meta.get("reasons", {}).get(str(t), "no fit")
        cv2.putText(out, f"frame {t}: {reason}", (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 255), 2,
                    cv2.LINE_AA)
        return out
    sub = 4  # fixed-point subpixel bits for cv2 drawing
    X = perf.camera_vertices(t, identity_vertices, expression_basis)
    uv = perf.project(X)
    fitted = perf.fitted_landmarks[t] if identity_vertices is None else \
        perf.landmark_points(t, identity_vertices, expression_basis)
    if mesh:
        F = perf.triangles
        n = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
        front = np.einsum("ij,ij->i", n, X[F[:, 0]]) < 0
        e = mesh_edges(F[front]) if edges is None else edges
        pts = np.round(uv[e] * (1 << sub)).astype(np.int32)
        layer = out.copy()
        cv2.polylines(layer, list(pts), False, MESH, 1, cv2.LINE_AA, sub)
        out = cv2.addWeighted(layer, 0.5, out, 0.5, 0.0)  # half-transparent, so the face stays visible
    for arr, color, r in ((fitted, FITTED, 3), (perf.landmarks[t], DETECTED, 2)):
        for p in arr[np.all(np.isfinite(arr), axis=1)]:
            cv2.circle(out, tuple(np.round(p * (1 << sub)).astype(int)), r << sub, color, -1, cv2.LINE_AA, sub)
    return out
