"""The ``workbench`` command line. Thin: every command parses, calls the library and prints.

The commands live by what they do: :mod:`~workbench.cli.fit_commands` (fit, show),
:mod:`~workbench.cli.edit_commands` (sketch, edit, export-mesh, render, contours, refine),
:mod:`~workbench.cli.model_commands` (models, demo), :mod:`~workbench.cli.stream_command` (stream),
:mod:`~workbench.cli.batch_commands` (batch), :mod:`~workbench.cli.export_command` (export),
and the shared arguments in :mod:`~workbench.cli.options`; ``gui`` and ``bench`` register themselves
from :mod:`workbench.gui.cli` and :mod:`workbench.evaluate.commands`.
"""

from __future__ import annotations

import argparse
import sys

from workbench.cli.fit_commands import PULLED_BACK_NME, confidence_report
from workbench.video.side_by_side import side_by_side
from workbench.cli.options import detector_option, plugin_option
from workbench.core.errors import WorkbenchError

__all__ = ["main", "build_parser", "confidence_report", "side_by_side", "plugin_option", "detector_option",
           "PULLED_BACK_NME"]


def build_parser() -> argparse.ArgumentParser:
    """The ``workbench`` parser: each command module registers its own commands, in this order."""
    from workbench.cli import batch_commands, edit_commands, export_command, fit_commands, model_commands
    from workbench.cli.stream_command import add_stream_command
    from workbench.evaluate import commands as ev
    from workbench.gui.cli import add_gui_command

    p = argparse.ArgumentParser(prog="workbench", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    for register in (fit_commands.add_commands, edit_commands.add_commands, export_command.add_commands,
                     model_commands.add_commands, add_stream_command, batch_commands.add_commands, add_gui_command,
                     ev.add_commands):
        register(sub)
    return p


def _preflight(args) -> None:
    """Before a command works: its outputs are none of its inputs, and each can be written (docs/safety.md)."""
    from workbench.core.io import check_outputs

    names_in, names_out = getattr(args, "io", ((), ()))

    def paths(names):
        for n in names:
            v = getattr(args, n, None)
            yield from (v if isinstance(v, list) else [v])

    check_outputs(paths(names_out), paths(names_in))


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        _preflight(args)
        return args.func(args)
    except WorkbenchError as exc:
        print(f"workbench {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
