"""What every kind of plugin provides: one Protocol per entry-point group.

A plugin is a factory named by an entry point (``setup.cfg`` / ``pyproject.toml``); the object it
returns must satisfy its group's protocol here. :mod:`workbench.plugins` binds each group to its
protocol and checks every plugin when it is loaded, method signatures included
(:func:`workbench.plugins.check`). The protocols only describe; the first-party implementations live
in the stage packages (``workbench.sketch.mapping.HMMMatcher``, ``workbench.transfer.solvers``,
``workbench.model.sfm.FaceModel``) and in ``workbench_plugins``.

Units: image points are pixels with pixel centres at integers; meshes are millimetres.

This module imports nothing of the workbench, so every layer may import it.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["LandmarkDetector", "FaceModelLike", "StrokeMatcher", "Warper2D", "TransferSolver"]


@runtime_checkable
class LandmarkDetector(Protocol):
    """A landmark detector (entry-point group ``workbench.landmark_detectors``; factory: keyword options).

    Images are ``(h, w, 3)`` BGR or ``(h, w)`` grey uint8; a plugin converts
    what it needs (only around the box, where it can). Boxes are
    ``(left, top, right, bottom)`` float pixel coordinates.
    """

    name: str

    def detect(self, image: np.ndarray) -> np.ndarray:
        """Face boxes in an image, ``(n, 4)`` float, best first."""

    def landmarks(self, image: np.ndarray, box: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """68 iBUG points ``(68, 2)`` float (pixel centres at integers) of the face in ``box`` (4,).

        ``previous`` (68, 2) is the last frame's result while tracking; a
        detector may use it (to turn its crop, say) or ignore it.
        """


@runtime_checkable
class FaceModelLike(Protocol):
    """A 3D morphable face model (group ``workbench.face_models``; factory: ``directory=None``).

    :class:`workbench.model.sfm.FaceModel` is the first-party one (the Surrey Face Model).

    Attributes
    ----------
    name : str
    checksum : str
        Identifies the model's files; Performances record it.
    mean : (N, 3) float
        Mean shape, mm.
    identity_basis : (K, N, 3) float
        Identity principal components, mm per standard deviation.
    eigenvalues : (K,) float
    triangles : (F, 3) int
    texcoords : (N, 2) float
        Isomap coordinates in [0, 1].
    landmark_to_vertex : (68,) int
        The mesh vertex of each iBUG landmark (-1 where the model has none).
    boundary_loop : (B,) int
        The face mask's boundary, the vertices a transfer keeps fixed.
    """

    name: str
    checksum: str
    mean: np.ndarray
    identity_basis: np.ndarray
    eigenvalues: np.ndarray
    triangles: np.ndarray
    texcoords: np.ndarray
    landmark_to_vertex: np.ndarray
    boundary_loop: np.ndarray

    def identity_mesh(self, u: np.ndarray) -> np.ndarray:
        """The identity (N, 3) mm of coefficients ``u`` (K,) in standard deviations."""


@runtime_checkable
class StrokeMatcher(Protocol):
    """A sketch matcher (group ``workbench.sketch_matchers``; factory: ``(groups, sigma)``)."""

    name: str

    def match(self, strokes: list, groups: list, *, problems: list | None = None) -> list:
        """Map strokes to groups.

        Parameters
        ----------
        strokes : list of (m, 2) float
            Strokes in drawing order, face units.
        groups : list of (n_g, 2) float
            Each group's landmarks at t0, face units, in the group order of
            :func:`workbench.model.landmarks.load_groups`.
        problems : list of str, optional
            Per stroke, a reason it is unusable ("" if usable).

        Returns
        -------
        list of StrokeMatch
            One :class:`workbench.sketch.mapping.StrokeMatch` per stroke.
        """


@runtime_checkable
class Warper2D(Protocol):
    """A 2D image warper, the paper's 2D baseline (group ``workbench.warpers_2d``; factory: keyword options)."""

    name: str

    def warp(self, frame: np.ndarray, src_landmarks: np.ndarray, dst_landmarks: np.ndarray, *,
             anchors: np.ndarray | None = None) -> np.ndarray:
        """The frame (h, w, 3) uint8 with the face warped from ``src_landmarks`` to ``dst_landmarks`` (68, 2).

        ``anchors`` (k, 2) pixels are extra points that must not move (the background warp's
        anchors); a warper without use for them accepts and ignores them.
        """


@runtime_checkable
class TransferSolver(Protocol):
    """An identity-deformation solver (group ``workbench.transfer_solvers``; factory: ``(weights)``).

    Built once for a mesh, its constraint points and its fixed vertices (:meth:`prepare`, the
    expensive part); then :meth:`solve` maps constraint targets to deformed vertices cheaply.

    Attributes
    ----------
    name : str
    timings : workbench.transfer.solvers.Timings
        Seconds of the last :meth:`prepare` and :meth:`solve`.
    """

    name: str
    timings: object

    def prepare(self, V: np.ndarray, F: np.ndarray, constraints, fixed: np.ndarray) -> None:
        """Prepare for mesh ``V`` (N, 3) mm, ``F`` (M, 3) int, ``constraints``
        (:class:`workbench.transfer.solvers.Constraints`, m points) and ``fixed`` (k,) vertex indices."""

    def solve(self, targets: np.ndarray) -> np.ndarray:
        """Deformed vertices (N, 3) mm for constraint targets (m, 3) mm."""
