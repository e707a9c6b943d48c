"""Three and more spheroids fuse into one connected body (paper figure 4; issue 3)."""

from pathlib import Path

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from spherofuse.neighbors import neighbour_list
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def bodies(sim: Simulation) -> int:
    """Connected bodies: spheroids joined when particles of both come within 1.25 rest spacings."""
    start, index = neighbour_list(sim.x, 1.25 * sim.spacing, sim.spheroid, cross_only=True)
    rows = np.repeat(np.arange(sim.n), np.diff(start))
    touching = np.zeros((sim.n_spheroids, sim.n_spheroids), bool)
    touching[sim.spheroid[rows], sim.spheroid[index]] = True
    return connected_components(touching, directed=False)[0]


@pytest.mark.parametrize("name", ["fig04_three.toml", "ring.toml"])
def test_several_spheroids_become_one_body(name):
    sc = Scenario.from_toml(EXAMPLES / name)
    sim = Simulation(sc)
    assert sim.n_spheroids >= 3
    assert bodies(sim) == sim.n_spheroids  # they start apart
    sim.step(sc.solver["frames"] * sc.solver["steps_per_frame"])
    assert bodies(sim) == 1
