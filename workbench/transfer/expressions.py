"""Kept for compatibility: this module is now :mod:`workbench.transfer.expression_transfer` (its name says what it holds)."""

import sys

from workbench.transfer import expression_transfer as _module

sys.modules[__name__] = _module
