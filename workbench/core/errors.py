"""Errors raised for bad input: each names the file and the problem."""

from __future__ import annotations

import os


class WorkbenchError(Exception):
    """Base class for user-facing errors (bad files, bad arguments)."""


class InputFileError(WorkbenchError):
    """A file given by the user cannot be used.

    Parameters
    ----------
    path : str or os.PathLike
        The offending file.
    problem : str
        What is wrong with it, in words a user understands.
    """

    def __init__(self, path: str | os.PathLike, problem: str):
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ModelFileError(InputFileError):
    """A face-model file is missing, truncated or malformed."""


class FormatVersionError(InputFileError):
    """A workbench file was written by another format version or model."""
