"""Where the shared data lives: ``../shared`` beside the checkout, found from any working directory."""

from __future__ import annotations

from pathlib import Path


def shared_dir() -> Path:
    """``../shared`` relative to the current directory if it exists, else beside this repository."""
    here = Path.cwd() / ".." / "shared"
    if here.is_dir():
        return here.resolve()
    return (Path(__file__).resolve().parents[2] / ".." / "shared").resolve()


def demo_video() -> Path:
    """The shared video the demo runs on."""
    return shared_dir() / "data" / "videos" / "liveportrait_d18.mp4"


def demo_strokes() -> Path:
    """The demo's built-in sketch on frame 40 of the demo video (bigger mouth, raised brow, ...)."""
    return Path(__file__).resolve().parents[1] / "sketch" / "data" / "demo_strokes_d18.json"
