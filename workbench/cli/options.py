"""Arguments shared by the commands: progress bars, plugin choices read from the registry, views and faces."""

from __future__ import annotations
import argparse
import sys



def _progress(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="frame", dynamic_ncols=True, file=sys.stderr,
                disable=None if total > 1 else True)


def _view(text: str) -> dict:
    """``yaw=30,pitch=-10[,ortho]`` -> {"yaw": 30.0, "pitch": -10.0, "orthographic": bool}."""
    view = {"yaw": 0.0, "pitch": 0.0, "orthographic": False}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, _, value = part.partition("=")
        if key in ("yaw", "pitch"):
            try:
                view[key] = float(value)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{key} must be a number of degrees, got {value!r}") from None
        elif key in ("ortho", "orthographic"):
            view["orthographic"] = True
        else:
            raise argparse.ArgumentTypeError(f"unknown view setting {key!r} (use yaw=, pitch=, ortho)")
    return view


def _face(text: str):
    """``--face``: "largest", "center" or a positive whole number."""
    if text in ("largest", "center"):
        return text
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: give largest, center or a face number from 1 (left to right)")
    return n


def plugin_option(parser, flag: str, group: str, default: str | None, help: str, *, extra: tuple = ()) -> None:
    """``flag NAME``: one of the installed plugins of ``group`` (read from the registry, so a third party's
    appears), after the built-in choices ``extra``."""
    from workbench.plugins import names

    choices = list(extra) + names(group)
    parser.add_argument(flag, choices=choices, default=default, metavar="{" + ",".join(choices) + "}", help=help)


def detector_option(parser) -> None:
    """``--detector NAME``: one of the installed landmark-detector plugins."""
    from workbench.fitting.fit_video import DEFAULT_DETECTOR

    plugin_option(parser, "--detector", "workbench.landmark_detectors", None,
                  f"landmark-detector plugin (default {DEFAULT_DETECTOR}; mediapipe needs "
                  f"`workbench models fetch mediapipe` once)")

