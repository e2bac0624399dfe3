"""``workbench fit`` and ``workbench show``: fit a video, and draw the fit on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.cli.options import _face, _progress, detector_option
from workbench.core.errors import WorkbenchError
from workbench.core.io import frame_range


#: Inner-landmark NME above which ``workbench fit`` says that the identity prior held the face back.
PULLED_BACK_NME = 0.03


def cmd_fit(args) -> int:
    from workbench.fitting.fit import FitOptions
    from workbench.fitting.fit_video import fit_file, summary
    from workbench.video.io import open_frames

    from workbench.core.io import check_frame_range

    src = open_frames(args.input)
    start, stop = check_frame_range(args.input, args.frames, src.frame_count)
    n = stop - start
    bar = _progress(n, "tracking" if not args.landmarks else "reading")
    fit_bar = None

    def on_fit(k):
        nonlocal fit_bar
        if fit_bar is None:
            bar.close()
            fit_bar = _progress(n, "fitting")
        fit_bar.n = k
        fit_bar.refresh() if k == n or k % 10 == 0 else None

    options = FitOptions(focal=args.focal or None, two_sided=not args.one_sided,
                         identity_companion=None if args.one_detector else FitOptions().identity_companion)
    result, track = fit_file(args.input, basis=args.basis, options=options, frames=args.frames,
                             detector=args.detector, face=args.face, on_frame=bar.update, on_fit=on_fit,
                             landmarks=args.landmarks, exif=not args.no_exif)
    (fit_bar or bar).close()
    perf = result.performance
    perf.save(args.output)
    s = summary(perf, result.timings)
    print(f"wrote {args.output}")
    if args.landmarks:
        print(f"landmarks from {args.landmarks} ({track.detector_name} track), with the correspondences of "
              f"{perf.meta['correspondences_of']}")
    cut = perf.meta.get("cut_short")
    if cut:
        print(f"the video is cut short: frames {cut['undecodable_from']}-{cut['declared_stop'] - 1} cannot be "
              f"decoded (it declares {src.frame_count}); fitted frames {start}-{cut['undecodable_from'] - 1}")
    print(f"frames fitted: {s['fitted']}/{s['frames']}   without a face: {s['without_face']}")
    if track.faces_found and track.faces_found > 1:
        how = {"largest": "the largest, ", "center": "the one nearest the centre, "}.get(args.face, "")
        print(f"{track.faces_found} faces found, fitted {how}#{track.face_rank} from the left "
              f"(--face largest|center|N chooses)")
    for k, why in sorted(track.reasons.items())[:10]:
        print(f"  frame {k}: {why}")
    print(f"mean reprojection error (inner landmarks): {s['reprojection_px']:.2f} px = "
          f"{s['reprojection_nme']:.4f} of the outer-eye-corner distance")
    print(f"focal length: {s['focal_px']:.1f} px ({_focal_words(perf.meta)})   identity fit: {s['identity_s']:.2f} s")
    far = s["identity_norm"] > s["identity_bound"] or s["identity_max_sigma"] > 3.0
    print(f"identity: |u| {s['identity_norm']:.1f} standard deviations (typical {s['identity_bound'] / 1.5:.1f}, "
          f"bound {s['identity_bound']:.1f}); largest vertex deviation {s['identity_max_sigma']:.1f} sd"
          + ("  -- outside the model's plausible range: the 3D face is not to be trusted (docs/fitting.md)"
             if far else ""))
    used, missing = perf.meta.get("identity_detectors") or [], perf.meta.get("identity_companion_missing")
    print(f"  fitted to the points of {' and '.join(used) or 'one detector'}"
          + (f" (the second detector is not used: {missing})" if missing else ""))
    factor = perf.meta.get("identity_prior_factor", 1.0)
    if factor > 1.0:
        print(f"  the landmarks bent the face outside the model at the shipped identity prior, so it was fitted "
              f"again with the prior x{factor:g} (docs/fitting.md, 'Plausible on any clip')")
    if s["reprojection_nme"] > PULLED_BACK_NME:
        print(f"  the prior held the face back: the fitted landmarks stay {s['reprojection_nme']:.3f} of the eye "
              f"distance from the detected ones (0.013-0.018 on the shared clips); the detector's points may "
              f"be off, or the face is unlike the model's (docs/fitting.md)")
    print(confidence_report(perf, track))
    second = f" (+ {s['companion_ms_per_frame']:.2f} ms the second detector)" if s["companion_ms_per_frame"] else ""
    print(f"time per frame: tracking {s['tracking_ms_per_frame']:.2f} ms{second} + fitting "
          f"{s['fit_ms_per_frame']:.2f} ms")
    return 0


def _focal_words(meta: dict) -> str:
    """Where ``workbench fit``'s focal length came from, in words."""
    said = meta.get("exif_focal")
    how = {"given": "given by --focal", "exif": f"from the photo's EXIF: {said['note'] if said else ''}",
           "fitted": "fitted"}.get(meta.get("focal_from"), "fitted")
    if meta.get("focal_from") == "fitted" and said:
        how += f"; the EXIF's focal length is not used: {said['note']}"
    return how


def confidence_report(perf, track) -> str:
    """Lines that ``workbench fit`` prints about landmark confidence: a histogram and the untrusted frames."""
    conf = perf.confidence[perf.valid]
    edges = np.array([0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0000001])
    counts, _ = np.histogram(conf, edges)
    bars = "  ".join(f"{a:.1f}-{min(b, 1):.1f}: {n}" for a, b, n in zip(edges[:-1], edges[1:], counts))
    low = np.flatnonzero(perf.valid & ~perf.trusted)
    lines = [f"landmark confidence ({track.detector_name}; {track.n_reanchors} re-anchors, "
             f"{track.n_detections} detections): median {np.median(conf) if conf.size else float('nan'):.2f}",
             f"  {bars}",
             f"  {low.size} frames below {perf.confidence_threshold:.2f} will pass through render and stream "
             f"unedited" + (f": {_runs(low)}" if low.size else "")]
    return "\n".join(lines)


def _runs(frames) -> str:
    """'3-5, 9, 12-20' for sorted frame indices (at most 12 runs shown)."""
    runs, start = [], None
    for k, t in enumerate(frames):
        if start is None:
            start = t
        if k + 1 == len(frames) or frames[k + 1] != t + 1:
            runs.append(f"{start}" if start == t else f"{start}-{t}")
            start = None
    return ", ".join(runs[:12]) + (f", ... ({len(runs)} runs)" if len(runs) > 12 else "")


def cmd_show(args) -> int:
    from workbench.fitting.performance import load_performance
    from workbench.video.io import VideoWriter, open_frames
    from workbench.viz.overlay import draw_overlay

    from workbench.fitting.performance import check_match

    perf = load_performance(args.performance)
    video = args.video or perf.meta.get("video")
    src = open_frames(video)
    first = check_match(src, perf, force=args.force)
    out = Path(args.output)
    identity = basis = None
    if args.edit and Path(args.edit).suffix.lower() == ".npz":
        from workbench.core.io import file_checksum
        from workbench.transfer.identity_edit import load_identity_edit

        from workbench.model.sfm import load_model

        ie = load_identity_edit(args.edit, performance_checksum=file_checksum(args.performance), model=load_model())
        identity, basis = ie.edited_identity_vertices, ie.edited_expression_basis
    if args.frame is not None or out.suffix.lower() in (".png", ".jpg"):
        import cv2

        from workbench.core.io import atomic_path

        if args.edit and identity is None:
            from workbench.core.io import file_checksum
            from workbench.sketch.sketch_edit import load_sketch_edit
            from workbench.viz.sketch_view import draw_sketch

            edit = load_sketch_edit(args.edit, performance_checksum=file_checksum(args.performance))
            t = edit.frame if args.frame is None else args.frame
            img = draw_sketch(src.read(first + t), edit)
        else:
            t = args.frame or 0
            img = draw_overlay(src.read(first + t), perf, t, identity_vertices=identity, expression_basis=basis)
        with atomic_path(out) as tmp:
            if not cv2.imwrite(str(tmp), img):
                raise WorkbenchError(f"{out}: cannot write an image of this type")
        print(f"wrote {out} (frame {t})")
        return 0
    from workbench.core.io import check_frame_range

    start, stop = check_frame_range(args.performance, args.frames, perf.n_frames)
    bar = _progress(stop - start, "drawing")
    with VideoWriter(out, src.fps, (src.width, src.height)) as w:
        for i, frame in src.frames(first + start, first + stop):
            w.write(draw_overlay(frame, perf, i - first, identity_vertices=identity, expression_basis=basis))
            bar.update()
    bar.close()
    print(f"wrote {out} ({stop - start} frames)")
    return 0


def add_commands(sub) -> None:
    """Register ``fit`` and ``show`` on the ``workbench`` sub-parser ``sub``."""
    f = sub.add_parser("fit", help="fit the face model to every frame of a video (or one image)")
    f.add_argument("input", help="video or image file")
    f.add_argument("-o", "--output", required=True, help="Performance file to write (.npz)")
    f.add_argument("--basis", default="extended", choices=("extended", "sfm"), help="expression basis")
    f.add_argument("--focal", type=float, help="known focal length in pixels (default: a photo's EXIF where it "
                                              "can be trusted, else estimated)")
    f.add_argument("--one-detector", action="store_true",
                   help="fit the identity to the tracking detector's points alone, not to their mean with "
                        "the other detector's (MediaPipe's; dlib's with --detector mediapipe): a closer 2D fit "
                        "and a steadier outline when streaming with the edit, a less accurate 3D face and focal "
                        "length (docs/fitting.md, 'Two detectors for the identity')")
    f.add_argument("--no-exif", action="store_true", help="estimate the focal length even where a photo's EXIF "
                                                          "gives it")
    f.add_argument("--one-sided", action="store_true",
                   help="fit the frames forwards only, as a live stream does (default: forwards and then backwards, "
                        "the mean of the two: a head pose closer to the truth and smoother; docs/fitting.md, "
                        "'Two passes')")
    f.add_argument("--frames", type=frame_range, help="frame range A:B (frames A to B-1), A: or :B")
    detector_option(f)
    f.add_argument("--face", type=_face, default="largest",
                   help="with several faces: largest (default), center, or N (the N-th from the left, from 1)")
    f.add_argument("--landmarks", help="fit this 68-point track of another tracker instead of tracking: an "
                                       "OpenFace 2.0 CSV, a .npy (frames, 68, 2) or a folder of iBUG .pts files "
                                       "(docs/formats.md); --detector then names whose correspondences to use")
    f.set_defaults(func=cmd_fit, io=(("input", "landmarks"), ("output",)))

    s = sub.add_parser("show", help="draw landmarks and the fitted mesh on the video (PNG or MP4)")
    s.add_argument("performance", help="Performance file (.npz)")
    s.add_argument("-o", "--output", required=True, help=".png for one frame, .mp4/.avi for a range")
    s.add_argument("--video", help="video file (default: the one named in the Performance file)")
    s.add_argument("--frame", type=int, help="one frame (PNG output)")
    s.add_argument("--frames", type=frame_range, help="frame range A:B, A: or :B (video output)")
    s.add_argument("--force", action="store_true",
                   help="draw even if the video is not the footage the Performance was fitted on (a warning)")
    s.add_argument("--edit", help="a sketch-edit file (.json): draw the strokes and the landmark edit; "
                                  "an identity-edit file (.npz): draw the edited mesh")
    s.set_defaults(func=cmd_show, io=(("performance", "video", "edit"), ("output",)))
