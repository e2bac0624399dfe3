"""CLI commands of the evaluation package: ``synth`` and ``bench``."""

from __future__ import annotations


def _bench_fit(args) -> int:
    from workbench.evaluate.bench_fit import run

    return run(args)


def _bench_sketch(args) -> int:
    from workbench.evaluate.bench_sketch import run

    return run(args)


def _bench_transfer(args) -> int:
    from workbench.evaluate.bench_transfer import run

    return run(args)


def _bench_render(args) -> int:
    from workbench.evaluate.bench_render import run

    return run(args)


def _bench_contours(args) -> int:
    from workbench.evaluate.bench_contours import run

    return run(args)


def _bench_track(args) -> int:
    from workbench.evaluate.bench_track import run

    return run(args)


def _bench_batch(args) -> int:
    from workbench.evaluate.bench_batch import run

    return run(args)


def _bench_runtime(args) -> int:
    from workbench.evaluate.bench_runtime import run

    return run(args)


def add_commands(sub) -> None:
    """Register ``synth`` and ``bench`` on the ``workbench`` sub-parser ``sub``."""
    from workbench.evaluate import synth
    from workbench.evaluate.content import add_evaluate_command

    synth.add_synth_command(sub)
    add_evaluate_command(sub)
    b = sub.add_parser("bench", help="benchmarks that print tables (slow; not tests)")
    bsub = b.add_subparsers(dest="bench_command", required=True)
    f = bsub.add_parser("fit", help="fitting accuracy and speed against eos-py and the paper")
    f.add_argument("--no-eos", action="store_true", help="leave the eos-py peer out")
    f.add_argument("--frames", type=int, default=120, help="frames per resolution in the speed table")
    f.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="synthetic sequences")
    f.add_argument("--no-3d", action="store_true", help="skip the 3D tables (rendered videos, real clips)")
    f.add_argument("--sweep", action="store_true", help="also sweep the identity prior and learnt landmark offsets "
                                                        "(docs/fitting.md, 'The fit in 3D'; about 5 minutes)")
    f.add_argument("--temporal-sweep", action="store_true",
                   help="also sweep the temporal prior's share of the last frame's motion on 15 tuning renders "
                        "(docs/fitting.md, 'The temporal prior'; about 5 minutes)")
    f.add_argument("--learn-offsets", metavar="JSON",
                   help="only learn the detector's landmark offsets on the tuning renders and write them "
                        "(the file a detector plugin ships as data/landmark_offsets_NAME.json)")
    f.add_argument("--detector", default="dlib", help="the detector for --learn-offsets (default dlib)")
    f.set_defaults(func=_bench_fit, io=((), ("learn_offsets",)))
    s = bsub.add_parser("sketch", help="stroke benchmark: HMM against the two baselines")
    s.add_argument("--every", type=int, default=12, help="use every N-th frame of d18 and d13")
    s.add_argument("--sketches", type=int, default=10, help="sketches per frame and set")
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=_bench_sketch)
    t = bsub.add_parser("transfer", help="transfer methods (dt, biharmonic, arap): residuals, smoothness, times")
    t.add_argument("--repeats", type=int, default=50, help="solves timed per method")
    t.set_defaults(func=_bench_transfer)
    r = bsub.add_parser("render", help="re-rendering: round-trip quality, speed, content distance against the 2D baseline")
    r.add_argument("-o", "--output", default="out/bench_render", help="folder for the rendered videos and curves")
    r.add_argument("--no-content", action="store_true", help="skip the content-distance part (the slowest)")
    r.set_defaults(func=_bench_render, io=((), ("output",)))
    c = bsub.add_parser("contours", help="contour extraction time per view, refinement solve time")
    c.add_argument("--size", type=int, default=800)
    c.add_argument("--repeats", type=int, default=5)
    c.set_defaults(func=_bench_contours)
    tr = bsub.add_parser("track", help="landmark tracking against fresh per-frame detection, confidence, "
                                       "detectors on ground truth, contact sheets")
    tr.add_argument("-o", "--output", default="out/bench_track", help="folder for track.json and the pictures")
    tr.add_argument("--detectors", nargs="+", help="detector plugins (default: every installed one)")
    tr.add_argument("--every", type=int, default=1, help="fresh detection on every N-th frame (default 1)")
    tr.add_argument("--threshold", type=float, default=0.3, help="confidence below which a frame is flagged")
    tr.add_argument("--repeats", type=int, default=3, help="timed trackings per clip and detector (the fastest counts)")
    tr.set_defaults(func=_bench_track, io=((), ("output",)))
    bb = bsub.add_parser("batch", help="batches on Dask (1 and 2 workers) against the serial loop, and one long "
                                       "video in chunks (docs/batch.md)")
    bb.add_argument("--clips", type=int, default=8, help="short clips (default 8)")
    bb.add_argument("--clip-frames", type=int, default=60, help="frames per clip (default 60)")
    bb.add_argument("--long-frames", type=int, default=10000, help="frames of the long video (default 10000)")
    bb.add_argument("--chunk-frames", type=int, default=1000, help="chunk length for the long video (default 1000)")
    bb.add_argument("--parts", nargs="+", choices=("clips", "long", "memory"),
                    help="run only these parts (default all)")
    bb.add_argument("--memory-frames", type=int, nargs="+", default=[2000, 8000],
                    help="lengths of the long video for the memory part (default 2000 8000)")
    bb.set_defaults(func=_bench_batch)
    rt = bsub.add_parser("runtime", help="the paper's runtime table (Table 2): per-step ms and FPS at 360p-1080p, "
                                         "streaming pipeline, floors and peers")
    rt.add_argument("-o", "--output", default="out/bench_runtime", help="folder for runtime.json, runtime.png, clips")
    rt.add_argument("--json", help="write the table here (default OUTPUT/runtime.json)")
    rt.add_argument("--frames", type=int, default=90, help="frames per video and resolution (default 90)")
    rt.add_argument("--repeats", type=int, default=3, help="runs of each measurement (default 3)")
    rt.add_argument("--heights", type=int, nargs="+", default=[360, 480, 720, 1080])
    rt.add_argument("--videos", nargs="+", default=["liveportrait_d13.mp4", "liveportrait_d18.mp4"],
                    help="videos in ../shared/data/videos")
    rt.add_argument("--no-eos", action="store_true", help="leave the eos-py peer out")
    rt.add_argument("--long-minutes", type=float, default=0,
                    help="also stream this many minutes of 1080p (d13 looped) and report resident memory")
    rt.add_argument("--realtime", action="store_true",
                    help="also play the first video's clips as a 30 fps camera at each height, without and with "
                         "the background: dropped frames and capture-to-output latency")
    rt.add_argument("--live-frames", type=int, default=600, help="frames of each --realtime run (default 600)")
    rt.add_argument("--quality", action="store_true",
                    help="also the stream's quality as shipped on d18 and d13 at 1080p: round trip, flow jump, "
                         "flicker, content distance, NME")
    rt.add_argument("--before", metavar="REV",
                    help="also run the end-to-end stream of git revision REV of this checkout (from a temporary "
                         "worktree) and ours in interleaved rounds, and print their rates and ratio")
    from workbench.stream.options import encoder_options

    encoder_options(rt, "the streams")
    rt.add_argument("--memory-only", action="store_true",
                    help="only the long stream (--long-minutes, default 10): OUTPUT/memory.json")
    rt.set_defaults(func=_bench_runtime, io=((), ("output", "json")))
