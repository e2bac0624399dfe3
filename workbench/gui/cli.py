"""The ``workbench gui`` command (registered by :func:`add_gui_command` in :mod:`workbench.cli`)."""

from __future__ import annotations

import os
import sys


def _size(text: str) -> tuple[int, int]:
    import argparse

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"window size must be WIDTHxHEIGHT, got {text!r}") from None
    return w, h


def _has_screen() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in ("win32", "darwin")


def _on_virtual_screen(argv: list, size: tuple[int, int]) -> int:
    """Run ``workbench gui ARGV`` in a child process on a virtual X screen (Xvfb via pyvirtualdisplay).

    A child, because Qt and VTK keep their X connection until the interpreter exits: stopping the
    screen under them in the same process ends it with an X I/O error.
    """
    import subprocess

    from workbench.core.errors import WorkbenchError

    try:
        from pyvirtualdisplay import Display
    except ImportError:
        raise WorkbenchError("no screen (DISPLAY is not set): --screenshot then needs Xvfb and pyvirtualdisplay "
                             "(pip install pyvirtualdisplay; apt-get install xvfb), or run it under xvfb-run") from None
    with Display(visible=False, size=(size[0] + 100, size[1] + 100), color_depth=24) as disp:
        env = dict(os.environ, DISPLAY=disp.new_display_var)
        return subprocess.call([sys.executable, "-m", "workbench.cli", "gui", *argv], env=env)


def cmd_gui(args) -> int:
    from workbench.core.errors import WorkbenchError

    if not _has_screen():
        if not args.screenshot:
            raise WorkbenchError("no screen (DISPLAY is not set): run the window on a desktop, or use "
                                 "--screenshot PNG to render it on a virtual screen")
        argv = ["--screenshot", args.screenshot, "--size", f"{args.size[0]}x{args.size[1]}"] + \
            (["--force"] if args.force else [])
        return _on_virtual_screen(argv + ([args.input] if args.input else []), args.size)
    try:
        from workbench.gui.app import run
    except ImportError as exc:
        raise WorkbenchError(f"the window needs the gui extra (pip install -e \".[gui]\"): {exc}") from None
    return run(args.input, screenshot=args.screenshot, size=args.size, force=args.force)


def add_gui_command(sub) -> None:
    """Add ``workbench gui`` to the CLI's sub-command parsers."""
    g = sub.add_parser("gui", help="the interactive window: video frame, 3D mesh and contour lines side by side")
    g.add_argument("input", nargs="?", help="a video (fitted on open if no Performance is found beside it) "
                                            "or a project file (.wbproj)")
    g.add_argument("--screenshot", metavar="PNG", help="render the three views, save a picture of the window, exit")
    g.add_argument("--size", type=_size, default=(1500, 820), help="window size WIDTHxHEIGHT (default 1500x820)")
    g.add_argument("--force", action="store_true",
                   help="open a Performance even if the video is not the footage it was fitted on (a warning)")
    g.set_defaults(func=cmd_gui, io=(("input",), ("screenshot",)))
