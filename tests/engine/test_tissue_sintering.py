"""The sintering references (Frenkel, Pokluda et al. 1997) and a short tissue doublet against them."""

import math

import numpy as np
import pytest

from spherofuse.analysis.sintering import (
    angle_from_length,
    angle_from_neck,
    cap_radius,
    doublet_geometry,
    frenkel_neck,
    pokluda_angle,
)
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def test_pokluda_small_angle_limit_is_two_thirds_of_frenkel():
    t = np.array([1e-6, 1e-5, 1e-4])
    theta = pokluda_angle(t)
    assert np.allclose(theta**2, t, rtol=1e-3)  # θ² = t/τ
    assert np.allclose(frenkel_neck(t) ** 2, 1.5 * t)  # Frenkel: (x/a0)² = 3t/(2τ)


def test_pokluda_reaches_80_degrees_near_3_8_tau_and_one_sphere():
    t80 = float(np.interp(math.radians(80.0), pokluda_angle(np.linspace(0, 10, 20001)), np.linspace(0, 10, 20001)))
    assert t80 == pytest.approx(3.78, abs=0.02)
    assert cap_radius(math.pi / 2) == pytest.approx(2 ** (1 / 3))
    assert cap_radius(0.0) == pytest.approx(1.0)


def test_geometry_inverses():
    theta = np.radians([5.0, 30.0, 60.0, 85.0])
    a = cap_radius(theta)
    assert np.allclose(angle_from_neck(a * np.sin(theta)), theta, atol=1e-4)
    assert np.allclose(angle_from_length(2 * a * (1 + np.cos(theta))), theta, atol=1e-4)


def test_short_tissue_doublet_grows_a_neck_keeping_its_volume():
    sc = Scenario.from_dict({
        "materials": {"tissue": {"model": "tissue", "surface_tension": 5.0, "viscosity": 1e5}},
        "spheroids": [{"centre": [-1.0, 0, 0], "radius": 1.0, "particles": 200, "material": "tissue"},
                      {"centre": [1.0, 0, 0], "radius": 1.0, "particles": 200, "material": "tissue"}],
        "units": {"length_um": 118.0}, "tissue": {"duration": 0.6}, "solver": {"frames": 3, "threads": 1}})
    sim = Simulation(sc)
    model = sim.term("tissue").model
    necks = []
    for _ in range(3):
        sim.advance_frame()
        necks.append(doublet_geometry(sim.x, sim.spheroid, sim.spacing)["neck"])
    assert necks[0] > 0.3 and necks[0] < necks[-1] < 1.0  # a neck that keeps growing
    assert model.volume.sum() / model.vol0.sum() == pytest.approx(1.0, abs=0.01)
    # the physical time: 0.6 τ of a 118 µm spheroid with γ = 5 mN/m, η = 1e5 Pa·s is 0.6 x 0.6556 h
    assert sim.time * sc.units["time_h"] == pytest.approx(0.6 * 1e5 * 118e-6 / 5e-3 / 3600, rel=1e-9)
