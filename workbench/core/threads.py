"""Native names for the workbench's own threads, so that ``top -H``, ``perf`` and ``/proc`` tell the stages apart.

Python 3.11 names a thread only inside Python; the operating system sees every thread of the process as
``python``. A stream runs five busy threads (decode, fit, render, the renderer's second raster thread,
encode) beside ffmpeg's, and a profile of which one holds a core is only readable with their names
(docs/stream.md, "What holds the rest at 720p").
"""

from __future__ import annotations

import ctypes
import sys
import threading

_PR_SET_NAME = 15  # prctl(2): the calling thread's name, at most 15 bytes
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None


def native_name(name: str) -> bytes:
    """The native name of a workbench thread called ``name``: ``workbench-`` becomes ``wb-``, 15 bytes at most.

    Examples
    --------
    >>> native_name("workbench-decode")
    b'wb-decode'
    >>> native_name("workbench-mean-isomap_0")
    b'wb-mean-isomap_'
    """
    short = "wb-" + name[len("workbench-"):] if name.startswith("workbench-") else name
    return short.encode("utf-8", "replace")[:15]


def name_this_thread(name: str | None = None) -> None:
    """Give the calling thread its native name (Linux; elsewhere nothing happens).

    Parameters
    ----------
    name : str, optional
        Default: the thread's Python name (``threading.current_thread().name``), through
        :func:`native_name`. Also usable as a ``ThreadPoolExecutor`` initializer.
    """
    if _LIBC is None:
        return
    try:
        _LIBC.prctl(_PR_SET_NAME, ctypes.c_char_p(native_name(name or threading.current_thread().name)), 0, 0, 0)
    except (OSError, AttributeError):  # no libc prctl: the name is only a convenience
        pass
