"""What every example shares: its command line, the d18 fit, the demo sketch as an identity edit.

Not an example itself (the leading underscore keeps ``tests/test_examples.py``
from running it). Every example takes

``--out DIR``
    where its pictures and videos go (default ``out/examples/<name>``);
``--small``
    a quick run on frames 0-59 of d18 (a few seconds), as the tests do;
``--performance FILE``
    (examples that need a fit of d18) reuse a Performance file from
    ``workbench fit`` instead of fitting again; with ``--small`` it must
    cover frames 0-59.

and prints ``wrote PATH`` for each file it writes. An example's docstring shows its usage
line, e.g. ``python examples/isomaps.py [--out DIR] [--small] [--performance FILE]``;
``tests/test_examples.py`` passes its shared fit to the examples whose usage line offers
``[--performance FILE]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

#: Frames of d18 a ``--small`` run uses: short, and frame 40 (the demo sketch's) is in it.
SMALL_FRAMES = (0, 60)

#: The frame the demo sketch (``workbench/sketch/data/demo_strokes_d18.json``) was drawn on.
SKETCH_FRAME = 40


def example_args(name: str, doc: str, *, performance: bool = True, options=None) -> argparse.Namespace:
    """Parse the example's command line; ``args.out`` is a created :class:`pathlib.Path`.

    Parameters
    ----------
    name : str
        The example's name: its default output folder is ``out/examples/<name>``.
    doc : str
        The example's docstring (the ``--help`` text).
    performance : bool
        Offer ``--performance FILE`` (examples that use a fit of d18).
    options : callable, optional
        Called with the :class:`argparse.ArgumentParser` to add the example's own options.
    """
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("out/examples") / name, help="output folder")
    p.add_argument("--small", action="store_true", help=f"quick run on d18 frames {SMALL_FRAMES[0]}-"
                                                        f"{SMALL_FRAMES[1] - 1}")
    if performance:
        p.add_argument("--performance", type=Path, help="reuse this fit of d18 (from `workbench fit`)")
    if options is not None:
        options(p)
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def wrote(path) -> None:
    """Announce an output file (the tests check every announced file)."""
    print(f"wrote {path}")


def d18_performance(args, model=None):
    """The fit of d18: ``--performance`` if given, else fitted now (frames 0-59 with ``--small``).

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`example_args`.
    model : FaceModel, optional

    Returns
    -------
    workbench.fitting.performance.Performance
    """
    from workbench.core.paths import demo_video
    from workbench.fitting import fit_file, load_performance

    if getattr(args, "performance", None):
        return load_performance(args.performance)
    result, _ = fit_file(demo_video(), model=model, frames=SMALL_FRAMES if args.small else None)
    return result.performance


def demo_identity_edit(perf, model):
    """The demo sketch mapped on frame 40 and transferred to the identity (what ``sketch_edit.py`` shows).

    Returns
    -------
    sketch_edit : workbench.sketch.sketch_edit.SketchEdit
    identity_edit : workbench.transfer.identity_edit.IdentityEdit
    """
    from workbench.core.paths import demo_strokes
    import workbench as wb

    sketch = wb.map_strokes(perf, demo_strokes(), SKETCH_FRAME)
    return sketch, wb.edit_identity(perf, sketch, model=model)
