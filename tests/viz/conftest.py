"""Fixtures of the viz tests: small synthetic run folders (no solver involved)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from spherofuse.io import TrajectoryWriter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from synthetic_run import write_synthetic_run  # noqa: E402


@pytest.fixture(scope="session")
def viz_run(tmp_path_factory):
    """A doublet with physical units, all four fields, 12 frames and meshes every 4th frame."""
    return write_synthetic_run(tmp_path_factory.mktemp("viz") / "run", n_frames=12, meshes_every=4)


@pytest.fixture(scope="session")
def viz_run_plain(tmp_path_factory):
    """Three spheroids in simulation units, no stored fields, no meshes."""
    return write_synthetic_run(
        tmp_path_factory.mktemp("viz") / "plain", n_frames=6, n_spheroids=3, physical=False, fields=()
    )


@pytest.fixture()
def viz_empty_run(tmp_path):
    """A run folder whose trajectory holds no frame yet."""
    run = tmp_path / "empty"
    run.mkdir()
    n = 4
    w = TrajectoryWriter(
        run / "trajectory.h5",
        spheroid=np.zeros(n, int),
        mass=np.ones(n),
        support_radius=np.ones(n),
        rest_position=np.zeros((n, 3)),
        spheroids={
            "centre": [[0, 0, 0]],
            "radius": [1.0],
            "material": ["a"],
            "model": ["solid"],
            "first": [0],
            "last": [n],
        },
        attrs={},
    )
    w.close()
    return run
