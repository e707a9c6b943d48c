"""Progress bars that suit where they are written: tqdm's on a terminal, sparse lines in a log.

On a terminal tqdm redraws one line ten times a second; written to a file (``make demo > log``, a cluster job's
output) every redraw is kept, and a run's log grows by hundreds of kilobytes of carriage returns. Off a
terminal the bar is therefore redrawn at most every :data:`LOG_INTERVAL` seconds.
"""

from __future__ import annotations

import sys

#: seconds between two redraws of a bar whose stream is not a terminal
LOG_INTERVAL = 30.0


def progress_bar(iterable=None, **kwargs):
    """``tqdm(iterable, **kwargs)``, redrawn at most every :data:`LOG_INTERVAL` s when its stream is not a TTY."""
    from tqdm import tqdm

    stream = kwargs.get("file") or sys.stderr
    try:
        tty = bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or unusual stream
        tty = False
    if not tty:
        kwargs.setdefault("mininterval", LOG_INTERVAL)
        kwargs.setdefault("maxinterval", 10 * LOG_INTERVAL)
    return tqdm(iterable, **kwargs)
