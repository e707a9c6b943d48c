"""The tissue's elastic-viscoplastic element (Saramito 2007): its gradients, stress update and forces against exact
results, its scenario keys, and whole runs (a yield stress arrests fusion; a fast Maxwell element is the liquid)."""

import math

import numpy as np
import pytest

from spherofuse.errors import InputError
from spherofuse.forces import tissue_stress as S
from spherofuse.neighbors import neighbour_list
from spherofuse.scenario import Scenario

BIG_H = 0.45


def cloud(seed=2, jitter=0.03):
    """A jittered ball of particles (a free surface all round) with random volumes and its neighbour list."""
    rng = np.random.default_rng(seed)
    g = np.arange(-5, 6) * 0.18
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    x = x[np.linalg.norm(x, axis=1) < 0.95]
    x = x + rng.uniform(-jitter, jitter, x.shape)
    vol = np.full(len(x), 0.18**3) * rng.uniform(0.9, 1.1, len(x))
    start, index = neighbour_list(x, 1.2 * BIG_H)  # with a skin, as the tissue's Verlet list
    return x, vol, start, index


def near(x, vol, start, index):
    """The pairs of the list within the support and their weights (``near_pairs``)."""
    out = np.zeros(len(index), np.int64), np.zeros(len(index)), np.zeros(len(x), np.int64)
    S.near_pairs(x, vol, start, index, BIG_H, *out)
    return out


def gradients(x, v, vol, start, index):
    n = len(x)
    grad_v, corr = np.zeros((n, 9)), np.zeros((n, 6))
    S.velocity_gradients(x, v, start, *near(x, vol, start, index), grad_v, corr)
    return grad_v.reshape(n, 3, 3), corr


def test_corrected_gradient_is_exact_for_affine_fields_up_to_the_surface():
    x, vol, start, index = cloud()
    rng = np.random.default_rng(7)
    a = rng.normal(size=(3, 3))
    v = x @ a.T + rng.normal(size=3)  # v = A x + b
    grad, corr = gradients(x, v, vol, start, index)
    assert np.abs(grad - a).max() < 1e-10 * np.abs(a).max()
    # a rigid rotation: L = Ω exactly, so D = 0 (no stress builds in a rotating body)
    omega = np.array([0.3, -1.2, 0.7])
    grad, _ = gradients(x, np.cross(omega, x), vol, start, index)
    spin = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]])
    assert np.abs(grad - spin).max() < 1e-12


def _random_stress(n, seed=4):
    return np.random.default_rng(seed).normal(size=(n, 6))


def _full(t):
    """(n, 6) -> (n, 3, 3)."""
    out = np.empty((len(t), 3, 3))
    for k, (a, b) in enumerate([(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]):
        out[:, a, b] = t[:, k]
        out[:, b, a] = t[:, k]
    return out


def test_stress_forces_are_minus_the_stress_power_and_conserve_both_momenta():
    """Σ F_i·v_i = -Σ V_i τ_i : L_i for any velocities (the force is the derivative of the stress power), no net
    force, and no net torque: a rigid rotation has no stress power."""
    x, vol, start, index = cloud()
    n = len(x)
    tau = _random_stress(n)
    rng = np.random.default_rng(9)
    v = rng.normal(size=(n, 3))
    grad, corr = gradients(x, v, vol, start, index)
    force = np.zeros((n, 3))
    S.stress_forces(x, vol, tau, corr, start, *near(x, vol, start, index), force)
    power = -np.einsum("i,iab,iab->", vol, _full(tau), grad)
    assert np.einsum("ia,ia->", force, v) == pytest.approx(power, rel=1e-10)
    scale = np.abs(force).max()
    assert np.abs(force.sum(axis=0)).max() < 1e-11 * scale * n
    assert np.abs(np.cross(x, force).sum(axis=0)).max() < 1e-11 * scale * n
    # a uniform stress on the lattice: a traction at the surface, next to none inside (exactly none where the
    # neighbours' supports are whole too; these inner particles' neighbours reach the surface: 0.1 % of it)
    x, _, start, index = cloud(jitter=0.0)
    n = len(x)
    vol = np.full(n, 0.18**3)
    corr = gradients(x, np.zeros((n, 3)), vol, start, index)[1]
    force = np.zeros((n, 3))
    S.stress_forces(x, vol, np.tile([1.0, 1.0, 1.0, 0.0, 0.0, 0.0], (n, 1)), corr, start, *near(x, vol, start, index),
                    force)
    inner = np.linalg.norm(x, axis=1) < 0.95 - BIG_H - 0.18
    assert inner.sum() > 20 and np.abs(force[inner]).max() < 2e-3 * np.abs(force).max()
    outer = np.linalg.norm(x, axis=1) > 0.8
    assert np.all(np.einsum("ia,ia->i", force[outer], x[outer]) < 0)  # a tension pulls the surface inward


def shear_history(steps, dt, rate, modulus, lam, yield_stress=0.0):
    """Drive one particle's stress through start-up of simple shear, v_x = rate y."""
    grad = np.zeros((1, 9))
    grad[0, 1] = rate  # L_xy
    stress = np.zeros((1, 6))
    relax = np.array([1.0 / lam if lam > 0 else math.inf])
    out = []
    for _ in range(steps):
        S.update_stress(stress, grad, dt, np.array([modulus]), relax, np.array([yield_stress]))
        out.append(stress[0].copy())
    return np.array(out)


def test_maxwell_start_up_of_shear_against_the_upper_convected_solution():
    """UCM start-up of shear at rate g: τ_xy = G λ g (1 - e^{-s}), τ_xx = 2 G λ² g² (1 - e^{-s}(1 + s)),
    s = t/λ (Bird, Armstrong & Hassager 1987); the scheme is first order in dt: halving dt halves the error."""
    g, lam, modulus = 0.8, 0.5, 2.0
    errors = []
    for dt in (2e-3, 1e-3):
        steps = int(round(2.0 / dt))
        hist = shear_history(steps, dt, g, modulus, lam)
        t = dt * np.arange(1, steps + 1)
        s = t / lam
        xy = modulus * lam * g * (1 - np.exp(-s))
        xx = 2 * modulus * lam**2 * g**2 * (1 - np.exp(-s) * (1 + s))
        # D_dev drives the normal stresses' deviator only: τ_xx - τ_yy is the invariant first normal difference
        n1 = hist[:, 0] - hist[:, 1]
        err = max(np.abs(hist[:, 3] - xy).max() / xy.max(), np.abs(n1 - xx).max() / xx.max())
        errors.append(err)
    assert errors[1] < 0.01
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.15)


def test_a_maxwell_element_keeps_its_viscosity_at_any_step():
    """Steady shear at dt = 3 λ: the exponential integrator's stress is G λ g exactly (the explicit predictor
    with a separate decay would keep x / (e^x - 1) = 16 % of it at x = 3)."""
    g, lam, modulus = 0.5, 0.01, 3.0
    hist = shear_history(50, 3 * lam, g, modulus, lam)
    assert hist[-1, 3] == pytest.approx(modulus * lam * g, rel=1e-3)


def test_yield_stress_caps_the_shear_stress_and_elastic_below_it():
    """Elastic-perfectly plastic (λ = 0): τ_xy = G g t until the von Mises norm reaches τ_y, then it stays there."""
    g, modulus, ty, dt = 1.0, 10.0, 0.5, 1e-4
    hist = shear_history(2000, dt, g, modulus, 0.0, ty)
    norm = S.deviatoric_norm(hist)
    t = dt * np.arange(1, 2001)
    elastic = t < 0.8 * ty / (modulus * g)
    # τ_xy = G γ exactly while elastic: the upper-convected terms add g τ_yy = 0 to it (τ_xx grows, τ_yy stays 0)
    assert np.allclose(hist[elastic, 3], modulus * g * t[elastic], rtol=1e-12)
    assert norm.max() <= ty * (1 + 1e-12)
    assert norm[-500:].min() == pytest.approx(ty, rel=1e-9)
    # with a Maxwell time λ the excess over yield relaxes at the rate φ = (1 - τ_y/|τ_d|)/λ: steady shear has
    # τ_yy = 0, τ_xy = G g / φ, τ_xx = 2 g τ_xy / φ, |τ_d|² = τ_xy² + τ_xx²/3 (Saramito 2007), solved for |τ_d|
    from scipy.optimize import brentq

    lam = 0.05

    def residual(norm):
        phi = (1.0 - ty / norm) / lam
        xy = modulus * g / phi
        return norm**2 - xy**2 - (2.0 * g * xy / phi) ** 2 / 3.0

    exact = brentq(residual, ty * (1 + 1e-9), 10.0)
    hist = shear_history(20000, dt, g, modulus, lam, ty)
    assert S.deviatoric_norm(hist)[-1] == pytest.approx(exact, rel=2e-3)  # first order: dt / λ = 2e-3
    assert hist[-1, 1] == pytest.approx(0.0, abs=1e-12)


def test_rigid_rotation_rotates_the_stress_without_changing_its_invariants():
    w, dt, steps = 2.0, 1e-4, 5000
    grad = np.zeros((1, 9))
    grad[0, 1], grad[0, 3] = -w, w  # v = ω × x about z
    stress = np.array([[1.0, -0.5, 0.2, 0.3, 0.0, 0.0]])
    start = stress.copy()
    for _ in range(steps):
        S.update_stress(stress, grad, dt, np.array([1.0]), np.array([0.0]), np.array([0.0]))
    c, s = math.cos(w * dt * steps), math.sin(w * dt * steps)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    expected = rot @ _full(start)[0] @ rot.T
    # forward Euler turns by I + dt W: the invariants grow by (1 + (ω dt)²) per step, N (ω dt)² = 2e-4 here
    err = np.abs(_full(stress)[0] - expected).max()
    assert err < 1e-3
    assert S.deviatoric_norm(stress)[0] == pytest.approx(S.deviatoric_norm(start)[0], rel=1e-3)


def element_dict(**material):
    return {
        "materials": {"tissue": {"model": "tissue", "surface_tension": 5.0, "viscosity": 1e5, **material}},
        "spheroids": [{"centre": [-1.0, 0, 0], "radius": 1.0, "particles": 80, "material": "tissue"},
                      {"centre": [1.0, 0, 0], "radius": 1.0, "particles": 80, "material": "tissue"}],
        "units": {"length_um": 118.0},
        "tissue": {"duration": 0.05},
        "solver": {"frames": 2, "threads": 1},
    }


@pytest.mark.parametrize("material, message", [
    ({"relaxation_time": 0.1}, "materials.tissue.relaxation_time: needs shear_modulus"),
    ({"shear_modulus": 500.0}, "materials.tissue.shear_modulus: needs relaxation_time > 0"),
    ({"shear_modulus": 500.0, "relaxation_time": 1.0}, "materials.tissue.relaxation_time: shear_modulus x"),
    ({"yield_stress": -1.0}, "materials.tissue.yield_stress"),
])
def test_bad_element_input_names_the_key(material, message):
    with pytest.raises(InputError, match=message):
        Scenario.from_dict(element_dict(**material))


def test_other_models_refuse_the_element_keys():
    d = element_dict()
    d["materials"]["tissue"] = {"model": "solid", "yield_stress": 10.0}
    del d["units"], d["tissue"]
    with pytest.raises(InputError, match=r"materials.tissue.yield_stress: model 'tissue' only"):
        Scenario.from_dict(d)


def test_element_constants_reach_the_model_in_simulation_units():
    from spherofuse.simulation import Simulation

    sc = Scenario.from_dict(element_dict(shear_modulus=400.0, relaxation_time=0.05, yield_stress=30.0))
    model = Simulation(sc).term("tissue").model
    u = sc.units
    assert model.elastic
    assert np.allclose(model.modulus, 400.0 / u["stress_pa"])
    assert np.allclose(model.relax_rate, u["time_h"] / 0.05)
    assert np.allclose(model.yield_stress, 30.0 / u["stress_pa"])
    # the Newtonian part is the viscosity less the element's G λ
    assert np.allclose(model.eta_newtonian, 1.0 - 400.0 * 0.05 * 3600.0 / 1e5)
    plain = Simulation(Scenario.from_dict(element_dict(yield_stress=30.0))).term("tissue").model
    assert np.allclose(plain.modulus, 0.25 * plain.bulk) and np.all(np.isinf(plain.relax_rate))
    assert np.allclose(plain.eta_newtonian, 1.0)


def _pressed_doublet(particles, duration, frames, **material):
    """Neck angles (deg) per frame of two tissue halves pressed to 20° (jitter 0.15, Oh 3), and the volume ratio."""
    from test_tissue_sintering import _pressed_doublet_angles

    return _pressed_doublet_angles(3.0, particles, duration, frames, **material)


def test_a_yield_stress_arrests_fusion_and_a_larger_one_earlier():
    """Pressed doublets of 2 x 200 particles over 2 τ at the Bingham numbers Bi = τ_y a0 / γ = 0, 0.5, 2: the
    liquid's neck keeps growing (measured +18.8° over the last τ); at Bi = 2 it stops after the first
    transient (< 0.5° over the last τ, measured 0.03°); Bi = 0.5 flows, slower than the liquid (+7.2°); the
    angle reached falls as the yield stress rises (77.5, 49.6, 37.9°).  validation/tissue/arrest.py: 2 x 500
    particles to 10 τ."""
    stress_unit = 5e-3 / 118e-6  # γ / a0 in Pa
    finals, gains = [], []
    for bingham in (0.0, 0.5, 2.0):
        material = {"yield_stress": bingham * stress_unit} if bingham else {}
        angles, volume = _pressed_doublet(200, 2.0, 4, **material)
        # the equation of state compresses by density_tolerance = 1 % under the Laplace pressure 2γ/a0, more at
        # the neck's curvature: 2 x 200 particles keep 0.990 (2 x 500: 0.990-0.992, results.md)
        assert volume == pytest.approx(1.0, abs=0.012)
        finals.append(angles[-1])
        gains.append(angles[-1] - angles[1])  # over the last τ
    assert gains[0] > 5.0 and abs(gains[2]) < 0.5, gains
    assert gains[0] > gains[1] > gains[2]
    assert finals[0] > finals[1] + 10.0 and finals[1] > finals[2] + 5.0, finals


YIELD_PA = 5.0  # Bi = 0.12: the contact of two touching balls yields within 0.05 τ


def test_the_stress_field_is_capped_by_the_yield_stress_and_written_with_the_frames(tmp_path):
    from spherofuse.io.trajectory import load_trajectory
    from spherofuse.simulation import Simulation

    d = element_dict(yield_stress=YIELD_PA)
    d["solver"]["fields"] = ["tissue_stress"]
    sc = Scenario.from_dict(d)
    out = Simulation(sc).run(tmp_path / "run", progress=False)
    stress = load_trajectory(out / "trajectory.h5").fields["tissue_stress"]  # (frames, particles), float32
    yield_sim = YIELD_PA / sc.units["stress_pa"]
    assert stress.max() <= yield_sim * (1 + 1e-6)
    assert stress[-1].max() >= 0.99 * yield_sim  # the neck yields (the field reaches the cap)
    assert np.median(stress[-1]) < 0.75 * yield_sim  # and the bulk does not (measured 0.52 of it)


def test_a_fast_maxwell_element_is_the_liquid_of_the_same_viscosity():
    """Pressed doublets of 2 x 200 particles over 2 τ: a Maxwell element carrying half the viscosity with
    λ = 0.05 τ follows the liquid of the same (long-time) η within 2.5° (measured at most 1.95°; 2 x 500 to 4 τ:
    8.3°, validation/tissue/results.md §9: the two viscosity operators differ at the particle scale)."""
    tau_h = 1e5 * 118e-6 / 5e-3 / 3600.0
    liquid, _ = _pressed_doublet(200, 2.0, 8)
    lam = 0.05  # in τ
    maxwell, volume = _pressed_doublet(200, 2.0, 8, shear_modulus=0.5 / lam * 5e-3 / 118e-6,
                                       relaxation_time=lam * tau_h)
    assert np.abs(maxwell - liquid).max() < 2.5, (maxwell, liquid)
    assert volume == pytest.approx(1.0, abs=0.012)


@pytest.mark.parametrize("change, message", [
    # 1 MPa against the stress unit γ/L = 5e-9 Pa of a 1e6 m length unit: a step of 2.5e-15
    (lambda d: (d["materials"]["tissue"].update(shear_modulus=1e6, yield_stress=1.0),
                d["units"].update(length_um=1e12)),
     r"materials.tissue.shear_modulus: 1e\+06 Pa is .* stable step would need"),
    (lambda d: d["units"].update(length_um=1e-320), r"units.length_um"),
    (lambda d: d["materials"]["tissue"].update(yield_stress=1e300), r"materials.tissue.yield_stress"),
])
def test_element_input_that_no_run_could_finish_is_refused(change, message):
    d = element_dict()
    change(d)
    with pytest.raises(InputError, match=message):
        Scenario.from_dict(d)


def test_the_stress_field_needs_a_tissue():
    d = element_dict()
    d["materials"]["tissue"] = {"model": "solid"}
    d["solver"]["fields"] = ["tissue_stress"]
    del d["units"], d["tissue"]
    with pytest.raises(InputError, match=r"solver.fields: 'tissue_stress' is the stress of model 'tissue'"):
        Scenario.from_dict(d)
