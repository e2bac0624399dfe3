"""Re-rendering into the video (paper sec. 8): round trips, an edit seen again by dlib, stability, faults."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import D18
from workbench.render.compose import RenderSettings
from workbench.render.video_render import render_video
from workbench.video.io import open_frames

N = 24  # frames rendered in these tests (the bench renders whole videos)


def _psnr(a, b, mask=None):
    d = (a.astype(float) - b.astype(float))
    d = d[mask] if mask is not None else d
    return 10 * np.log10(255.0**2 / max(float(np.mean(d**2)), 1e-12))


@pytest.fixture(scope="module")
def d18(d18_fit):
    return d18_fit[0].performance


@pytest.fixture(scope="module")
def d18_edit(d18_bench_edit):
    return d18_bench_edit[1]


def _render(tmp_path, d18, model, name, **kw):
    out = tmp_path / name
    summary = render_video(open_frames(D18), d18, out, texcoords=model.texcoords,
                           lossless=True, **kw)
    return summary, [f for _, f in open_frames(out).frames()] if out.suffix else None


def _face_masks(d18, frames, grow: int = 0):
    """Convex hull of the projected face as rendered (pose smoothed over time), grown by ``grow`` px
    (the outline blend reaches 2 px outside)."""
    import cv2

    from workbench.render.background import face_hull_mask

    p = d18.smoothed(RenderSettings().sigma_for(d18))
    k = np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)
    return [cv2.dilate(face_hull_mask(p.project(p.camera_vertices(t)), (480, 480)).astype(np.uint8), k)
            .astype(bool) for t in frames]


@pytest.mark.parametrize("mode, bar", [("direct", 40.0), ("isomap", 30.0)])
def test_round_trip_without_edit(tmp_path, d18, model, mode, bar):
    import colour

    summary, frames = _render(tmp_path, d18, model, f"rt_{mode}.mp4", settings=RenderSettings(mode=mode),
                              background="none", frames=(100, 100 + N))
    src = open_frames(D18)
    originals = [src.read(100 + k) for k in range(N)]
    masks = _face_masks(d18, range(100, 100 + N))
    psnr = np.mean([_psnr(a, b, m) for a, b, m in zip(frames, originals, masks)])
    grown = _face_masks(d18, range(100, 100 + N), grow=RenderSettings().band_px + 1)
    outside = all(np.array_equal(a[~m], b[~m]) for a, b, m in zip(frames, originals, grown))
    lab = [colour.XYZ_to_Lab(colour.sRGB_to_XYZ(x[..., ::-1] / 255.0)) for x in (frames[0], originals[0])]
    de = colour.delta_E(lab[0][masks[0]], lab[1][masks[0]], method="CIE 2000").mean()
    print(f"{mode}: face PSNR {psnr:.1f} dB, mean CIEDE2000 {de:.3f}, outside bit-exact {outside}")
    assert summary.frames == N and summary.edited == N
    assert psnr >= bar and outside
    if mode == "direct":
        assert de <= 1.0


def test_edit_moves_the_image_where_it_was_drawn(tmp_path, d18, model, d18_edit):
    """Frame t0 rendered with the edit: the image content at each edited landmark moved by the edit.

    Measured two ways. Dense optical flow (OpenCV DIS) from the original to the rendered frame, read at
    the detected landmarks (end points of the lips, the brow, the jaw, the chin: points whose drawn
    displacement has no sliding along the contour), must agree with the drawn displacement within 2 px.
    dlib, re-run on the rendered frame (same detector box), must see the raised brow within 2.5 px. Of
    the widened mouth it reports only a third or less (its shape prior): at least as much as on a control
    warp that is exact at the landmarks, which is asserted instead.
    """
    import cv2

    from workbench.fitting.fit_video import default_detector

    summary, frames = _render(tmp_path, d18, model, "edit.mp4", edit=d18_edit, background="warp",
                              frames=(40, 41))
    original = cv2.cvtColor(open_frames(D18).read(40), cv2.COLOR_BGR2GRAY)
    rendered = cv2.cvtColor(frames[0], cv2.COLOR_BGR2GRAY)
    flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(original, rendered, None)
    L = d18_edit.landmarks
    want = d18_edit.edited_landmarks - L
    for name, idx in (("lip corners", [48, 54]), ("brow", list(range(17, 22))), ("jaw", [2, 3, 4, 12, 13, 14]),
                      ("chin", [8])):
        got = np.array([flow[int(round(L[k, 1])), int(round(L[k, 0]))] for k in idx])
        err = np.linalg.norm(got - want[idx], axis=1).mean()
        print(f"t0 {name}: optical-flow displacement {err:.2f} px from the drawn "
              f"{np.linalg.norm(want[idx], axis=1).mean():.1f} px")
        assert np.linalg.norm(want[idx], axis=1).mean() > 4.0 and err < 2.0
    det = default_detector()
    box = det.detect(original)[0]
    before, after = det.landmarks(original, box), det.landmarks(rendered, box)
    brow = np.r_[17:22]
    err_brow = np.linalg.norm((after - before)[brow] - want[brow], axis=1).mean()
    width = lambda P: np.linalg.norm(P[54] - P[48])  # noqa: E731
    # Control: a thin-plate-spline warp that is exact at the landmarks (0.3 px, optical flow) shows dlib
    # what a perfect 2D edit looks like; it sees the same fraction of the widening there.
    from workbench.plugins import load

    exact = load("workbench.warpers_2d", "2d-tps").warp(open_frames(D18).read(40), L, d18_edit.edited_landmarks)
    control = det.landmarks(cv2.cvtColor(exact, cv2.COLOR_BGR2GRAY), box)
    ours, ctl = width(after) - width(before), width(control) - width(before)
    print(f"t0 dlib re-detection: brow {err_brow:.2f} px off; mouth wider by {ours:.1f} px "
          f"(drawn {width(d18_edit.edited_landmarks) - width(L):.1f} px; on the exact TPS warp dlib sees {ctl:.1f} px)")
    assert err_brow < 2.5
    # dlib sees at least what it sees on the exact warp (its shape prior caps both), and no more than drawn.
    # (With the landmarks of the earlier tracker: 5.0 against 4.0 px; with the re-anchoring one: 6.0 against 3.0.)
    assert ctl - 1.5 < ours <= width(d18_edit.edited_landmarks) - width(L)


def test_invalid_frames_pass_through_and_mismatch_is_refused(tmp_path, d18, model):
    from workbench.core.errors import InputFileError

    perf = d18
    valid = perf.valid.copy()
    perf.valid[105] = False
    try:
        summary, frames = _render(tmp_path, perf, model, "pt.mp4", background="none", frames=(100, 110))
    finally:
        perf.valid[:] = valid
    assert 5 in [t - 100 for t in summary.passed_through] or 105 in summary.passed_through
    assert np.array_equal(frames[5], open_frames(D18).read(105))
    # A video of another size is refused before anything is written.
    other = tmp_path / "small.avi"
    import cv2

    w = cv2.VideoWriter(str(other), cv2.VideoWriter_fourcc(*"MJPG"), 30, (320, 240))
    for _ in range(3):
        w.write(np.zeros((240, 320, 3), np.uint8))
    w.release()
    out = tmp_path / "x.mp4"
    with pytest.raises(InputFileError, match="320x240"):
        render_video(open_frames(other), perf, out, texcoords=model.texcoords)
    assert not out.exists()


def test_interrupted_render_leaves_nothing(tmp_path, d18, model):
    out = tmp_path / "int.mp4"
    count = {"n": 0}

    def stop():
        count["n"] += 1
        if count["n"] == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render_video(open_frames(D18), d18, out, texcoords=model.texcoords,
                     frames=(0, 20), progress=stop)
    assert not out.exists() and not list(tmp_path.glob(".int*"))


def test_edit_follows_into_other_frames(tmp_path, d18, model, d18_edit):
    """Frame 140 (mouth wide open, far from t0 = 40): the image moves as the edited mesh projects there."""
    import cv2

    summary, frames = _render(tmp_path, d18, model, "edit140.mp4", edit=d18_edit, background="warp",
                              frames=(140, 141))
    original = cv2.cvtColor(open_frames(D18).read(140), cv2.COLOR_BGR2GRAY)
    flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(
        original, cv2.cvtColor(frames[0], cv2.COLOR_BGR2GRAY), None)
    lv = d18.landmark_vertices[140]
    X = d18.camera_vertices(140)
    Xh = d18.camera_vertices(140, d18_edit.edited_identity_vertices)
    idx = np.array([48, 54, 17, 18, 19, 20, 21, 8])
    want = d18.project(Xh[lv[idx]]) - d18.project(X[lv[idx]])
    L = d18.landmarks[140]
    got = np.array([flow[int(round(L[k, 1])), int(round(L[k, 0]))] for k in idx])
    err = np.linalg.norm(got - want, axis=1).mean()
    print(f"frame 140: optical-flow displacement {err:.2f} px from the projected edit "
          f"({np.linalg.norm(want, axis=1).mean():.1f} px)")
    assert np.linalg.norm(want, axis=1).mean() > 4.0 and err < 3.0


def test_background_moves_with_the_outline_and_the_open_mouth(tmp_path, d18, model, d18_edit):
    """Frame 140 (mouth wide open), the bench edit (wider jaw, bigger mouth): the frame is one continuous
    warp across the face's outline and across the open mouth's (the mesh has a hole there, through which
    the frame's mouth interior shows). Before the background took its handles from these outlines the
    flow jumped by 0.83 px (mean; 3.05 px 95th percentile) across the outline and 4.4 px across the mouth."""
    from workbench.evaluate.stream_quality import seam_jumps
    from workbench.render.raster import rasterize

    _, frames = _render(tmp_path, d18, model, "seam.mp4", edit=d18_edit, background="warp", frames=(140, 141))
    p = d18.smoothed(RenderSettings().sigma_for(d18))
    Xh = p.camera_vertices(140, d18_edit.edited_identity_vertices)
    r = rasterize(p.project(Xh), Xh[:, 2], p.triangles, 480, 480, bbox="mesh", cull_backfaces=True)
    mask = np.zeros((480, 480), bool)
    mask[r.slices] = r.mask
    jumps = sorted(seam_jumps(open_frames(D18).read(140), frames[0], mask), key=len)
    mouth, outline = jumps[0], jumps[-1]
    print(f"frame 140: flow jump across the outline {outline.mean():.2f} px (95th percentile "
          f"{np.percentile(outline, 95):.2f}), across the open mouth {mouth.mean():.2f} px")
    assert len(jumps) == 2
    assert outline.mean() < 0.7 and np.percentile(outline, 95) < 2.5
    assert mouth.mean() < 1.5


def test_still_head_render_is_stable(tmp_path, model):
    """A still synthetic head with sensor noise: rendering the edit adds at most 1 dB of frame-to-frame change."""
    from workbench.evaluate.bench_transfer import demo_edit
    from workbench.evaluate.synth import make_synthetic
    from workbench.fitting.fit_video import fit_file
    from workbench.model.expressions import expression_basis
    from workbench.render.background import face_hull_mask
    from workbench.transfer.identity_edit import transfer_edit
    from workbench.video.encode import VideoEncoder

    syn = make_synthetic(model, expression_basis(model), n_frames=16, still_frames=16, size=(320, 320), seed=2)
    rng = np.random.default_rng(0)
    video = tmp_path / "still.mp4"
    with VideoEncoder(video, 30, (320, 320), lossless=True) as enc:
        for frame in syn.frames:
            enc.write(np.clip(frame + rng.normal(0, 2.0, frame.shape), 0, 255).astype(np.uint8))
    perf = fit_file(video, model=model)[0].performance
    assert perf.valid.all()
    sk = demo_edit(perf, 8)
    edit = transfer_edit(perf, 8, sk.landmarks, sk.edited_landmarks, sk.edited, model.boundary_loop)
    out = tmp_path / "still_edit.mp4"
    render_video(open_frames(video), perf, out, texcoords=model.texcoords,
                 edit=edit, lossless=True)
    mask = face_hull_mask(perf.project(perf.camera_vertices(8, edit.edited_identity_vertices)), (320, 320))
    inp = [f for _, f in open_frames(video).frames()]
    ren = [f for _, f in open_frames(out).frames()]
    p_in = np.mean([_psnr(a, b, mask) for a, b in zip(inp[1:], inp[:-1])])
    p_out = np.mean([_psnr(a, b, mask) for a, b in zip(ren[1:], ren[:-1])])
    print(f"frame-to-frame PSNR of the face region: input {p_in:.2f} dB, rendered edit {p_out:.2f} dB")
    assert p_out >= p_in - 1.0


def test_photo_is_rendered_to_an_image(tmp_path, model):
    import cv2

    from conftest import IMAGE_0010
    from workbench.core.errors import InputFileError
    from workbench.evaluate.bench_transfer import demo_edit
    from workbench.fitting.fit_video import fit_file
    from workbench.transfer.identity_edit import transfer_edit

    perf = fit_file(IMAGE_0010, model=model)[0].performance
    sk = demo_edit(perf, 0)
    edit = transfer_edit(perf, 0, sk.landmarks, sk.edited_landmarks, sk.edited, model.boundary_loop)
    out = tmp_path / "photo_edited.png"
    summary = render_video(open_frames(IMAGE_0010), perf, out, texcoords=model.texcoords,
                           edit=edit)
    img, orig = cv2.imread(str(out)), cv2.imread(str(IMAGE_0010))
    assert summary.edited == 1 and img.shape == orig.shape
    changed = np.abs(img.astype(int) - orig).sum(2) > 20
    assert 0.002 < changed.mean() < 0.2  # the face changed, the rest of the photo mostly not
    with pytest.raises(InputFileError, match="image file"):
        render_video(open_frames(IMAGE_0010), perf, tmp_path / "x.mp4", texcoords=model.texcoords,
                     edit=edit)


@pytest.mark.parametrize("method", ["2d-mls", "2d-tps"])
def test_2d_warper_plugins_render_the_edit(tmp_path, d18, model, d18_edit, method):
    """`render --method NAME` takes any installed 2D warper: the lip corners move by the edit (optical flow)."""
    import cv2

    _, frames = _render(tmp_path, d18, model, f"{method}.mp4", edit=d18_edit, method=method, frames=(40, 41))
    original = cv2.cvtColor(open_frames(D18).read(40), cv2.COLOR_BGR2GRAY)
    flow = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(
        original, cv2.cvtColor(frames[0], cv2.COLOR_BGR2GRAY), None)
    L, want = d18_edit.landmarks, d18_edit.edited_landmarks - d18_edit.landmarks
    got = np.array([flow[int(round(L[k, 1])), int(round(L[k, 0]))] for k in (48, 54)])
    err = np.linalg.norm(got - want[[48, 54]], axis=1).mean()
    print(f"{method}: lip corners {err:.2f} px from the drawn {np.linalg.norm(want[[48, 54]], axis=1).mean():.1f} px")
    assert err < 3.0  # a baseline: MLS on 68 landmarks misses the corners by about 2 px


def test_unknown_render_method_names_the_installed_ones(tmp_path, d18, model, d18_edit):
    from workbench.core.errors import WorkbenchError

    with pytest.raises(WorkbenchError, match="2d-mls"):
        _render(tmp_path, d18, model, "x.mp4", edit=d18_edit, method="2d-nope", frames=(40, 41))
    assert not (tmp_path / "x.mp4").exists()


def test_the_renderer_smooths_a_one_sided_fit_and_leaves_a_two_sided_one(d18):
    """A two-pass fit is zero-lag already (docs/fitting.md, "Two passes"): the renderer smooths it no
    further, while a forward-only fit (a stream's, ``workbench fit --one-sided``) gets 1.5 frames, and a
    setting given by the user wins either way."""
    import dataclasses

    from workbench.render.compose import ONE_SIDED_SIGMA

    one = dataclasses.replace(d18, meta=dict(d18.meta, two_sided=False))
    old = dataclasses.replace(d18, meta={k: v for k, v in d18.meta.items() if k != "two_sided"})
    assert d18.meta["two_sided"] and RenderSettings().sigma_for(d18) == 0.0
    assert RenderSettings().sigma_for(one) == RenderSettings().sigma_for(old) == ONE_SIDED_SIGMA == 1.5
    assert RenderSettings(stabilise_sigma=0.75).sigma_for(d18) == RenderSettings(stabilise_sigma=0.75).sigma_for(one) == 0.75
    assert d18.smoothed(RenderSettings().sigma_for(d18)) is d18
