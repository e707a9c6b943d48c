"""A stop request that survives being raised in the wrong place.

The command line turns SIGINT and SIGTERM into :class:`KeyboardInterrupt`.  Raised while a C extension runs
Python code it cannot pass an exception out of (h5py's object deallocation, for one), the exception is
printed as "Exception ignored" and lost, and the work would go on.  The handler therefore also records the
request here, and long loops (a run's frames) call :func:`check` at safe points.
"""

from __future__ import annotations

_requested: list[int] = []


def request(signum: int) -> None:
    """Record that signal ``signum`` asked the work to stop."""
    _requested.append(signum)


def requested() -> bool:
    return bool(_requested)


def exit_status() -> int:
    """The shell's status for the stop: 128 + the signal (130 for Ctrl-C or none recorded, 143 for SIGTERM)."""
    return 128 + (_requested[-1] if _requested else 2)


def clear() -> None:
    _requested.clear()


def check() -> None:
    """Raise :class:`KeyboardInterrupt` if a stop was requested (call between units of work)."""
    if _requested:
        raise KeyboardInterrupt
