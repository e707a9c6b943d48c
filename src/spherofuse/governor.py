"""The thread count of each step, measured as the run goes: more threads never cost (issue 15).

On a shared machine (a workstation with other jobs, a cluster node with more processes than cores) a
``parallel=True`` loop with two threads can be slower than one thread: each parallel loop waits for its slowest
thread, and a thread that shares its core with another job runs at a fraction of its speed.  Setting
``OMP_WAIT_POLICY=PASSIVE`` (``spherofuse/__init__.py``) removes the spinning but not the waiting.  Which count is
faster depends on the load, which changes during a run, so :class:`ThreadGovernor` measures it: the run steps on
its current count and now and then times a few steps on each other candidate, keeping the fastest.

Results do not depend on the count: the serial and parallel builds of every kernel give the same bits
(:mod:`spherofuse.jit`), so the governor changes the speed of a run and nothing else.
"""

from __future__ import annotations

import statistics
from collections import deque


def thread_candidates(most: int) -> list[int]:
    """The counts worth measuring for a run allowed ``most`` threads: 1, the powers of two below, and ``most``.

    >>> thread_candidates(2), thread_candidates(6)
    ([1, 2], [1, 2, 4, 6])
    """
    if most < 1:
        raise ValueError(f"most must be >= 1, got {most}")
    counts = {1, most}
    c = 2
    while c < most:
        counts.add(c)
        c *= 2
    return sorted(counts)


class ThreadGovernor:
    """Chooses the thread count of each step: the fastest of :func:`thread_candidates` ``(most)``, measured.

    Call :meth:`threads` before a step and :meth:`record` with its wall time after.  The run starts on ``most``
    threads.  A candidate ``c`` is probed after ``interval[c]`` steps on the current count (``first`` at the
    start): ``probe`` timed steps on ``c``, after one untimed step the first time ``c`` runs (its build compiles
    then).  ``c`` becomes the current count when the median of its probe steps is shorter than the median of
    the current count's last ``window`` steps by more than the fraction ``margin`` (a larger count), or longer
    by less than ``margin`` (a smaller count: on a tie fewer threads win, which frees a core and keeps "more
    threads never slower" within the noise); otherwise its
    interval doubles, up to ``max_interval`` steps, so a count that stays slower costs at most
    probe / max_interval of the run's steps at its slowdown.  A switch resets every interval to ``first``:
    the load has changed.  Medians, so that an occasional slow step (a neighbour-list rebuild, a frame written)
    decides nothing.

    Parameters
    ----------
    most : int
        The most threads the run may use (``solver.threads``).
    first, probe, window : int
        Steps before the first probe of a candidate, timed steps per probe, steps of the current count kept.
    margin : float
        Fraction by which a candidate must be faster to be chosen (measurement noise on a busy machine).
    max_interval : int
        The longest wait, in steps, between two probes of one candidate.
    """

    def __init__(self, most: int, *, first: int = 4, probe: int = 3, window: int = 8, margin: float = 0.03,
                 max_interval: int = 2048):
        if probe < 1 or window < 1 or first < 1 or max_interval < first:
            raise ValueError("first, probe and window must be >= 1 and max_interval >= first")
        self.candidates = thread_candidates(most)
        self.current = self.candidates[-1]
        self.first, self.probe, self.margin, self.max_interval = first, probe, margin, max_interval
        self.recent = deque(maxlen=window)
        self.interval = {c: first for c in self.candidates}
        self.due = {c: first for c in self.candidates}   # steps on the current count until c is probed
        self._probing = None        # the candidate being probed, or None
        self._settled = False       # its settling step is done
        self._probe_times = []
        self._tried = {self.current}  # counts that have run a step
        #: (steps, switches, probes) so far, for the run log
        self.steps = self.switches = self.probes = 0

    def threads(self) -> int:
        """The thread count for the next step."""
        if self._probing is None and len(self.recent) >= min(3, self.recent.maxlen):
            due = [c for c in self.candidates if c != self.current and self.due[c] <= 0]
            if due:
                # only a count's first probe settles first (its build compiles then); later ones time at once
                self._probing, self._settled, self._probe_times = due[0], due[0] in self._tried, []
        return self.current if self._probing is None else self._probing

    def record(self, seconds: float) -> None:
        """The wall time of the step just run on :meth:`threads`'s count."""
        self.steps += 1
        c = self._probing
        if c is None:
            self.recent.append(seconds)
            for other in self.candidates:
                if other != self.current:
                    self.due[other] -= 1
            return
        if not self._settled:
            self._settled = True
            self._tried.add(c)
            return
        self._probe_times.append(seconds)
        if len(self._probe_times) < self.probe:
            return
        self.probes += 1
        self._probing = None
        ratio = statistics.median(self._probe_times) / statistics.median(self.recent)
        # more threads must be faster by the margin; fewer need only be no slower by it (a tie frees cores)
        if ratio < (1.0 - self.margin if c > self.current else 1.0 + self.margin):
            self.current = c
            self.switches += 1
            self.recent.clear()
            self.recent.extend(self._probe_times)
            for other in self.candidates:
                self.interval[other] = self.due[other] = self.first
        else:
            self.interval[c] = min(2 * self.interval[c], self.max_interval)
            self.due[c] = self.interval[c]

    def summary(self) -> str:
        """One line for the run log: the count in use and how often it was measured and changed."""
        return (f"threads chosen by measurement among {self.candidates}: {self.current} now; "
                f"{self.probes} probes, {self.switches} changes in {self.steps} steps")


__all__ = ["ThreadGovernor", "thread_candidates"]
