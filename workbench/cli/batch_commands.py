"""``workbench batch fit`` and ``workbench batch edit``: many videos on Dask (docs/batch.md)."""

from __future__ import annotations

from workbench.core.errors import WorkbenchError
from workbench.core.io import frame_range


def cmd_batch(args) -> int:
    import dataclasses

    from workbench.batch import fit_jobs, load_manifest, run

    if args.batch_command == "fit":
        if bool(args.videos) == bool(args.manifest):
            raise WorkbenchError("give the videos, or --manifest FILE, not both")
        jobs = load_manifest(args.manifest, "fit") if args.manifest else fit_jobs(args.videos, frames=args.frames)
    else:
        jobs = load_manifest(args.manifest, "edit")
    extra = {k: v for k, v in (("detector", args.detector), ("chunk_frames", getattr(args, "chunk_frames", None)))
             if v}
    if extra:
        jobs = [dataclasses.replace(j, settings=dict(j.settings, **extra)) for j in jobs]
    report = run(jobs, args.output, scheduler=args.scheduler, n_workers=args.workers, memory_limit=args.memory_limit,
                 retries=args.retries)
    for r in report.rows:
        if r["status"] == "failed":
            print(f"  {r['name']}: failed: {r['reason']}")
    print(report.summary())
    print(f"report: {args.output}/batch_report.json, {args.output}/batch_report.csv")
    return 0 if report.ok else 1


def add_commands(sub) -> None:
    """Register ``batch fit`` and ``batch edit`` on the ``workbench`` sub-parser ``sub``."""
    from workbench.batch.chunks import CHUNK_FRAMES
    from workbench.cli.options import detector_option

    b = sub.add_parser("batch", help="fit or edit many videos on Dask (a local cluster, or --scheduler ADDRESS)")
    bsub = b.add_subparsers(dest="batch_command", required=True)
    f = bsub.add_parser("fit", help="one Performance per video")
    f.add_argument("videos", nargs="*", help="video files (or --manifest)")
    f.add_argument("--manifest", help="CSV or JSON manifest of fit jobs (docs/formats.md)")
    f.add_argument("--frames", type=frame_range, help="frame range A:B of every video given on the command line")
    e = bsub.add_parser("edit", help="per manifest row: fit, sketch and transfer (or an identity edit), render")
    e.add_argument("--manifest", required=True, help="CSV or JSON manifest of edit jobs (docs/formats.md)")
    for p in (f, e):
        p.add_argument("--chunk-frames", type=int, default=CHUNK_FRAMES,
                       help=f"fit (and render) a video longer than this in chunks across the workers, with one "
                            f"identity (docs/batch.md; default {CHUNK_FRAMES}, 0: never)")
        p.add_argument("-o", "--output", required=True, help="output folder (outputs, records, batch_report.*)")
        p.add_argument("--scheduler", help="address of a running Dask scheduler, tcp://HOST:PORT (default "
                                           "$DASK_SCHEDULER_ADDRESS, else a local cluster)")
        p.add_argument("--workers", type=int, help="local cluster: worker processes (default one per core)")
        p.add_argument("--memory-limit", default="auto",
                       help="local cluster: memory per worker, e.g. 4GiB (default: the machine's, shared)")
        p.add_argument("--retries", type=int, default=1, help="retries of a task that raised (default 1)")
        detector_option(p)
        p.set_defaults(func=cmd_batch, io=(("videos", "manifest"), ()))
