"""Kept for compatibility: this module is now :mod:`workbench.fitting.fit_video` (its name says what it holds)."""

import sys

from workbench.fitting import fit_video as _module

sys.modules[__name__] = _module
