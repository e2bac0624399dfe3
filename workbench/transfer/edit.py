"""Kept for compatibility: this module is now :mod:`workbench.transfer.identity_edit` (its name says what it holds)."""

import sys

from workbench.transfer import identity_edit as _module

sys.modules[__name__] = _module
