"""Kept for compatibility: this module is now :mod:`workbench.sketch.sketch_edit` (its name says what it holds)."""

import sys

from workbench.sketch import sketch_edit as _module

sys.modules[__name__] = _module
