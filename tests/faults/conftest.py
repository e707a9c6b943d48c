"""Fixtures of the fault-injection suite (the tools are in ``fault_tools.py``)."""

from __future__ import annotations

import pytest
from fault_tools import Verb


@pytest.fixture()
def verb(capsys):
    """``verb(argv)`` runs ``spherofuse ARGV`` in process; ``verb.refused(argv, ...)`` checks the promise."""
    return Verb(capsys)


@pytest.fixture(scope="session")
def synthetic_run(tmp_path_factory):
    """A small synthetic run folder (no solver): 4 frames, 2 spheroids, all fields, physical units."""
    import sys
    from pathlib import Path

    from spherofuse.io.files import write_marker

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "viz"))  # the synthetic run of the viz tests
    from synthetic_run import write_synthetic_run

    run = write_synthetic_run(tmp_path_factory.mktemp("faults") / "run", n_frames=4, spacing=0.45)
    write_marker(run, "run")
    return run
