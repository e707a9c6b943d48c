"""The cores a process may use: its affinity mask, not the machine's CPU count."""

from __future__ import annotations

import os

import pytest

from spherofuse.cores import usable_cores


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="no CPU affinity on this system")
def test_usable_cores_follow_the_affinity_mask():
    before = os.sched_getaffinity(0)
    assert usable_cores() == len(before)
    try:
        os.sched_setaffinity(0, {min(before)})  # as `taskset -c N` or a batch job given one core
        assert usable_cores() == 1
    finally:
        os.sched_setaffinity(0, before)


def test_without_affinity_the_cpu_count(monkeypatch):
    monkeypatch.delattr(os, "sched_getaffinity", raising=False)
    assert usable_cores() == max(1, os.cpu_count() or 1)
