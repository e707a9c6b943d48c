"""Hydrogel medium: presets, drag, yield threshold, and fusion ranked by gel stiffness."""

import math

import numpy as np
import pytest

from spherofuse.errors import InputError
from spherofuse.forces.hydrogel_presets import ALIASES, PRESETS, resolve_medium
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation

SILK = ["alginate_gelatin", "alginate_gelatin_silk1", "alginate_gelatin_silk2", "alginate_gelatin_silk3"]


def small_doublet(**overrides):
    base = {"spheroids.0.particles": 60, "spheroids.1.particles": 60}
    base.update(overrides)
    return Scenario.default().with_overrides(base)


def com(sim, s):
    sel = sim.spheroid == s
    return (sim.m[sel, None] * sim.x[sel]).sum(0) / sim.m[sel].sum()


def test_unknown_preset_is_an_input_error_listing_the_presets():
    d = Scenario.default().to_dict()
    d["medium"]["hydrogel"] = "agarose"
    with pytest.raises(InputError) as err:
        Scenario.from_dict(d)
    msg = str(err.value)
    assert msg.startswith("medium.hydrogel:") and "agarose" in msg
    assert all(name in msg for name in [*SILK, *ALIASES])
    with pytest.raises(InputError, match="medium.yield_stress"):
        small_doublet(**{"medium.yield_stress": -1.0})


def test_presets_get_stiffer_with_more_silk_and_can_be_overridden():
    values = [PRESETS[name] for name in SILK]
    for (eta_a, tau_a), (eta_b, tau_b) in zip(values, values[1:], strict=False):
        assert eta_b > eta_a > 0 and tau_b > tau_a > 0
    assert [ALIASES[f"hydrogel{i}"] for i in range(1, 5)] == SILK
    assert resolve_medium({"hydrogel": "hydrogel3", "viscosity": "auto", "yield_stress": "auto"}) == (
        "alginate_gelatin_silk2", *PRESETS["alginate_gelatin_silk2"])
    sim = Simulation(small_doublet(**{"medium.hydrogel": "hydrogel2", "medium.viscosity": 0.7}))
    assert sim.hydrogel.viscosity == 0.7 and sim.hydrogel.yield_stress == PRESETS["alginate_gelatin_silk1"][1]


def test_drag_is_stokes_drag_applied_implicitly():
    sc = Scenario.default().to_dict()
    sc["spheroids"] = sc["spheroids"][:1]
    sc["medium"] = {"damping": 0.0, "viscosity": 0.3, "yield_stress": 0.0}
    sim = Simulation(Scenario.from_dict(sc))
    sim.v[:] = [0.1, 0.0, 0.0]
    sim.step(50)
    rate = 6 * math.pi * 0.3 * 1.0 / sim.m.sum()  # c = 6 pi eta R / M
    velocity = (sim.m[:, None] * sim.v).sum(0) / sim.m.sum()
    assert velocity[0] == pytest.approx(0.1 / (1 + rate * sim.state.dt) ** 50, rel=1e-9)


def test_spheroids_below_the_yield_threshold_do_not_move():
    # net attraction (pull + Lennard-Jones) on each spheroid: 0.17-0.22 over these steps (measured), so a
    # yield stress of 0.1 (Y = 0.1 pi R^2 = 0.31) holds them and 0.01 (Y = 0.03) does not
    held = Simulation(small_doublet(**{"medium.yield_stress": 0.1}))
    c0 = [com(held, s) for s in range(2)]
    held.step(600)
    for s in range(2):
        assert np.linalg.norm(com(held, s) - c0[s]) < 1e-12
    assert held.hydrogel.stuck == 2
    free = Simulation(small_doublet(**{"medium.yield_stress": 0.01}))
    free.step(600)
    assert np.linalg.norm(com(free, 0) - c0[0]) > 0.05


def test_stiffer_hydrogel_gives_less_fusion():
    final = []
    for gel in ["none", "hydrogel1", "hydrogel2", "hydrogel3", "hydrogel4"]:
        sim = Simulation(small_doublet(**{"medium.hydrogel": gel}))
        for _ in range(40):  # t = 4, while they approach (later the contact pressure sets the distance)
            sim.advance_frame()
        final.append(sim.metrics()["com_distance_0_1"])
    # measured (60-particle spheroids, t = 4): 1.46, 1.60, 1.71, 1.86, 1.99 -- strictly increasing
    assert all(b > a for a, b in zip(final, final[1:], strict=False)), final
    assert final[-1] - final[0] > 0.2
