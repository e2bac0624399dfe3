"""CLI commands of the evaluation package: ``synth`` and ``bench``."""

from __future__ import annotations


def add_commands(sub) -> None:
    """Register ``synth`` and ``bench`` on the ``workbench`` sub-parser ``sub``."""
