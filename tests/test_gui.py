"""The workbench window, with real widgets under Xvfb (pytest-xvfb starts it; pytest-qt drives it).

The shared d18 fit (conftest's ``d18_fit``) is saved beside a link to the
video, so the window finds a prepared Performance; the mean isomap the edited
frame needs is computed once for the module. Screenshots go to
``out/test_gui/`` for a person to look at.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyvistaqt")
pytest.importorskip("pytestqt")

from qtpy.QtCore import QPoint, Qt  # noqa: E402
from qtpy.QtTest import QTest  # noqa: E402

from workbench.core.paths import demo_strokes  # noqa: E402

from conftest import D18, DATA  # noqa: E402

SHOTS = Path("out") / "test_gui"
T0 = 40  # the demo strokes' frame


@pytest.fixture(scope="module")
def d18_dir(d18_fit, tmp_path_factory):
    """A folder with the d18 video (a link) and its Performance beside it, as a user would have it."""
    d = tmp_path_factory.mktemp("gui_d18")
    video = d / D18.name
    video.symlink_to(D18.resolve())
    d18_fit[0].performance.save(d / (D18.stem + ".perf.npz"))
    SHOTS.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="module")
def mean_iso(d18_dir, model):
    """The mean isomap of d18 (what the window computes after the first apply), made once."""
    from workbench.fitting.performance import load_performance
    from workbench.gui.project import compute_mean_isomap

    perf = load_performance(d18_dir / (D18.stem + ".perf.npz"))
    return compute_mean_isomap(D18, perf.smoothed(1.5), model.texcoords, 256)


def make_window(qtbot, path=None, mean_iso=None):
    from workbench.gui.app import MainWindow

    w = MainWindow()
    qtbot.addWidget(w)
    w.resize(1500, 820)
    w.show()
    qtbot.waitExposed(w)
    if path is not None:
        assert w.open_path(path), w.last_error
        if mean_iso is not None and w.session.mean_isomap is None:
            w.session.mean_isomap = mean_iso
        w.wait_idle()
        w.refresh_now()
    return w


def drag(widget, points) -> None:
    """Press, move through and release the left button at widget points (real mouse events)."""
    pts = [QPoint(int(round(x)), int(round(y))) for x, y in points]
    QTest.mousePress(widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, pts[0])
    for p in pts[1:]:
        QTest.mouseMove(widget, p)
    QTest.mouseRelease(widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, pts[-1])


def draw_image_stroke(window, points) -> None:
    """Draw a stroke given in frame pixels on the frame view, densely sampled like a hand would."""
    fv = window.frame_view
    p = np.asarray(points, float)
    fine = np.concatenate([np.linspace(a, b, 6, endpoint=False) for a, b in zip(p[:-1], p[1:])] + [p[-1:]])
    drag(fv, fv.to_widget(fine))


def demo_stroke(k: int) -> np.ndarray:
    return np.asarray(json.loads(demo_strokes().read_text())["strokes"][k]["points"], float)


def grab(widget, name: str):
    img = widget.grab().toImage()
    img.save(str(SHOTS / name))
    return img


def rgb(img, x, y) -> np.ndarray:
    return np.array(img.pixelColor(int(x), int(y)).getRgb()[:3])


def test_open_stroke_apply_scrub_save_reopen(qtbot, d18_dir, mean_iso, tmp_path):
    w = make_window(qtbot, d18_dir / D18.name, mean_iso)
    s = w.session
    assert s.performance_path == d18_dir / (D18.stem + ".perf.npz")  # found beside the video, no fit
    assert w.slider.maximum() == 215
    qtbot.mouseClick(w.btn_frontal, Qt.MouseButton.LeftButton)
    w.refresh_now()
    from workbench.gui.project import most_frontal_frame

    assert s.frame == most_frontal_frame(s.perf)
    w.set_frame(T0)
    w.refresh_now()

    # A stroke over the right brow, raised (the demo's stroke 2), drawn with the mouse.
    draw_image_stroke(w, demo_stroke(2))
    w.refresh_now()
    assert [g for g, _ in s.stroke_labels()] == ["right_eyebrow"]
    pts, group, tip = w.frame_view.strokes[0]
    assert s.groups.names[group] == "right_eyebrow" and "right_eyebrow" in tip
    np.testing.assert_allclose(pts[0], demo_stroke(2)[0], atol=1.0)  # widget -> image mapping
    # A scribble on the cheek is rejected, drawn dashed, and says why on hover.
    draw_image_stroke(w, [[150, 300], [160, 310], [150, 320], [160, 330]])
    w.refresh_now()
    group, reason = s.stroke_labels()[1]
    assert group is None and "3 sigma" in reason
    mid = w.frame_view.to_widget([155, 315])
    assert "rejected" in w.frame_view.tooltip_at(*mid)

    # Apply: the transfer runs in a worker, the middle view's points move.
    before = w.mesh_view.displayed_points()
    qtbot.mouseClick(w.btn_apply, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: s.edit is not None, timeout=20000)
    w.wait_idle()
    w.refresh_now()
    after = w.mesh_view.displayed_points()
    moved = np.linalg.norm(after - before, axis=1)
    assert moved.max() > 2.0  # mm: the brow went up
    np.testing.assert_allclose(after, s.perf.vertices(T0, s.edit.edited_identity_vertices), atol=1e-4)
    assert w.frame_rendered  # the frame view shows the edit rendered into the frame

    # Scrub to another frame: the frame view renders the edit there, the mesh follows the expression.
    w.slider.setValue(140)
    w.refresh_now()
    assert s.frame == 140 and w.frame_rendered and "frame 140" in w.lbl_frame.text()
    np.testing.assert_allclose(w.mesh_view.displayed_points(),
                               s.perf.vertices(140, s.edit.edited_identity_vertices), atol=1e-4)

    # Screenshots of the three views, checked by pixels.
    w.chk_wireframe.setChecked(False)
    w.chk_landmarks.setChecked(False)  # the pixels of the frame itself
    w.cmb_mesh.setCurrentText("both")
    w.set_frame(T0)
    w.wait_idle()
    w.refresh_now()
    w.mesh_view.plotter._render()
    frame_img = grab(w.frame_view, "frame_view.png")
    nose = w.frame_view.to_widget(s.perf.landmarks[T0, 30])
    original = w.composer.frame(T0)[int(round(s.perf.landmarks[T0, 30, 1])),
                                     int(round(s.perf.landmarks[T0, 30, 0]))][::-1]
    assert np.abs(rgb(frame_img, *nose) - original.astype(int)).max() < 40  # the face, at its place
    r, g, b = rgb(frame_img, *nose)
    assert r > b + 20  # skin, not the grey wall
    mesh_img = grab(w.mesh_view, "mesh_view.png")
    cx, cy = mesh_img.width() // 2, mesh_img.height() // 2
    centre = np.array([rgb(mesh_img, cx + dx, cy + dy) for dx in (-20, 0, 20) for dy in (-20, 0, 20)])
    assert np.all(np.abs(centre - 255).max(axis=1) > 30)  # mesh colours, not the white background
    contour_img = grab(w.contour_view, "contour_view.png")
    arr = np.array([[rgb(contour_img, x, y) for x in range(0, contour_img.width(), 2)]
                    for y in range(0, contour_img.height(), 2)])
    dark = (arr.max(axis=2) < 90).sum()
    red = ((arr[..., 0] > 180) & (arr[..., 1] < 90) & (arr[..., 2] < 90)).sum()
    assert dark > 200 and red > 50  # silhouette / occluding lines, and the red feature lines
    w.save_screenshot(SHOTS / "window.png")

    # Save, close, reopen: the same state.
    state = dict(frame=s.frame, strokes=[st.points.copy() for st in s.sketch.strokes], labels=s.stroke_labels(),
                 identity=s.edit.edited_identity_vertices.copy(), params=s.params,
                 points=w.mesh_view.displayed_points(),
                 camera=w.mesh_view.camera_pose(), mode=w.cmb_mesh.currentText())
    w.param_widgets["sigma"].setValue(0.12)  # a changed parameter must come back too
    state["params"] = s.params
    project = w.save_project_to(tmp_path / "d18.wbproj")
    assert project.is_file() and (tmp_path / "d18.edit.npz").is_file() and (tmp_path / "d18.isomap.npz").is_file()
    doc = json.loads(project.read_text())
    assert doc["format"] == "workbench.gui_project" and doc["version"] == 1 and doc["applied"] is False
    w.close()

    w2 = make_window(qtbot, project)
    s2 = w2.session
    assert s2.frame == state["frame"] and s2.params == state["params"]
    assert len(s2.sketch.strokes) == 2
    for a, b in zip(s2.sketch.strokes, state["strokes"]):
        np.testing.assert_allclose(a.points, b)
    assert s2.stroke_labels()[0] == state["labels"][0]
    np.testing.assert_allclose(s2.edit.edited_identity_vertices, state["identity"])
    assert s2.mean_isomap is not None  # the side file, not recomputed
    assert not s2.is_applied and w2.btn_apply.isEnabled()  # sigma changed after the apply: apply again
    assert w2.cmb_mesh.currentText() == state["mode"] and not w2.chk_wireframe.isChecked()
    np.testing.assert_allclose(w2.mesh_view.displayed_points(), state["points"], atol=1e-5)
    np.testing.assert_allclose(w2.mesh_view.camera_pose()["position"], state["camera"]["position"], atol=1e-6)
    assert w2.frame_rendered


def test_undo_redo_strokes_and_apply(qtbot, d18_dir, mean_iso):
    w = make_window(qtbot, d18_dir / D18.name, mean_iso)
    s = w.session
    w.set_frame(T0)
    w.refresh_now()
    for k in (0, 1):  # the demo's bigger mouth: upper and lower outer lip
        draw_image_stroke(w, demo_stroke(k))
    assert [g for g, _ in s.stroke_labels()] == ["upper_outer_lip", "lower_outer_lip"]
    neutral = w.mesh_view.displayed_points()
    w.apply()
    qtbot.waitUntil(lambda: s.edit is not None, timeout=20000)
    w.wait_idle()
    w.refresh_now()
    edited = w.mesh_view.displayed_points()
    assert np.abs(edited - neutral).max() > 1.0
    w.undo()  # the apply
    w.refresh_now()
    assert s.edit is None and len(s.sketch.strokes) == 2
    np.testing.assert_allclose(w.mesh_view.displayed_points(), neutral, atol=1e-6)
    w.undo()  # the second stroke
    assert [g for g, _ in s.stroke_labels()] == ["upper_outer_lip"]
    w.redo()
    w.redo()
    w.refresh_now()
    assert s.edit is not None and len(s.sketch.strokes) == 2
    np.testing.assert_allclose(w.mesh_view.displayed_points(), edited, atol=1e-6)
    assert not w.btn_redo.isEnabled()


def test_refine_in_contour_view(qtbot, d18_dir, mean_iso):
    """Erase by brushing over the silhouette, redraw it further out, apply: the identity changes there."""
    w = make_window(qtbot, d18_dir / D18.name, mean_iso)
    s = w.session
    assert w.load_strokes(demo_strokes())
    w.apply()
    qtbot.waitUntil(lambda: s.edit is not None, timeout=20000)
    qtbot.mouseClick(w.tool_erase, Qt.MouseButton.LeftButton)  # turns the expression off (neutral identity)
    assert not w.chk_expr.isChecked()
    w.wait_idle()
    w.refresh_now()
    w.wait_idle()
    assert w._contour_source == ("edited", False)
    cv = w.contour_view
    sil = max((ln for ln in cv.lines if ln.kind == "silhouette"), key=len)
    # the silhouette's right-hand side, around mid height
    pts = sil.points2d
    ymid = np.median(pts[:, 1])
    side = pts[(pts[:, 0] > np.median(pts[:, 0])) & (np.abs(pts[:, 1] - ymid) < 0.12 * cv.height())]
    side = side[np.argsort(side[:, 1])]
    drag(cv, side[::2])
    assert cv.selected is not None and len(cv.selected) >= 5
    assert w.tool_redraw.isChecked()  # the window moves on to redrawing
    drag(cv, (cv.selected + [6.0, 0.0])[::2])  # the same line, 6 px further out
    assert w.btn_refine.isEnabled()
    before = s.edit.edited_identity_vertices.copy()
    qtbot.mouseClick(w.btn_refine, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: len(s.edit.meta.get("refinements", [])) == 1, timeout=30000)
    moved = np.linalg.norm(s.edit.edited_identity_vertices - before, axis=1)
    assert moved.max() > 0.5
    w.undo()
    np.testing.assert_allclose(s.edit.edited_identity_vertices, before)


def test_errors_are_shown_and_the_window_keeps_working(qtbot, d18_dir, tmp_path):
    w = make_window(qtbot)
    bad = tmp_path / "not_a_video.mp4"
    bad.write_bytes(b"this is not a video")
    assert not w.open_path(bad)
    assert "not_a_video.mp4" in w.last_error and w._error_box is not None and w._error_box.isVisible()
    assert w.session is None
    w._error_box.close()
    assert w.open_path(d18_dir / D18.name)  # still works
    strokes = tmp_path / "bad_strokes.json"
    strokes.write_text('{"version": 1, "frame": 40}')
    assert not w.load_strokes(strokes)
    assert "bad_strokes.json" in w.last_error and "image_size" in w.last_error
    w.apply()  # nothing drawn: a dialog, not a crash
    assert "draw strokes" in w.last_error
    future = tmp_path / "future.wbproj"
    future.write_text(json.dumps({"format": "workbench.gui_project", "version": 2, "video": "v.mp4",
                                  "performance": "p.npz"}))
    assert not w.open_path(future)
    assert "future.wbproj" in w.last_error and "version 2" in w.last_error
    # A fit that fails (no face in the video) reports the library's message; the open session stays.
    import cv2

    blank = tmp_path / "blank.avi"
    vw = cv2.VideoWriter(str(blank), cv2.VideoWriter_fourcc(*"MJPG"), 10, (96, 96))
    for _ in range(6):
        vw.write(np.full((96, 96, 3), 128, np.uint8))
    vw.release()
    w.start_fit(video=blank)
    qtbot.waitUntil(lambda: not w.jobs.busy, timeout=30000)
    assert "blank.avi" in w.last_error and "no face" in w.last_error
    assert w.session is not None and w.session.video.name == D18.name


def test_fit_and_render_in_workers_with_cancel(qtbot, tmp_path):
    """A 24-frame clip with no Performance: opening fits it (progress, cancel, fit), then render it."""
    import cv2

    from workbench.video.io import open_frames

    src = open_frames(D18)
    clip = tmp_path / "clip.avi"
    vw = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), src.fps, (src.width, src.height))
    for _, f in src.frames(30, 54):
        vw.write(f)
    vw.release()
    w = make_window(qtbot)
    w.open_path(clip)
    qtbot.waitUntil(lambda: w.jobs.running("fit") is not None, timeout=30000)  # after the face search
    assert w.btn_cancel.isVisible()
    qtbot.mouseClick(w.btn_cancel, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not w.jobs.busy, timeout=30000)
    assert w.session is None and "cancelled" in w.statusBar().currentMessage()
    assert not (tmp_path / "clip.perf.npz").exists()
    w.open_path(clip)
    qtbot.waitUntil(lambda: w.jobs.running("fit") is not None, timeout=30000)
    seen = []
    w.jobs.running("fit").progress.connect(lambda d, t, txt: seen.append((d, t)))
    qtbot.waitUntil(lambda: w.session is not None, timeout=60000)
    assert (tmp_path / "clip.perf.npz").is_file() and w.session.perf.n_frames == 24
    assert seen and seen[-1][0] == seen[-1][1]  # the progress bar reached the end
    out = tmp_path / "clip_edited.mp4"
    w.start_render(out)
    assert w.btn_cancel.isVisible()
    qtbot.waitUntil(lambda: not w.jobs.busy, timeout=60000)
    assert out.is_file() and w.session.rendered == out and w.btn_result.isEnabled()
    assert open_frames(out).frame_count == 24


def test_teaching_views(qtbot, d18_dir, mean_iso):
    from workbench.gui.teaching import hmm_tables

    w = make_window(qtbot, d18_dir / D18.name, mean_iso)
    s = w.session
    assert w.load_strokes(demo_strokes())
    tab = hmm_tables(s)
    assert tab["P"].shape == (6, 13)
    path = [None if j < 0 else s.groups.names[j] for j in tab["path"]]
    assert path == [g for g, _ in s.stroke_labels()]
    assert np.all(tab["P"][np.arange(5), tab["path"][:5]] > 0) and tab["P"][5].max() == 0  # the scribble
    t = w._teaching()
    t.show_hmm().grab().save(str(SHOTS / "teaching_hmm.png"))
    t.show_expressions().grab().save(str(SHOTS / "teaching_expressions.png"))
    pic = t.isomap_picture()
    assert pic.shape == (256, 3 * 256 + 8, 3) and pic[:, :256].max() > 100
    t.show_isomaps().grab().save(str(SHOTS / "teaching_isomaps.png"))
    w.act_residuals.setChecked(True)
    assert w.frame_view.show_residuals and w.frame_view.residual is not None
    w.act_tracks.setChecked(True)
    qtbot.waitUntil(lambda: not w.jobs.busy, timeout=30000)
    assert len(w.frame_view.tracks) > 5
    grab(w.frame_view, "teaching_tracks.png")


def test_screenshot_command(d18_dir, tmp_path, qapp):
    """``workbench gui --screenshot`` opens, renders the three views, saves the window and exits."""
    from workbench.cli import main

    out = tmp_path / "shot.png"
    assert main(["gui", "--screenshot", str(out), "--size", "1200x700", str(d18_dir / D18.name)]) == 0
    from qtpy.QtGui import QImage

    img = QImage(str(out))
    assert (img.width(), img.height()) == (1200, 700)


def test_keyboard_controls(qtbot, d18_dir):
    from workbench.gui.project import most_frontal_frame

    w = make_window(qtbot, d18_dir / D18.name)
    s = w.session
    w.set_frame(100)
    with qtbot.waitActive(w):  # shortcuts go to the active window
        w.activateWindow()
    w.frame_view.setFocus()
    for key, check in ((Qt.Key.Key_Right, lambda: s.frame == 101), (Qt.Key.Key_Left, lambda: s.frame == 100),
                       (Qt.Key.Key_F, lambda: s.frame == most_frontal_frame(s.perf)),
                       (Qt.Key.Key_3, lambda: w.cmb_mesh.currentText() == "both"),
                       (Qt.Key.Key_L, lambda: not w.chk_landmarks.isChecked()),
                       (Qt.Key.Key_X, lambda: not w.chk_expr.isChecked()),
                       (Qt.Key.Key_D, lambda: w.frame_view.show_residuals),
                       (Qt.Key.Key_Space, lambda: w._play_timer.isActive())):
        QTest.keyClick(w.frame_view, key)
        assert check(), key
    start = s.frame
    qtbot.waitUntil(lambda: s.frame >= start + 3, timeout=5000)  # playing
    QTest.keyClick(w.frame_view, Qt.Key.Key_Space)
    assert not w._play_timer.isActive() and w.btn_play.text() == "Play"


def test_confidence_strip_shows_untrusted_frames_and_moves_there(qtbot, d18_fit, tmp_path):
    """A Performance with low-confidence frames 60-79: the strip is orange there, green elsewhere."""
    import copy

    from workbench.gui.project import most_frontal_frame

    perf = copy.copy(d18_fit[0].performance)
    perf.confidence = perf.confidence.copy()
    low = np.r_[60:80]
    perf.confidence[low] = 0.1
    best = most_frontal_frame(d18_fit[0].performance)
    perf.confidence[best] = 0.05  # the frame "Most frontal" would pick is not trusted now
    d = tmp_path / "strip"
    d.mkdir()
    (d / D18.name).symlink_to(D18.resolve())
    perf.save(d / (D18.stem + ".perf.npz"))
    w = make_window(qtbot, d / D18.name)
    strip = w.confidence_strip
    img = grab(strip, "confidence_strip.png")
    W, y = img.width(), img.height() // 2
    x_of = lambda t: (t + 0.5) / perf.n_frames * W  # noqa: E731
    for t in (65, 72):
        r, g, b = rgb(img, x_of(t), y)
        assert r > 200 and 100 < g < 160 and b < 60, (t, r, g, b)  # orange
    for t in (20, 150, 200):
        r, g, b = rgb(img, x_of(t), y)
        assert g > 100 and r < 80 and b < 100, (t, r, g, b)  # green
    # A click on the strip moves the timeline there; the label says why the frame is not edited.
    QTest.mouseClick(strip, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                     QPoint(int(x_of(70)), y))
    qtbot.waitUntil(lambda: w.session.frame == 70, timeout=3000)
    w.refresh_now()
    assert "landmark confidence 0.10 is below 0.30" in w.lbl_frame.text()
    w.goto_frontal()
    assert w.session.frame != best and w.session.perf.trusted[w.session.frame]


def test_the_window_refuses_to_write_over_its_inputs(qtbot, d18_dir):
    """Saving the project or rendering onto the video or the Performance is refused; nothing is touched."""
    w = make_window(qtbot, d18_dir / D18.name)
    s = w.session
    before = s.performance_path.read_bytes()
    assert w.save_project_to(s.performance_path) is None
    assert "same file as the input" in w.last_error and str(s.performance_path) in w.last_error
    w.start_render(d18_dir / D18.name)
    assert w.jobs.running("render") is None and "same file as the input" in w.last_error
    assert s.performance_path.read_bytes() == before
    # The project itself may be saved again in place.
    proj = w.save_project_to(d18_dir / "p.wbproj")
    assert proj is not None and w.save_project_to(proj) == proj


def test_several_faces_are_offered_and_the_clicked_one_is_fitted(qtbot, tmp_path):
    """bald_guys.jpg has 12 faces that dlib finds: the window shows them numbered as ``fit --face N``
    and fits the one clicked (a real mouse click on the dialog's picture)."""
    from workbench.gui.faces import OTHER

    image = tmp_path / "bald_guys.jpg"
    image.symlink_to((DATA / "faces" / "dlib_examples" / "bald_guys.jpg").resolve())
    w = make_window(qtbot)
    assert w.open_path(image)
    qtbot.waitUntil(lambda: w._face_picker is not None and w._face_picker.isVisible(), timeout=60000)
    canvas = w._face_picker.canvas
    assert len(canvas.boxes) == 12 and np.all(np.diff(canvas.boxes[:, 0] + canvas.boxes[:, 2]) >= 0)
    r = canvas.box_rect(2)
    picture = canvas.grab().toImage()
    assert np.abs(rgb(picture, r.left(), r.center().y()) - np.array(OTHER.getRgb()[:3])).max() < 40
    QTest.mouseClick(canvas, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                     QPoint(int(r.center().x()), int(r.center().y())))
    qtbot.waitUntil(lambda: w.session is not None, timeout=120000)
    perf = w.session.perf
    assert perf.meta["faces_found"] == 12 and perf.meta["face"] == 3 and perf.meta["face_choice"] == "3"
    x0, y0, x1, y1 = canvas.boxes[2]
    nose = perf.landmarks[0, 30]
    assert x0 < nose[0] < x1 and y0 < nose[1] < y1
    assert "face #3 from the left of 12" in w.statusBar().currentMessage()


def test_the_window_refuses_a_performance_of_other_footage(qtbot, d18_fit, other_footage, tmp_path):
    """A project whose video was replaced by other footage (same name, size and frame count) is refused
    with the footage check that render applies; ``gui --force`` opens it with a warning."""
    import shutil

    video = tmp_path / D18.name
    shutil.copyfile(D18, video)
    d18_fit[0].performance.save(tmp_path / (D18.stem + ".perf.npz"))
    w = make_window(qtbot, video)
    project = w.save_project_to(tmp_path / "p.wbproj")
    assert project is not None
    shutil.copyfile(other_footage, video)  # the user replaced the video under the same name
    w2 = make_window(qtbot)
    assert not w2.open_path(project)
    assert "is not the footage the Performance was fitted on" in w2.last_error and D18.name in w2.last_error
    assert w2.session is None
    w2._error_box.close()
    w2.force = True
    assert w2.open_path(project), w2.last_error


def test_a_pip_installed_matcher_appears_in_the_window_and_maps_the_strokes(qtbot, d18_dir, third_party,
                                                                           monkeypatch):
    """The matcher and method menus are the plugin registry's: docs/plugins.md's package, installed with pip
    (into a folder on the path), is offered, and choosing it maps the strokes with it."""
    monkeypatch.syspath_prepend(str(third_party))
    w = make_window(qtbot, d18_dir / D18.name)
    combo = w.param_widgets["matcher"]
    assert [combo.itemText(i) for i in range(combo.count())] == ["hmm", "geometry", "learned", "nearest"]
    method = w.param_widgets["method"]
    assert [method.itemText(i) for i in range(method.count())] == ["dt", "biharmonic", "arap"]
    w.set_frame(T0)
    w.refresh_now()
    draw_image_stroke(w, demo_stroke(0))
    combo.setCurrentText("nearest")
    w.wait_idle()
    assert w.session.params.matcher == "nearest" and w.session.mapping.matcher == "nearest"
    assert [g for g, _ in w.session.stroke_labels()] == ["upper_outer_lip"]
