"""``workbench stream``: apply an identity edit to a video file or camera stream, frame by frame."""

from __future__ import annotations

from workbench.cli.options import detector_option
from workbench.stream.options import encoder_options


def cmd_stream(args) -> int:
    from workbench.stream.editor import StreamSettings, encoder_choice
    from workbench.stream.runner import stream_edit

    settings = StreamSettings(background=args.background, basis=args.basis, detector=args.detector, focal=args.focal,
                              queue_size=args.queue, report_every=args.report_every,
                              **encoder_choice(args.preset, args.crf, args.tune, args.x264_params))
    summary = stream_edit(args.edit, args.input, args.output, settings=settings, realtime=args.realtime,
                          preview=args.preview, max_frames=args.max_frames)
    if args.output:
        print(f"wrote {args.output}: {summary.frames_out} frames")
    return 0


def add_stream_command(sub) -> None:
    """Register ``stream`` on the ``workbench`` sub-parser ``sub``."""
    s = sub.add_parser("stream", help="apply an identity edit to a video or camera stream as frames arrive "
                                      "(tracking, fit, render per frame)")
    s.add_argument("--edit", required=True, help="identity-edit file (.npz) from `workbench edit`")
    s.add_argument("--input", required=True, help="a video file, or camera:N for a camera")
    s.add_argument("-o", "--output", help=".mp4/.mkv (H.264) or a folder (PNG sequence); default: no file")
    s.add_argument("--preview", action="store_true", help="show the edited frames in a window (q quits)")
    s.add_argument("--background", default="none", choices=("none", "warp"),
                   help="warp: the paper's background optimisation (slower); default none")
    s.add_argument("--realtime", action="store_true",
                   help="read a file at its frame rate like a camera (frames dropped when the pipeline is slower)")
    s.add_argument("--queue", type=int, default=4, help="frames the input and output queues hold (default 4)")
    s.add_argument("--focal", type=float, help="the camera's focal length in px (default: the longer image side)")
    s.add_argument("--basis", default="extended", choices=("extended", "sfm"),
                   help="expression basis (the one the edit's video was fitted with)")
    s.add_argument("--max-frames", type=int, help="stop after this many input frames")
    detector_option(s)
    encoder_options(s)
    s.add_argument("--report-every", type=float, default=1.0, help="seconds between progress lines (0: none)")
    s.set_defaults(func=cmd_stream, io=(("edit", "input"), ("output",)))
