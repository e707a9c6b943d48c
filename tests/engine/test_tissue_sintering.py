"""The sintering references (Frenkel, Pokluda et al. 1997) and a short tissue doublet against them."""

import math

import numpy as np
import pytest

from spherofuse.analysis.sintering import (
    angle_from_gyration,
    angle_from_length,
    angle_from_neck,
    axial_gyration,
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


def test_axial_gyration_of_the_two_cap_doublet():
    assert axial_gyration(0.0) == pytest.approx(math.sqrt(6.0), rel=1e-4)  # two touching balls: a0² + a0²/5
    assert axial_gyration(math.pi / 2) == pytest.approx(2 ** (1 / 3), rel=1e-4)  # one ball of 2^(1/3) a0
    theta = np.radians([5.0, 20.0, 45.0, 80.0])
    assert np.allclose(angle_from_gyration(axial_gyration(theta)), theta, atol=2e-3)
    # a particle-sampled pressed half and its mirror: the particles' gyration reads the angle (measured within
    # 1.4° for 20°, 30°, 60° at 500-4,000 particles per half)
    from spherofuse.geometry import sample_pressed_half

    for degrees in (20.0, 30.0, 60.0):
        half, _ = sample_pressed_half(1.0, math.radians(degrees), 1000)
        both = np.vstack([half, half * np.array([-1.0, 1.0, 1.0])])
        g = math.sqrt(5.0 * np.linalg.eigvalsh(np.cov(both.T, bias=True)).max())
        assert math.degrees(angle_from_gyration(g)) == pytest.approx(degrees, abs=1.5)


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


def test_pokluda_from_a_pressed_angle_is_the_touching_curve_shifted_in_time():
    t = np.linspace(0.0, 6.0, 601)
    touching = pokluda_angle(t)
    theta0 = math.radians(20.0)
    t0 = float(np.interp(theta0, touching, t))  # the time the touching doublet takes to reach 20°
    pressed = pokluda_angle(t, theta0=theta0)
    assert pressed[0] == pytest.approx(theta0)
    assert np.allclose(pressed[t < 5.0], np.interp(t[t < 5.0] + t0, t, touching), atol=2e-4)


def test_frenkel_shifted_to_an_initial_neck():
    assert frenkel_neck(np.array([0.0]), x0=0.3)[0] == pytest.approx(0.3)
    # the shifted law is the point-contact law from t0 = (2/3) x0² τ on
    assert frenkel_neck(np.array([0.5]), x0=0.3)[0] == pytest.approx(frenkel_neck(np.array([0.5 + 0.06]))[0])


@pytest.mark.parametrize("n", [500, 2000])
def test_pressed_half_has_the_count_the_volume_and_the_two_cap_shape(n):
    from spherofuse.geometry import sample_pressed_half

    theta0 = math.radians(20.0)
    pts, s = sample_pressed_half(1.0, theta0, n)
    a = cap_radius(theta0)
    centre = np.array([a * math.cos(theta0), 0.0, 0.0])
    assert len(pts) == n
    assert pts[:, 0].min() == pytest.approx(0.5 * s, rel=1e-6)  # the first lattice plane half a spacing off the cut
    dist = np.linalg.norm(pts - centre, axis=1)
    assert dist.max() == pytest.approx(a - 0.5 * s, rel=1e-6)  # the surface layer half a spacing below the cap
    # one lattice cell per particle: the half's volume (a ball of a0 = 1) over n is the spacing cubed within the
    # surface layer's share (the same as sample_sphere's)
    from spherofuse.geometry import sample_sphere

    assert s == pytest.approx(sample_sphere(1.0, n)[1], rel=0.03)
    # the neck: the mirrored doublet's particles nearest the cut plane reach out to the cap's radius there
    first = pts[pts[:, 0] < s]
    radial = np.linalg.norm(first[:, 1:], axis=1).max() + 0.5 * s
    assert radial == pytest.approx(math.sqrt(a * a - (a * math.cos(theta0) - 0.5 * s) ** 2), abs=0.6 * s)


def test_resting_drop_has_the_laplace_pressure():
    """EOS pressure K (ρ/ρ_n - 1) within R/2 of the centre of a 500-particle lattice drop at rest: 2γ/R within 5 %.

    A regression bound for this one configuration only: the same measure reads 1.078 for a 1,000-particle lattice
    drop (an earlier commit), 0.832 / 1.040 / 1.031 for jittered ones of 500 / 1,000 / 2,000 settled 4 τ
    (validation/tissue/results.md): not within 5 % at 500."""
    sc = Scenario.from_dict({
        "materials": {"tissue": {"model": "tissue", "surface_tension": 5.0, "viscosity": 1e5}},
        "spheroids": [{"centre": [0.0, 0, 0], "radius": 1.0, "particles": 500, "material": "tissue"}],
        "units": {"length_um": 100.0}, "tissue": {"duration": 0.6}, "solver": {"frames": 3, "threads": 1}})
    sim = Simulation(sc)
    model = sim.term("tissue").model
    ratios = []
    for _ in range(3):
        sim.advance_frame()
        radius = (3.0 * model.volume.sum() / (4.0 * math.pi)) ** (1.0 / 3.0)
        inner = np.linalg.norm(sim.x - sim.x.mean(axis=0), axis=1) < 0.5 * radius
        ratios.append(float(np.mean(model.bulk * (model.rel_rho[inner] - 1.0))) * radius / 2.0)
    assert ratios[-1] == pytest.approx(1.0, abs=0.05)


def _pressed_doublet_angles(ohnesorge: float, particles: int = 500, duration: float = 1.0, frames: int = 4,
                            **material):
    """Neck angle (deg) per frame of two tissue halves pressed to 20° (jitter 0.15, as validation/tissue), and the
    volume ratio; ``material``: extra keys of the tissue material (e.g. a yield stress)."""
    from spherofuse.geometry import sample_pressed_half

    sc = Scenario.from_dict({
        "seed": 1,
        "materials": {"tissue": {"model": "tissue", "surface_tension": 5.0, "viscosity": 1e5, **material}},
        "spheroids": [{"centre": [-1.0, 0, 0], "radius": 1.0, "particles": particles, "material": "tissue"},
                      {"centre": [1.0, 0, 0], "radius": 1.0, "particles": particles, "material": "tissue"}],
        "units": {"length_um": 118.0}, "sampling": {"jitter": 0.15},
        "tissue": {"duration": duration, "ohnesorge": ohnesorge}, "solver": {"frames": frames, "threads": 1}})
    sim = Simulation(sc)
    rng = np.random.default_rng(1)
    theta0 = math.radians(20.0)
    right, _ = sample_pressed_half(1.0, theta0, particles, 0.15, rng)
    left, _ = sample_pressed_half(1.0, theta0, particles, 0.15, rng)
    sim.state.x[:] = np.vstack([left * np.array([-1.0, 1.0, 1.0]), right])
    sim.state.x0[:] = sim.state.x
    angles = []
    for _ in range(frames):
        sim.advance_frame()
        neck = doublet_geometry(sim.x, sim.spheroid, sim.spacing)["neck"]
        angles.append(math.degrees(float(angle_from_neck(neck))))
    model = sim.term("tissue").model
    return np.array(angles), model.volume.sum() / model.vol0.sum()


def test_pressed_doublet_follows_pokluda_and_not_its_numerical_inertia():
    """2 x 500 particles pressed to 20°, 0.25-1 τ, jitter seed 1: the numerical inertia doubled (Oh 2.12) or
    halved (Oh 4.24) changes the neck curve by < 2 % (measured 0.86 / 0.43 %); the volume within 1 %.

    The angle against Pokluda et al. 1997 integrated from 20° (within 8°, measured -2.5° ... +3.0°) is a
    regression bound for this seed only: seeds 2 and 3 lie 8-15° below Pokluda at 1 τ
    (validation/tissue/results.md)."""
    base, volume = _pressed_doublet_angles(3.0)
    pokluda = np.degrees(pokluda_angle(np.array([0.25, 0.5, 0.75, 1.0]), theta0=math.radians(20.0)))
    assert np.abs(base - pokluda).max() < 8.0
    assert base[-1] > base[0] + 10.0  # the neck grows
    assert volume == pytest.approx(1.0, abs=0.01)
    for oh in (2.12, 4.24):
        other, _ = _pressed_doublet_angles(oh)
        assert np.abs(other / base - 1.0).max() < 0.02


def _tissue_cases():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "validation" / "tissue" / "cases.py"
    spec = importlib.util.spec_from_file_location("tissue_cases", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_settled_pressed_half_is_a_cut_settled_drop():
    """validation/tissue's settled start: the n particles beyond the neck plane x = 0 (within half a spacing) of
    a settled drop of the pressed half's ball centred at x = a cos θ0, so that the half reaches a (1 + cos θ0)
    along x (within a spacing); no longer on the sampling lattice; the same from the same seed."""
    from spherofuse.analysis.sintering import cap_radius
    from spherofuse.geometry import nearest_spacing

    cases = _tissue_cases()
    n = 200
    sc = cases.doublet_scenario(particles=n, duration=1.0, frames=1)
    theta0 = math.radians(20.0)
    half = cases.settled_pressed_half(sc, theta0, seed=5, settle_tau=0.3)
    assert half.shape == (n, 3) and half[:, 0].min() > -0.5 * (4.19 / n) ** (1 / 3)
    spacing = float(np.median(nearest_spacing(half)))
    a = float(cap_radius(theta0, 1.0))
    assert half[:, 0].min() < 0.5 * spacing
    assert abs(half[:, 0].max() + 0.5 * spacing - a * (1.0 + math.cos(theta0))) < spacing
    # the drop flowed: the x-coordinates are no longer a few lattice planes (the jittered lattice's planes are
    # 0.15 spacing wide)
    frac = (half[:, 0] / spacing) % 1.0
    assert np.histogram(frac, bins=4, range=(0, 1))[0].min() > 0.1 * n
    again = cases.settled_pressed_half(sc, theta0, seed=5, settle_tau=0.3)
    assert np.array_equal(half, again)  # reproducible from the seed
