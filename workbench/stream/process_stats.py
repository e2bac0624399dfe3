"""Process statistics of a stream (paper sec. 9.1, streaming): resident memory, CPU seconds, step times.

Linux ``/proc`` readers (NaN or 0 elsewhere) and the bounded reservoir of per-step times that
:func:`workbench.stream.runner.run_stream` takes its medians from.
"""

from __future__ import annotations

import os
from collections import deque

import numpy as np


def _proc_status_mb(key: str) -> float:
    """One size line of ``/proc/self/status``.

    Parameters
    ----------
    key : str
        The line's name, e.g. ``"VmRSS"`` (its value is in kB).

    Returns
    -------
    float
        The size in MiB; NaN where there is no such line (not Linux).
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def rss_mb() -> float:
    """Resident set size of this process now, MiB (Linux /proc; NaN elsewhere)."""
    return _proc_status_mb("VmRSS")


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (VmHWM), MiB (``getrusage`` where /proc has none)."""
    peak = _proc_status_mb("VmHWM")
    if not np.isnan(peak):
        return peak
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_seconds(path: str) -> float:
    """CPU time of a process or thread.

    Parameters
    ----------
    path : str
        A ``/proc/PID/stat`` or ``/proc/self/task/TID/stat`` file.

    Returns
    -------
    float
        utime + stime in seconds (0 if unreadable).
    """
    try:
        with open(path) as fh:
            parts = fh.read().rsplit(")", 1)[1].split()
        return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


class _Reservoir:
    """Per-step times kept for medians: the latest ``keep`` values (bounded, whatever the stream's length).

    Parameters
    ----------
    keep : int
        Values kept; older ones fall out.

    Attributes
    ----------
    values : deque of float
        The latest times, milliseconds.
    """

    def __init__(self, keep: int = 4096):
        self.values = deque(maxlen=keep)

    def add(self, v: float) -> None:
        """Keep one time ``v`` (ms)."""
        self.values.append(v)
