"""Whole-simulation invariants: momentum, determinism, volume through the default fusion."""

import numpy as np
import pytest

from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def small(**overrides):
    base = {"solver.frames": 5, "solver.steps_per_frame": 5, "spheroids.0.particles": 40,
            "spheroids.1.particles": 40}
    base.update(overrides)
    return Scenario.default().with_overrides(base)


def test_momentum_conserved_without_damping():
    # all internal forces (MLS, pull with reaction, LJ) and collisions are pairwise balanced
    sc = small(**{"medium.damping": 0.0, "interactions.collisions.enabled": True,
                  "interactions.pull.strength": 0.2})
    sim = Simulation(sc)
    sim.v[:] = np.random.default_rng(0).normal(scale=0.01, size=sim.v.shape)
    sim.v -= (sim.m[:, None] * sim.v).sum(0) / sim.m.sum()
    sim.step(400)
    p = (sim.m[:, None] * sim.v).sum(0)
    scale = (sim.m[:, None] * np.abs(sim.v)).sum()
    assert scale > 1e-3
    np.testing.assert_allclose(p, 0.0, atol=1e-12 * scale * 400)


def test_same_scenario_and_seed_are_bit_identical():
    sc = small(**{"sampling.jitter": 0.05, "seed": 7})
    a, b = Simulation(sc), Simulation(sc)
    a.step(200)
    b.step(200)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)
    c = Simulation(sc.with_overrides({"seed": 8}))
    assert not np.array_equal(a.x0, c.x0)  # the seed matters when jitter is on


def test_volume_kept_through_default_fusion():
    sim = Simulation(Scenario.default())
    d0 = sim.metrics()["com_distance_0_1"]
    for _ in range(sim.scenario.solver["frames"]):
        sim.advance_frame()
    m = sim.metrics()
    assert m["com_distance_0_1"] < 0.75 * d0  # they fused (measured 1.40 from 2.10) ...
    # ... into one body that keeps its volume: neither spheroid is compressed (neo-Hookean, measured 0.2 %) nor
    # do they pass into each other (contact pressure, measured no particle inside the other spheroid)
    for s in range(2):
        assert m[f"volume_ratio_{s}"] == pytest.approx(1.0, abs=0.01)
    assert m["body_volume_ratio"] >= 0.98 and m["overlap_fraction"] <= 0.02


def test_single_spheroid_at_rest_stays_at_rest():
    sc = Scenario.default().to_dict()
    sc["spheroids"] = sc["spheroids"][:1]
    sim = Simulation(Scenario.from_dict(sc))
    sim.step(300)
    assert np.abs(sim.x - sim.x0).max() < 1e-12
