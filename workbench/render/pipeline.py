"""Kept for compatibility: this module is now :mod:`workbench.render.video_render` (its name says what it holds)."""

import sys

from workbench.render import video_render as _module

sys.modules[__name__] = _module
