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


def _virtual_display(size: tuple[int, int]):
    """Start a virtual X screen (Xvfb through pyvirtualdisplay) when there is no screen; None if not needed."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or sys.platform in ("win32", "darwin"):
        return None
    try:
        from pyvirtualdisplay import Display
    except ImportError:
        return None
    disp = Display(visible=False, size=(size[0] + 100, size[1] + 100), color_depth=24)
    disp.start()
    return disp


def cmd_gui(args) -> int:
    from workbench.core.errors import WorkbenchError

    display = _virtual_display(args.size) if args.screenshot else None
    try:
        try:
            from workbench.gui.app import run
        except ImportError as exc:
            raise WorkbenchError(f"the window needs the gui extra (pip install -e \".[gui]\"): {exc}") from None
        return run(args.input, screenshot=args.screenshot, size=args.size)
    finally:
        if display is not None:
            display.stop()


def add_gui_command(sub) -> None:
    """Add ``workbench gui`` to the CLI's sub-command parsers."""
    g = sub.add_parser("gui", help="the interactive window: video frame, 3D mesh and contour lines side by side")
    g.add_argument("input", nargs="?", help="a video (fitted on open if no Performance is found beside it) "
                                            "or a project file (.wbproj)")
    g.add_argument("--screenshot", metavar="PNG", help="render the three views, save a picture of the window, exit")
    g.add_argument("--size", type=_size, default=(1500, 820), help="window size WIDTHxHEIGHT (default 1500x820)")
    g.set_defaults(func=cmd_gui)
