"""The fit judged in 3D: identity error against known truth, plausibility and consistency on real clips.

* :func:`similarity_align` / :func:`identity_error`: a fitted neutral face
  against the true one after the best similarity (rotation, translation,
  scale), as a face scanned at an unknown distance would be compared;
* :func:`rendered_case`: a synthetic video *rendered* with a real face's
  texture and head turns, tracked by the shipped detector (not given exact
  projections), fitted, and compared with the truth; beside it the unfitted
  mean face, eos per frame and eos's per-frame identities averaged;
* :func:`workbench.fitting.fit.identity_plausibility` (used here): |u| and
  the largest deviation of a fitted identity in the model's own standard
  deviations;
* :func:`halves_agreement`: the identities fitted from two disjoint halves of
  one video, compared after alignment;
* :func:`size_gauge`: how nearly the model can change a face's size without
  its shape (why a landmark fit's size is the prior's).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from workbench.core.camera import rotation_angle


def similarity_align(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, float]:
    """``X`` (N, 3) moved onto ``Y`` (N, 3) by the least-squares similarity (Umeyama 1991).

    Returns
    -------
    aligned : (N, 3) float
        ``s R X + t``.
    scale : float
        ``s``: how much ``X`` had to be enlarged (> 1: ``X`` is too small).

    Examples
    --------
    A point cloud shrunk to 80 %, turned and moved is aligned back exactly:

    >>> import numpy as np
    >>> from workbench.evaluate import similarity_align
    >>> Y = np.random.default_rng(0).normal(size=(100, 3)) * 30.0
    >>> c, s = np.cos(0.3), np.sin(0.3)
    >>> X = 0.8 * Y @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T + [5.0, -3.0, 12.0]
    >>> aligned, scale = similarity_align(X, Y)
    >>> round(scale, 6), bool(np.allclose(aligned, Y))
    (1.25, True)
    """
    mx, my = X.mean(0), Y.mean(0)
    A, B = X - mx, Y - my
    U, S, Vt = np.linalg.svd(B.T @ A / len(X))
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.diag([1.0, 1.0, d])
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / (A**2).sum(1).mean())
    return s * A @ R.T + my, s


def identity_error(fitted: np.ndarray, truth: np.ndarray) -> dict:
    """Per-vertex distance (mm) of ``fitted`` to ``truth`` after :func:`similarity_align`.

    Returns
    -------
    dict
        ``mean_mm``, ``p95_mm``, ``scale`` (the factor the fit needed).
    """
    aligned, s = similarity_align(fitted, truth)
    d = np.linalg.norm(aligned - truth, axis=1)
    return {"mean_mm": float(d.mean()), "p95_mm": float(np.percentile(d, 95)), "scale": s}


def mesh_image_error(syn, basis, frames: dict, focal: float, principal_point, valid: np.ndarray) -> float:
    """How far the fitted face lies from the true one *in the image*: over the ``valid`` frames of a
    render, the mean distance between the projections of each vertex of the fitted and of the true mesh,
    divided by the true outer-eye-corner distance.

    The landmark NME measures the fit against the detector's points, and so rewards a face bent to
    follow the detector's errors; this measures it against the face that was rendered (docs/fitting.md,
    "2D accuracy against the truth").

    Parameters
    ----------
    syn : Synthetic
    basis : ExpressionBasis
        The basis ``frames`` were fitted with.
    frames : dict
        :func:`~workbench.fitting.fit.fit_frames`'s result: ``identity_vertices`` (N, 3) mm, ``expression``
        (T, E), ``rotation`` (T, 3, 3), ``translation`` (T, 3) mm.
    focal : float
        The fit's focal length, px.
    principal_point : (2,) float
    valid : (T,) bool
    """
    from workbench.core.camera import project, transform

    errors = []
    for t in np.flatnonzero(valid):
        X = transform(frames["identity_vertices"] + np.tensordot(frames["expression"][t], basis.shapes, 1),
                      frames["rotation"][t], frames["translation"][t])
        p = project(X, focal, principal_point)
        q = project(syn.camera_vertices(t), syn.focal, syn.principal_point)
        eyes = np.linalg.norm(syn.landmarks[t, 45] - syn.landmarks[t, 36])
        errors.append(np.linalg.norm(p - q, axis=1).mean() / eyes)
    return float(np.mean(errors))


def size_gauge(model) -> dict:
    """How nearly the identity basis changes the face's size without changing its shape.

    The centred mean face ``m`` (N, 3) is fitted, by least squares, as ``B^T c`` plus a translation
    (``B`` the identity basis, (K, N, 3) mm per standard deviation): then ``mean + eps (B^T c)`` is the
    mean face enlarged by ``1 + eps`` up to a residual. Where nearly all of ``m`` lies in the basis,
    the mean face and that larger face, further away, project to nearly the same landmarks, and only
    the identity prior (and the residual) decides the size (docs/fitting.md, "The scale criterion
    measures the prior, not the fit").

    Parameters
    ----------
    model : FaceModel

    Returns
    -------
    dict
        ``fraction``: share of ``|m|^2`` in the span of the basis and a translation;
        ``u_per_percent``: ``|c| / 100``, the change of ``u`` (standard deviations) that makes the
        face 1 % larger; ``residual_mm_per_percent``: RMS distance per vertex (mm) between that face
        and the mean face scaled by 1.01. ``direction`` (K,): that change of ``u``; ``shift`` (3,):
        the translation (mm) it leaves: ``mean + B^T direction ~ 1.01 mean - 0.01 centroid - shift``.
    """
    B = np.asarray(model.identity_basis)
    K, N = B.shape[0], B.shape[1]
    m = (model.mean - model.mean.mean(0)).ravel()
    A = np.concatenate([B.reshape(K, -1).T, np.tile(np.eye(3), (N, 1))], axis=1)  # (3N, K + 3)
    coef = np.linalg.lstsq(A, m, rcond=None)[0]
    res = m - A @ coef
    return {"fraction": float(1.0 - (res @ res) / (m @ m)),
            "u_per_percent": float(np.linalg.norm(coef[:K]) / 100.0),
            "residual_mm_per_percent": float(np.linalg.norm(res) / 100.0 / np.sqrt(N)),
            "direction": coef[:K] / 100.0, "shift": coef[K:] / 100.0}


def halves_agreement(model, basis, track, image_size, *, options=None) -> dict:
    """Identity error between fits of the first and the second half of a landmark track.

    Parameters
    ----------
    track : LandmarkTrack
    image_size : (2,) int
    """
    from workbench.fitting.fit import FitOptions, fit_landmarks

    options = options or FitOptions()
    T = len(track.valid)
    meshes = []
    for a, b in ((0, T // 2), (T // 2, T)):
        conf = None if track.confidence is None else track.confidence[a:b]
        perf = fit_landmarks(model, basis, track.landmarks[a:b], track.valid[a:b], image_size, options=options,
                             confidence=conf, companion=None if track.companion is None else track.companion.rows(a, b)
                             ).performance
        meshes.append(perf.identity_vertices)
    return identity_error(meshes[0], meshes[1])


def render_and_track(model, basis, *, seed: int, texture, n_frames: int = 90, yaw: float = 40.0,
                     size: tuple = (480, 480), workdir=None, detector=None, companion="default"):
    """(Synthetic, LandmarkTrack): a rendered synthetic video (:func:`make_synthetic`, head turns up to
    ``yaw`` degrees, pitch 10, roll 5) written as H.264 and tracked by ``detector`` (a name or a
    detector; default the shipped one), and by the ``companion`` detector for the identity
    (``track.companion``; "default": ``FitOptions().identity_companion``; None: none), as
    :func:`~workbench.fitting.fit_video.fit_file` tracks a video."""
    from workbench.evaluate.synth import make_synthetic, write_synthetic
    from workbench.fitting.fit import FitOptions
    from workbench.fitting.tracking import track_frames
    from workbench.fitting.fit_video import as_detector, companion_detector
    from workbench.video.io import open_frames

    companion = FitOptions().identity_companion if companion == "default" else companion

    syn = make_synthetic(model, basis, n_frames=n_frames, size=size, seed=seed, texture=str(texture),
                         pose_limits=(yaw, 10.0, 5.0))
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        video, _ = write_synthetic(syn, tmp)
        src = open_frames(video)
        first = as_detector(detector)
        track = track_frames(src.frames(0, src.frame_count), src.frame_count, first, model,
                             companion=companion_detector(companion, first)[0])
    return syn, track


def learn_landmark_offsets(model, cases, *, ridge: float = 1e-2) -> np.ndarray:
    """Where a detector puts each fixed inner landmark relative to its SFM vertex: (68, 3) mm, model frame.

    For each landmark, the offset ``d`` minimises over the frames of the given
    renders ``sum_t |pi(X_t,k + R_t d) - l_t,k|^2`` (true mesh ``X_t`` and pose
    ``R_t`` known, ``l_t,k`` the tracked landmark), linearised once at
    ``d = 0``: a 3x3 linear solve with a small ridge. Head turns make the
    depth component observable. Jaw points (sliding) and landmarks without a
    vertex get 0.

    Parameters
    ----------
    cases : list of (Synthetic, LandmarkTrack)
        From :func:`render_and_track`.
    """
    from workbench.core.camera import project, project_jacobian

    L = model.landmark_to_vertex
    ks = [k for k in range(17, 68) if L[k] >= 0]
    AtA = {k: ridge * np.eye(3) for k in ks}
    Aty = {k: np.zeros(3) for k in ks}
    for syn, track in cases:
        for t in np.flatnonzero(track.valid):
            X = syn.camera_vertices(t)[L[ks]]
            J = project_jacobian(X, syn.focal) @ syn.rotation[t]  # (k, 2, 3): pixels per model-frame mm
            r = track.landmarks[t, ks] - project(X, syn.focal, syn.principal_point)
            for j, k in enumerate(ks):
                AtA[k] += J[j].T @ J[j]
                Aty[k] += J[j].T @ r[j]
    out = np.zeros((68, 3))
    for k in ks:
        out[k] = np.linalg.solve(AtA[k], Aty[k])
    return out


def _median_p90(err: np.ndarray) -> dict:
    """``{"median", "p90"}`` of per-frame errors (T,)."""
    return {"median": float(np.median(err)), "p90": float(np.percentile(err, 90))}


def rendered_case(model, basis, *, seed: int, texture, n_frames: int = 90, yaw: float = 40.0,
                  size: tuple = (480, 480), peer=None, options=None, workdir=None, cached=None) -> dict:
    """Render, track with the shipped detector, fit, and compare with the truth.

    Parameters
    ----------
    texture : path-like
        A real face photo (its fitted isomap textures the synthetic face).
    yaw : float
        Largest absolute yaw of the head turns, degrees (pitch 10, roll 5).
    peer : EosPeer, optional
        Adds eos per frame (mean of the frames' identity errors) and eos's per-frame identities averaged.
    options : FitOptions, optional
    cached : (Synthetic, LandmarkTrack), optional
        A render already tracked (:func:`render_and_track`), to fit again with other options.

    Returns
    -------
    dict
        ``ours``, ``mean_face``, ``eos_per_frame``, ``eos_averaged``: identity errors
        (:func:`identity_error`); ``rotation_deg`` (median, p90) for ours and eos;
        ``rotation_deg_given_truth``: the same tracked landmarks fitted frame by frame with the *true*
        identity and focal length (what the landmarks allow a perfect identity fit);
        ``rotation_deg_one_sided``: ours with step 4 run forwards only, as a stream fits
        (``FitOptions.two_sided`` False);
        ``focal_error`` (relative); ``nme`` (inner, jaw) of ours against the tracked landmarks;
        ``mesh_2d``: :func:`mesh_image_error` of ours (``ours``) and of the fit given the true identity and
        focal length (``given_truth``); ``valid`` frames.
    """
    from dataclasses import replace

    from workbench.fitting.fit import (FitOptions, assemble_performance, fit_frames, fit_identity,
                                       identity_plausibility)
    from workbench.model.landmarks import JAW, normalised_error

    options = options or FitOptions()
    syn, track = (cached if cached is not None else
                  render_and_track(model, basis, seed=seed, texture=texture, n_frames=n_frames, yaw=yaw, size=size,
                                   workdir=workdir))
    truth = model.identity_mesh(syn.identity)
    valid = np.asarray(track.valid, bool)
    ident = fit_identity(model, basis, track.landmarks, valid, size, options=options, confidence=track.confidence,
                         companion=track.companion)
    frames = fit_frames(model, basis, ident, track.landmarks, valid, options=options)
    perf = assemble_performance(model, basis, ident, frames, track.landmarks, valid, options=options)
    v = perf.valid
    rotation_error = lambda R: _median_p90(rotation_angle(R[v], syn.rotation[v]))  # noqa: E731
    # Steps 1-3 replaced by the truth: the rotation error left is the tracked landmarks' own.
    given = fit_frames(model, basis, replace(ident, identity=np.asarray(syn.identity, np.float64),
                                             focal=float(syn.focal)), track.landmarks, valid, options=options)
    forwards = fit_frames(model, basis, ident, track.landmarks, valid,
                          options=replace(options, two_sided=False)) if options.two_sided else frames
    out = {
        "seed": seed, "texture": Path(texture).name, "yaw": yaw, "valid": int(v.sum()), "frames": n_frames,
        "ours": identity_error(perf.identity_vertices, truth),
        "mean_face": identity_error(model.mean, truth),
        "rotation_deg": rotation_error(perf.rotation),
        "rotation_deg_given_truth": rotation_error(given["rotation"]),
        "rotation_deg_one_sided": rotation_error(forwards["rotation"]),
        "focal_error": float(perf.focal / syn.focal - 1.0),
        "nme": {"inner": float(np.nanmean(normalised_error(perf.fitted_landmarks, perf.landmarks,
                                                           model.inner_landmarks))),
                "jaw": float(np.nanmean(normalised_error(perf.fitted_landmarks, perf.landmarks, JAW)))},
        "mesh_2d": {"ours": mesh_image_error(syn, basis, frames, perf.focal, perf.principal_point, v),
                    "given_truth": mesh_image_error(syn, basis, given, float(syn.focal), ident.principal_point, v)},
        "plausibility": identity_plausibility(model, perf.identity),
        "true_yaw_range": float(np.ptp(np.degrees(np.arcsin(np.clip(syn.rotation[:, 0, 2], -1, 1))))),
    }
    if peer is not None:
        fits = [peer.fit(track.landmarks[t], size) for t in np.flatnonzero(v)]
        errs = [identity_error(f.identity_vertices, truth) for f in fits]
        out["eos_per_frame"] = {k: float(np.mean([e[k] for e in errs])) for k in errs[0]}
        out["eos_averaged"] = identity_error(np.mean([f.identity_vertices for f in fits], axis=0), truth)
        erot = np.array([rotation_angle(f.rotation, R) for f, R in zip(fits, syn.rotation[v])])
        out["rotation_deg_eos"] = _median_p90(erot)
    return out


def learn_detector_offsets(model, basis, cases, detector: str, output) -> np.ndarray:
    """Learn a detector's landmark offsets on rendered ``cases`` ((seed, texture path) pairs) and write
    them to ``output`` (:func:`workbench.fitting.correspondences.save_landmark_offsets`)."""
    import datetime
    import platform

    from workbench import __version__
    from workbench.fitting.correspondences import save_landmark_offsets

    tracked = [render_and_track(model, basis, seed=sd, texture=tx, detector=detector, companion=None)
               for sd, tx in cases]
    offsets = learn_landmark_offsets(model, tracked)
    save_landmark_offsets(output, offsets, detector, {
        "renders": [{"seed": int(sd), "texture": Path(tx).name} for sd, tx in cases],
        "frames_each": len(tracked[0][1].valid), "yaw_deg": 40.0, "size": [480, 480],
        "model": model.name, "software": __version__, "date": datetime.date.today().isoformat(),
        "machine": platform.machine(),
        "how": "workbench bench fit --learn-offsets (workbench.evaluate.fit3d.learn_landmark_offsets)"})
    return offsets
