"""Kept for compatibility: this module is now :mod:`workbench.render.render_video` (its name says what it holds)."""

import sys

from workbench.render import render_video as _module

sys.modules[__name__] = _module
