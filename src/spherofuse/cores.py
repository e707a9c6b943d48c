"""How many cores this process may use (shared by the verbs that spread work over threads or processes)."""

from __future__ import annotations

import os


def usable_cores() -> int:
    """The CPUs this process may run on: its affinity mask where the system has one (Linux: ``taskset``, a
    batch scheduler's or a container's CPU set), else ``os.cpu_count()``; at least 1.

    ``os.cpu_count()`` alone counts every CPU of the machine, so a job given one core of a cluster node would
    start a thread or a worker per core of the node."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity on this system (macOS, Windows)
        return max(1, os.cpu_count() or 1)


__all__ = ["usable_cores"]
