"""Hourglass control of the MLS solid in the engine (forces.elastic docstring; issue 11): the step limit carries its
stiffness, an undamped run stays bounded and conserves the energy that includes U_hg, and beta = 0 is the old solid.

Kernel-level exactness (affine motion, momentum, torque, the energy gradient) is in test_mls_solid.py.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from spherofuse import Scenario, Simulation
from spherofuse.forces.elastic import HOURGLASS_WAVE, mls_forces, stored_energy
from spherofuse.integrate import kinetic_energy

SCRIPT = Path(__file__).resolve().parents[2] / "validation" / "breathing" / "highest_frequency.py"


def _validation():
    spec = importlib.util.spec_from_file_location("highest_frequency", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _sphere(count, beta, elastic_limit=1e6, plastic_limit=0.0, **solver):
    raw = Scenario.default().data
    raw = {**raw, "spheroids": [{**raw["spheroids"][0], "centre": [0.0, 0.0, 0.0], "particles": count}]}
    raw["materials"] = {"cells": {**raw["materials"]["cells"], "elastic_limit": elastic_limit,
                                  "plastic_limit": plastic_limit, "hourglass": beta}}
    raw["medium"] = {**raw["medium"], "damping": 0.0}
    raw["solver"] = {**raw["solver"], **solver}
    return Simulation(Scenario.from_dict(raw))


def test_step_limit_keeps_its_margin_with_the_hourglass_stiffness():
    """omega_max x stable_dt of the solid (leapfrog needs < 2) is no worse with beta = 2 than without.

    Measured at 400 particles: omega_max 18.83 -> 21.04 (squared x 1.249, HOURGLASS_WAVE x beta = 0.25), and
    omega_max x stable_dt 0.844 both ways; 5 % allows for the eigensolver's tolerance (1e-4) and the fit of
    HOURGLASS_WAVE across resolutions (x 1.220 at 1,600).
    """
    vb = _validation()
    margins = {}
    for beta in (0.0, 2.0):
        sim = vb.sphere(400, beta)
        margins[beta] = vb.highest_frequency(sim) * sim.term("solid").stable_dt(sim.state)
    assert margins[2.0] < 1.05 * margins[0.0] < 1.0
    off, on = _sphere(400, 0.0), _sphere(400, 2.0)
    ratio = off.term("solid").stable_dt(off.state) / on.term("solid").stable_dt(on.state)
    assert ratio == pytest.approx(np.sqrt(1.0 + 2.0 * HOURGLASS_WAVE), rel=1e-12)


@pytest.mark.parametrize("beta", [0.0, 2.0])
def test_undamped_run_stays_bounded_and_conserves_energy(beta):
    """2,000 undamped steps at the auto dt from a random (non-affine) velocity field: kinetic + stored energy
    (with U_hg) stays within 5 % of its start (measured at 200 particles: 2.1 % with beta = 0, 1.6 % with
    beta = 2, the kinetic energy being sampled on the half-step velocities); an unstable step would grow
    exponentially over 2,000 steps."""
    sim = _sphere(200, beta)
    st, solid = sim.state, sim.term("solid")
    rng = np.random.default_rng(0)
    st.v[:] = rng.normal(scale=0.02, size=st.v.shape)
    st.v -= st.v.mean(0)
    e0 = kinetic_energy(st.v, st.m) + stored_energy(solid, st)
    energies, hourglass = [], []
    for _ in range(20):
        sim.step(100)
        energies.append(kinetic_energy(st.v, st.m) + stored_energy(solid, st))
        hourglass.append(float(solid.hg_energy.sum()) if solid.hg_on else 0.0)
    assert sim.steps_done == 2000
    drift = np.abs(np.array(energies) / e0 - 1.0).max()
    assert drift < 0.05, drift
    if beta > 0:  # the random field is non-affine: the control holds a real share of the energy
        assert max(hourglass) > 0.01 * e0
        assert not solid.hg_plastic.any()  # plastic flow off (plastic_limit 0): the pairs' residuals stay 0
    else:
        assert not solid.hg_on


def test_hourglass_off_is_the_plain_solid_in_the_engine():
    """beta = 0: the solid term skips the control (no arrays, the old step limit and forces)."""
    off, on = _sphere(200, 0.0), _sphere(200, 2.0)
    solid_off, solid_on = off.term("solid"), on.term("solid")
    assert not solid_off.hg_on and solid_on.hg_on
    assert "hourglass 0" in solid_off.describe() and "hourglass 2" in solid_on.describe()
    x = off.state.x0 + np.random.default_rng(1).normal(scale=0.02, size=off.state.x0.shape)
    forces = []
    for sim in (off, on):
        sim.state.x[:] = x
        f = np.zeros_like(x)
        sim.term("solid").add_forces(sim.state, f)
        forces.append(f)
    assert np.abs(forces[1] - forces[0]).max() > 0.01 * np.abs(forces[0]).max()


def _relative_stretch(solid, st):
    """e_ij = (x'_ij - F_i x_ij) . x'_ij / (|x'_ij| |x_ij|) with F_i - I from the solid's last stress pass."""
    owner = np.repeat(np.arange(st.n), np.diff(solid.nb_start))
    rest = st.x0[solid.nb_index] - st.x0[owner]
    cur = st.x[solid.nb_index] - st.x[owner]
    resid = cur - rest - np.einsum("pab,pb->pa", solid.grad_u.reshape(-1, 3, 3)[owner], rest)
    return np.sum(resid * cur, 1) / (np.linalg.norm(cur, axis=1) * np.linalg.norm(rest, axis=1)), owner


@pytest.mark.parametrize("beta", [2.0, 4.0])
def test_pair_residuals_flow_in_a_plastic_run(beta):
    """A plastic material (elastic limit 0.02, plastic limit 0.9): the pairs' residuals start at 0, flow under a
    strong random (non-affine) motion, stay within the cap, hold the stress beta M |e - q| of every pair whose owner
    yielded in the step at most at the particles' deviatoric yield stress 2 mu gamma1 (whatever beta), and absorb
    part of the hourglass energy (U_hg from q is below U_hg from q = 0)."""
    sim = _sphere(200, beta, elastic_limit=0.02, plastic_limit=0.9)
    st, solid = sim.state, sim.term("solid")
    assert solid.hg_plastic.shape == solid.nb_index.shape and not solid.hg_plastic.any()
    rng = np.random.default_rng(2)
    st.v[:] = rng.normal(scale=0.2, size=st.v.shape)
    st.v -= st.v.mean(0)
    sim.step(50)
    solid.add_forces(st, np.zeros_like(st.x))  # the return at the current positions (alpha = 1: full)
    q = solid.hg_plastic
    assert np.count_nonzero(q) > 0.5 * len(q) and np.abs(q).max() <= 0.9
    e, owner = _relative_stretch(solid, st)
    stress = (beta * (solid.lam + solid.kv + 2.0 * solid.mu))[owner] * np.abs(e - q)
    yield_stress = (2.0 * solid.mu * solid.gamma1)[owner]
    free = (np.abs(q) < 0.9) & (solid.yielded[owner] == 1)  # pairs of owners that flowed in this step
    assert free.sum() > 0.5 * len(q)
    assert np.all(stress[free] <= yield_stress[free] * (1.0 + 1e-9))
    assert np.mean(stress[free] > 0.999 * yield_stress[free]) > 0.05  # pairs yielding at this step
    held = stored_energy(solid, st)
    np.testing.assert_array_equal(solid.hg_plastic, q)  # the stored energy holds q
    solid.hg_plastic = np.zeros_like(q)
    assert stored_energy(solid, st) > held


@pytest.mark.parametrize("plastic_limit", [0.0, 0.9])
def test_fused_step_pass_gives_the_separate_kernels_forces(plastic_limit):
    """The step's path (stress, hourglass_pairs, the neighbours' hourglass forces inside the stress's gather in
    mls_forces) against the term's separate one (stress, hourglass() with flow: hourglass_pairs and hourglass_forces,
    then mls_forces), from the same state: the same forces, plastic strains and pair residuals up to the order of
    summation (1e-12 of the largest force), elastic and plastic (elastic limit 0.02: pairs and particles flow in
    this step)."""
    sims = [_sphere(300, 2.0, elastic_limit=0.02, plastic_limit=plastic_limit) for _ in range(2)]
    rng = np.random.default_rng(5)
    x = sims[0].state.x0 + rng.normal(scale=0.03, size=sims[0].state.x0.shape)
    q0 = rng.normal(scale=0.01, size=len(sims[0].term("solid").nb_index)) if plastic_limit else None
    forces = []
    for k, sim in enumerate(sims):
        st, solid = sim.state, sim.term("solid")
        st.x[:] = x
        if q0 is not None:
            solid.hg_plastic[:] = q0
        f = np.zeros_like(x)
        if k == 0:
            solid.add_forces(st, f)
        else:
            solid.stress(st)
            solid.hourglass(st, solid.pv, f, flow=True)
            mls_forces(solid.mls_dsum, solid.rev_start, solid.rev_owner, solid.mls_d_rev, solid.pv, f)
        forces.append(f)
    scale = np.abs(forces[1]).max()
    assert scale > 0
    np.testing.assert_allclose(forces[0], forces[1], rtol=0, atol=1e-12 * scale)
    a, b = sims[0].term("solid"), sims[1].term("solid")
    np.testing.assert_allclose(a.hg_plastic, b.hg_plastic, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a.plastic, b.plastic, rtol=0, atol=1e-14)
    if plastic_limit:
        assert np.count_nonzero(a.hg_plastic != q0) > 0.1 * len(q0)  # the pairs flowed


def test_plastic_material_below_yield_is_the_elastic_one():
    """A plastic material (elastic limit 0.02, plastic limit 0.1: the default's) in small-amplitude motion, where no
    particle yields, steps bit for bit as the same material without plastic flow: its pairs' plastic residuals flow
    only where their owner yields (module docstring), so they stay 0 and the control is the elastic one.  (Before
    this gate the pairs yielded at 2 mu gamma1 / (beta M) = 1.3e-3, 15 times below gamma1, and the plastic sphere's
    breathing at 400 particles read +9.6 % against +2.7 % elastic.)"""
    runs = []
    for plastic_limit in (0.1, 0.0):
        sim = _sphere(400, 2.0, elastic_limit=0.02, plastic_limit=plastic_limit)
        r = sim.state.x - sim.state.x.mean(0)
        sim.state.v[:] = 0.01 * r  # a breathing start: strains of order 1e-3, far below the elastic limit
        sim.step(200)
        solid = sim.term("solid")
        assert not solid.hg_plastic.any() and not solid.plastic.any() and not solid.yielded.any()
        runs.append(sim.state.x.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_pairs_flow_only_where_their_owner_yields():
    """A strong random motion of a plastic sphere: after a step, every pair whose plastic residual changed belongs to
    an owner that yielded in that step, and some pairs of yielding owners flowed."""
    sim = _sphere(300, 2.0, elastic_limit=0.02, plastic_limit=0.9)
    st, solid = sim.state, sim.term("solid")
    st.v[:] = np.random.default_rng(4).normal(scale=0.2, size=st.v.shape)
    st.v -= st.v.mean(0)
    sim.step(20)
    before = solid.hg_plastic.copy()
    sim.step(1)
    owner = np.repeat(np.arange(st.n), np.diff(solid.nb_start))
    changed = solid.hg_plastic != before
    assert changed.any() and 0 < solid.yielded.sum() < st.n
    assert np.all(solid.yielded[owner[changed]] == 1)


@pytest.mark.parametrize("plastic_limit", [0.0, 0.1])
def test_32_bit_step_indices_give_the_64_bit_step(plastic_limit):
    """The term keeps its fixed CSR arrays as uint32 for the step's kernels (compact_index): the same step, bit for
    bit, as with the int64 arrays of the set-up, elastic and plastic (the pairs flow; the root skipped where q = 0
    gives the same sigma)."""
    sims = [_sphere(300, 2.0, elastic_limit=0.02, plastic_limit=plastic_limit) for _ in range(2)]
    wide = sims[1].term("solid")
    assert sims[0].term("solid").nb_index.dtype == np.uint32
    for name in ("nb_start", "nb_index", "rev_start", "rev_owner", "hg_rev_pos"):
        setattr(wide, name, getattr(wide, name).astype(np.int64))
    rng = np.random.default_rng(11)
    kick = rng.normal(scale=0.05, size=sims[0].state.v.shape)
    for sim in sims:
        sim.state.v[:] = kick
        sim.step(20)
    np.testing.assert_array_equal(sims[0].state.x, sims[1].state.x)
    a, b = sims[0].term("solid"), sims[1].term("solid")
    np.testing.assert_array_equal(a.hg_plastic, b.hg_plastic)
    if plastic_limit:
        assert np.count_nonzero(a.hg_plastic) > 0  # the pairs flowed: the plastic branch ran
