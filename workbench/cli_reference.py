"""The CLI reference (docs/cli.md), generated from ``workbench.cli.build_parser()`` so it cannot drift.

    python -m workbench.cli_reference -o docs/cli.md       # regenerate
    python -m workbench.cli_reference --check docs/cli.md  # exit 1 if the file is out of date

Every command and nested sub-command (``bench fit``, ``models info``, ``evaluate
content-distance``, ...) gets a section in the order the parser defines them:
its usage line, its help and description, a list of its sub-commands, and a
table of its arguments with their defaults and choices. The output does not
depend on the terminal: usage lines are formatted at a fixed width.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

#: Width of the usage lines (argparse otherwise follows $COLUMNS / the terminal).
USAGE_WIDTH = 100

REGENERATE = "python -m workbench.cli_reference -o docs/cli.md"


@dataclass
class Command:
    """One (sub-)command of the parser tree.

    Attributes
    ----------
    path : tuple of str
        Words after ``workbench`` (empty for the root).
    parser : argparse.ArgumentParser
    help : str
        The one-line help given when the command was added to its parent.
    """

    path: tuple
    parser: argparse.ArgumentParser
    help: str = ""

    @property
    def name(self) -> str:
        return " ".join((self.parser.prog.split()[0],) + self.path)

    @property
    def anchor(self) -> str:
        """The Markdown heading's anchor (GitHub's rule: lower case, spaces to dashes)."""
        return self.name.lower().replace(" ", "-")


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    """The parser's sub-command action, if it has one (argparse keeps it only in ``_actions``)."""
    return next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def commands(parser: argparse.ArgumentParser, path: tuple = (), help: str = "") -> list[Command]:
    """The parser and all its (nested) sub-commands, depth first, in definition order."""
    out = [Command(path, parser, help)]
    sub = _subparsers(parser)
    if sub is not None:
        helps = {a.dest: a.help or "" for a in sub._choices_actions}
        for name, child in sub.choices.items():
            if name in helps:  # aliases share a parser and have no help entry of their own
                out += commands(child, path + (name,), helps[name])
    return out


def usage(parser: argparse.ArgumentParser) -> str:
    """The usage line(s) at :data:`USAGE_WIDTH` columns, whatever the terminal."""
    fmt = argparse.HelpFormatter(parser.prog, width=USAGE_WIDTH)
    fmt.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups, prefix="")
    return fmt.format_help().strip()


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _help(action: argparse.Action, prog: str) -> str:
    """The action's help with argparse's ``%(default)s``-style fields filled in."""
    text = action.help or ""
    if "%" in text:
        params = {k: v for k, v in vars(action).items() if v is not argparse.SUPPRESS}
        if params.get("choices") is not None:
            params["choices"] = ", ".join(map(str, params["choices"]))
        text = text % dict(params, prog=prog)
    return text


def _flag(action: argparse.Action) -> str:
    """``-o, --output OUTPUT`` or ``input``: how the argument is written on the command line."""
    if not action.option_strings:
        return action.metavar or action.dest
    if action.nargs == 0:
        return ", ".join(action.option_strings)
    fmt = argparse.HelpFormatter("")
    return ", ".join(action.option_strings) + " " + fmt._format_args(action, action.dest.upper())


def _default(action: argparse.Action) -> str:
    """The default as a reader would type or read it; empty when there is none to speak of."""
    d = action.default
    if d is None or d is argparse.SUPPRESS or action.required or action.nargs == 0:
        return ""
    if isinstance(d, (list, tuple)):
        return "`" + " ".join(map(str, d)) + "`"
    return f"`{d}`"


def argument_rows(parser: argparse.ArgumentParser) -> list[tuple]:
    """(argument, help, default, choices) of every argument but ``--help`` and the sub-command slot."""
    rows = []
    for a in parser._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)) or a.help is argparse.SUPPRESS:
            continue
        help_text = _help(a, parser.prog)
        if a.required and a.option_strings:
            help_text = f"(required) {help_text}".strip()
        choices = ", ".join(f"`{c}`" for c in a.choices) if a.choices is not None else ""
        rows.append((f"`{_flag(a)}`", help_text, _default(a), choices))
    return rows


def section(cmd: Command) -> str:
    """The Markdown section of one sub-command (level 2 for ``workbench X``, 3 for ``workbench X Y``)."""
    lines = [f"{'#' * min(len(cmd.path) + 1, 4)} `{cmd.name}`", ""]
    if cmd.help:
        lines += [cmd.help[0].upper() + cmd.help[1:] + ("" if cmd.help.endswith(".") else "."), ""]
    if cmd.parser.description:
        lines += [" ".join(cmd.parser.description.split()), ""]
    lines += ["```", usage(cmd.parser), "```", ""]
    sub = _subparsers(cmd.parser)
    if sub is not None:
        names = ", ".join(f"[`{c.name}`](#{c.anchor})" for c in commands(cmd.parser, cmd.path)[1:]
                          if len(c.path) == len(cmd.path) + 1)
        lines += [f"Sub-commands: {names}.", ""]
    rows = argument_rows(cmd.parser)
    if rows:
        lines += ["| argument | meaning | default | choices |", "|---|---|---|---|"]
        lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
        lines.append("")
    return "\n".join(lines)


def render(parser: argparse.ArgumentParser | None = None) -> str:
    """The whole reference as Markdown (``parser`` defaults to ``workbench.cli.build_parser()``)."""
    if parser is None:
        from workbench.cli import build_parser

        parser = build_parser()
    root, *cmds = commands(parser)
    lines = [
        "# Command-line reference",
        "",
        f"<!-- Generated from workbench.cli.build_parser(); do not edit. Regenerate with: {REGENERATE} -->",
        "",
        " ".join((root.parser.description or "").replace("``", "`").split()),
        "Every command also prints its own help with `--help` (e.g. `workbench bench fit --help`).",
        "",
        "```",
        usage(root.parser),
        "```",
        "",
        "Commands, in the order `workbench --help` lists them:",
        "",
    ]
    lines += [f"{'  ' * (len(c.path) - 1)}- [`{c.name}`](#{c.anchor})" + (f": {c.help}" if c.help else "")
              for c in cmds]
    return "\n".join(lines) + "\n\n" + "\n".join(section(c) for c in cmds).rstrip() + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m workbench.cli_reference", description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group()
    g.add_argument("-o", "--output", type=Path, help="write the reference here (default: print it)")
    g.add_argument("--check", type=Path, metavar="FILE", help="exit 1 if FILE differs from the reference")
    args = p.parse_args(argv)
    text = render()
    if args.check:
        current = args.check.read_text() if args.check.is_file() else ""
        if current != text:
            print(f"{args.check} is out of date: run {REGENERATE}", file=sys.stderr)
            return 1
        return 0
    if args.output:
        from workbench.core.io import atomic_path

        with atomic_path(args.output) as tmp:
            tmp.write_text(text)
        print(f"wrote {args.output}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
