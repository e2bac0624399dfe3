"""Kept for compatibility: this module is now :mod:`workbench.fitting.tracking` (its name says what it holds)."""

import sys

from workbench.fitting import tracking as _module

sys.modules[__name__] = _module
