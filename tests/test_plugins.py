"""Plugin discovery through entry points, lazy import and the protocol check."""

from __future__ import annotations

from importlib.metadata import EntryPoint

import numpy as np
import pytest

from conftest import IMAGE_0010
from workbench import plugins
from workbench.core.errors import WorkbenchError
from workbench.fitting.tracking import LandmarkDetector

GROUP = "workbench.landmark_detectors"


class NotADetector:
    name = "broken"


def test_dlib_plugin_is_declared_and_loads():
    import cv2

    eps = plugins.available(GROUP)
    assert eps["dlib"].value == "workbench_plugins.dlib_landmarks:factory"
    det = plugins.load(GROUP, "dlib", LandmarkDetector)
    assert isinstance(det, LandmarkDetector) and det.name == "dlib"
    gray = cv2.cvtColor(cv2.imread(str(IMAGE_0010)), cv2.COLOR_BGR2GRAY)
    boxes = det.detect(gray)
    assert boxes.shape == (1, 4)
    pts = det.landmarks(gray, boxes[0])
    assert pts.shape == (68, 2) and np.all((pts >= 0) & (pts < gray.shape[::-1]))


def test_unknown_plugin_names_the_available_ones():
    with pytest.raises(WorkbenchError, match=r"no plugin 'nope' .*available: dlib"):
        plugins.load(GROUP, "nope")


def test_plugin_breaking_the_protocol_is_refused(monkeypatch):
    fake = EntryPoint(name="broken", value=f"{__name__}:NotADetector", group=GROUP)
    monkeypatch.setattr(plugins, "available", lambda group: {"broken": fake})
    with pytest.raises(WorkbenchError, match="does not implement LandmarkDetector"):
        plugins.load(GROUP, "broken", LandmarkDetector)



# -- face models (workbench.face_models) ------------------------------------------------------------

def sfm_first_10(directory=None):
    """A face-model plugin as a third party would write one: the SFM with its first 10 identity components."""
    import dataclasses

    from workbench.model.sfm import load_sfm

    m = load_sfm(directory)
    return dataclasses.replace(m, identity_basis=m.identity_basis[:10], eigenvalues=m.eigenvalues[:10],
                               name=m.name + "_k10")


def test_sfm_is_the_default_face_model_plugin(model):
    from workbench.model.sfm import FaceModel, load_model

    assert plugins.available("workbench.face_models")["sfm"].value == "workbench.model.sfm:factory"
    m = plugins.load("workbench.face_models", "sfm", FaceModel)
    assert (m.n_vertices, m.n_identity, m.checksum) == (3448, 63, model.checksum)
    assert load_model(name="sfm").checksum == model.checksum


def test_face_model_chosen_by_name_or_environment(monkeypatch):
    from workbench.model.sfm import FACE_MODEL_ENV, load_model

    fake = EntryPoint(name="sfm-k10", value=f"{__name__}:sfm_first_10", group="workbench.face_models")
    real = plugins.available
    monkeypatch.setattr(plugins, "available",
                        lambda group: {"sfm-k10": fake} if group == "workbench.face_models" else real(group))
    assert load_model(name="sfm-k10").n_identity == 10
    monkeypatch.setenv(FACE_MODEL_ENV, "sfm-k10")
    m = load_model()
    assert m.n_identity == 10 and m.name == "sfm_3448_k10"
    monkeypatch.setenv(FACE_MODEL_ENV, "nope")
    with pytest.raises(WorkbenchError, match=r"no plugin 'nope' in workbench.face_models \(available: sfm-k10\)"):
        load_model()


# -- the worked example plugin: the thin-plate-spline 2D warper (2d-tps) ----------------------------

def blobs(points: np.ndarray, size: int = 480, sigma: float = 2.0) -> np.ndarray:
    """(size, size, 3) uint8: a Gaussian dot of peak 255 at each point, black elsewhere."""
    yy, xx = np.mgrid[:size, :size]
    img = np.zeros((size, size))
    for x, y in points:
        img = np.maximum(img, np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * sigma**2)))
    return np.repeat(np.round(255 * img).astype(np.uint8)[..., None], 3, axis=2)


def centroids(img: np.ndarray, points: np.ndarray, radius: int = 7) -> np.ndarray:
    """Intensity-weighted centre of the image in a (2 radius + 1)^2 window around each point."""
    g = img[..., 0].astype(float)
    out = []
    for x, y in np.rint(points).astype(int):
        win = g[y - radius:y + radius + 1, x - radius:x + radius + 1]
        yy, xx = np.mgrid[y - radius:y + radius + 1, x - radius:x + radius + 1]
        out.append([(win * xx).sum() / win.sum(), (win * yy).sum() / win.sum()])
    return np.array(out)


@pytest.fixture(scope="module")
def tps():
    from workbench.render.video_render import Warper2D

    assert plugins.available("workbench.warpers_2d")["2d-tps"].value == "workbench_plugins.warp2d_tps:factory"
    w = plugins.load("workbench.warpers_2d", "2d-tps", Warper2D)
    assert w.name == "2d-tps"
    return w


def test_tps_moves_dots_onto_their_targets(tps):
    # 49 dots 32 px apart (a stand-in for landmarks); the inner 25, a "feature", made 12 % bigger
    # and raised 3 px, the outer ones held.
    rng = np.random.default_rng(3)
    g = np.arange(-3, 4) * 32.0
    src = np.stack(np.meshgrid(g + 240, g + 240), -1).reshape(-1, 2) + rng.uniform(-0.5, 0.5, (49, 2))
    inner = (np.abs(src - 240) < 80).all(1)
    dst = np.where(inner[:, None], 240 + (src - 240) * 1.12 - [0, 3], src)
    img = blobs(src, sigma=1.5)
    out = tps.warp(img, src, dst)
    err = np.linalg.norm(centroids(out, dst) - dst, axis=1)
    print(f"2d-tps: dots moved up to {np.linalg.norm(dst - src, axis=1).max():.1f} px land {err.mean():.3f} px "
          f"(max {err.max():.3f} px) from their targets")
    assert err.max() < 0.5
    assert np.linalg.norm(centroids(img, src) - src, axis=1).max() < 0.05  # the measurement itself is exact
    # Outside the fixed ring's box (grown 1.6 times around the points) the frame is untouched.
    _, _, (x0, y0, x1, y1) = tps.control_points(src, dst)
    outside = np.ones(img.shape[:2], bool)
    outside[max(int(np.floor(y0)), 0):int(np.ceil(y1)) + 1, max(int(np.floor(x0)), 0):int(np.ceil(x1)) + 1] = False
    assert outside.any() and np.array_equal(out[outside], img[outside])


def test_tps_map_is_exact_at_landmarks_moved_apart(tps, model):
    from workbench_plugins.warp2d_tps import TPSWarp2D

    # The mean face's landmarks (2.2 px/mm, frontal) with the outer lips made 30 % bigger around
    # unedited inner lips and a raised brow: nearby control points that move apart, where the spline
    # bends most. Targets on whole pixels, so the map can be read there without interpolation.
    L = model.mean[np.maximum(model.landmark_to_vertex, 0), :2] * [2.2, -2.2] + [240, 250]
    L[model.landmark_to_vertex < 0] = np.nan
    L[65:68] = np.nan  # the mouth is closed: the lower inner lip lies on the upper one
    D = L.copy()
    c = L[48:60].mean(0)
    D[48:60] = c + (L[48:60] - c) * 1.3
    D[17:22] -= [0, 8]
    D = np.rint(D)
    p, q, _ = tps.control_points(L, D)
    region = (40, 40, 440, 470)
    map_x, map_y = tps.inverse_map(p, q, region)
    ok = np.isfinite(D).all(1)
    x, y = (D[ok] - region[:2]).astype(int).T
    err = np.linalg.norm(np.stack([map_x[y, x], map_y[y, x]], 1) - L[ok], axis=1)
    exact_x, exact_y = TPSWarp2D(grid=1).inverse_map(p, q, region)  # the spline at every pixel
    off = np.hypot(map_x - exact_x, map_y - exact_y)
    print(f"2d-tps: landmarks moved up to {np.nanmax(np.linalg.norm(D - L, axis=1)):.1f} px; the map at them is "
          f"{err.max():.4f} px from their sources; grid {tps.grid} against every pixel: max {off.max():.3f} px, "
          f"99th percentile {np.percentile(off, 99):.3f} px")
    assert err.max() < 0.01
    assert off.max() < 1.0 and np.percentile(off, 99) < 0.1


def test_tps_identity_warp_leaves_the_frame_unchanged(tps):
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    L = rng.uniform(200, 400, (68, 2))
    L[60] = np.nan  # a landmark without a position is left out, not an error
    assert np.array_equal(tps.warp(frame, L, L.copy()), frame)
    assert np.array_equal(tps.warp(frame, np.full((68, 2), np.nan), L), frame)


# -- a third-party plugin package, installed with pip (the one docs/plugins.md shows) -----------------

def test_a_pip_installed_matcher_is_seen_by_the_cli_and_used_on_real_strokes(third_party, d18_fit, tmp_path):
    import json
    import os
    import subprocess

    from workbench.core.paths import demo_strokes

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(third_party), os.environ.get("PYTHONPATH", "")]))
    info = subprocess.run(["workbench", "models", "info"], env=env, capture_output=True, text=True, check=True)
    assert "nearest (nearest_matcher:factory)" in info.stdout
    perf = tmp_path / "d18.perf.npz"
    d18_fit[0].performance.save(perf)
    outs = {}
    for matcher in ("nearest", "hmm"):
        out = tmp_path / f"{matcher}.json"
        r = subprocess.run(["workbench", "sketch", str(perf), "--strokes", str(demo_strokes()), "--matcher", matcher,
                            "-o", str(out)], env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        outs[matcher] = json.loads(out.read_text())
    assert outs["nearest"]["matcher"] == "nearest"
    # The nearest-landmark rule agrees with the paper's HMM on the four strokes drawn over their groups; it
    # takes the upper-lid stroke for the brow above it and keeps the stroke the HMM rejects (the HMM's
    # emissions and transitions are what tell those apart, docs/sketch.md).
    groups = {m: [s["group"] for s in d["mapping"]] for m, d in outs.items()}
    assert groups["nearest"][:4] == groups["hmm"][:4] == ["upper_outer_lip", "lower_outer_lip", "right_eyebrow",
                                                           "left_lower_eyelid"], groups
    assert groups["hmm"][4:] == ["left_upper_eyelid", None] and groups["nearest"][4:] == ["left_eyebrow", "jaw"]
    assert len(outs["nearest"]["edited"]) > len(outs["hmm"]["edited"])  # its extra jaw match moved the jaw too
    # Without the package on the path the name is refused, listing the installed matchers.
    r = subprocess.run(["workbench", "sketch", str(perf), "--strokes", str(demo_strokes()), "--matcher", "nearest",
                        "-o", str(tmp_path / "x.json")], capture_output=True, text=True)
    assert r.returncode == 2 and "invalid choice: 'nearest'" in r.stderr and "'hmm'" in r.stderr


class _OldWarper:
    """A 2D warper written before ``anchors=``: refused at load, naming what it lacks."""

    name = "old"

    def warp(self, frame, src_landmarks, dst_landmarks):
        return frame


def test_a_plugin_with_a_wrong_signature_is_refused_at_load(monkeypatch):
    fake = EntryPoint(name="old", value=f"{__name__}:_OldWarper", group="workbench.warpers_2d")
    monkeypatch.setattr(plugins, "available", lambda group: {"old": fake})
    with pytest.raises(WorkbenchError, match=r"plugin 'old' of workbench.warpers_2d \(.*_OldWarper\) does not "
                                             r"implement Warper2D: warp\(\) needs the keyword anchors="):
        plugins.load("workbench.warpers_2d", "old")
    # Every installed first-party plugin passes the same check.
    monkeypatch.undo()
    from workbench.model.landmarks import load_groups

    args = {"workbench.sketch_matchers": {"groups": load_groups(), "sigma": 0.1}}
    for group in ("workbench.sketch_matchers", "workbench.warpers_2d", "workbench.transfer_solvers",
                  "workbench.face_models"):
        for name in plugins.names(group):
            obj = plugins.load(group, name, **args.get(group, {}))
            assert plugins.problems(obj, plugins.KINDS[group].protocol) == []
