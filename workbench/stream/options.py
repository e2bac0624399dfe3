"""The command-line options of a stream's H.264 encoder, shared by ``workbench stream`` and
``workbench bench runtime`` (here, below both, so that the benchmark need not import the CLI)."""

from __future__ import annotations

import argparse


def _x264_params(text: str) -> str:
    """``--x264-params``: "none", or options that libx264 takes (checked by a one-frame encode)."""
    from workbench.video.encode import check_x264_params

    if text != "none":
        try:
            check_x264_params(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return text


def encoder_options(parser, what: str = "the output") -> None:
    """``--preset``, ``--crf``, ``--tune``, ``--x264-params``: libx264's settings of ``what`` (None: as
    shipped, :class:`workbench.stream.editor.StreamSettings`); :func:`workbench.stream.editor.encoder_choice`
    turns them into settings."""
    from workbench.stream.editor import StreamSettings
    from workbench.video.encode import PRESETS, TUNES

    d = StreamSettings()
    parser.add_argument("--preset", choices=PRESETS,
                        help=f"libx264 preset of {what} (default {d.preset} with --x264-params {d.x264_params}; "
                             f"a preset given alone is libx264's own; ultrafast takes 0.4x the CPU with 5 %% "
                             f"more flicker; docs/stream.md)")
    parser.add_argument("--crf", type=int, choices=range(52), metavar="0-51",
                        help=f"libx264 constant rate factor of {what}, lower is better and larger (default {d.crf})")
    parser.add_argument("--tune", choices=[t or "none" for t in TUNES],
                        help=f"libx264 tuning of {what} (default {d.tune or 'none'}; zerolatency writes each frame "
                             f"as it comes)")
    parser.add_argument("--x264-params", metavar="K=V:K=V", type=_x264_params,
                        help=f"libx264 options over the preset (default with the default preset: {d.x264_params}; "
                             f"none: no options)")
