"""Issue 11 (solid side): stable steps and solver.dt = "auto", the NaN guard, the neo-Hookean law, the contact
pressure, the overlap measures, damping that leaves rigid motion alone, drag on the centre of mass, per-area
interactions."""

import math

import numpy as np
import pytest
from conftest import MLSBody, random_rotation

from spherofuse.cli import main
from spherofuse.errors import InputError, SimulationUnstable
from spherofuse.forces.base import Term
from spherofuse.forces.contact import contact_forces, other_colour
from spherofuse.forces.density import beyond_contact_planes
from spherofuse.forces.elastic import HOURGLASS_WAVE, NEO_HOOKEAN, ST_VENANT_KIRCHHOFF
from spherofuse.forces.hydrogel import implicit_drag
from spherofuse.geometry import sample_pressed_half, sample_sphere
from spherofuse.integrate import damp_relative_motion
from spherofuse.neighbors import neighbour_list
from spherofuse.scenario import Scenario
from spherofuse.simulation import DT_SAFETY, Simulation


def small_doublet(**over):
    base = {"spheroids.0.particles": 60, "spheroids.1.particles": 60, "solver.frames": 2}
    base.update(over)
    return Scenario.default().with_overrides(base)


# ---- stable steps -----------------------------------------------------------------------------------------

def test_term_stable_dt_defaults_to_no_limit():
    assert Term().stable_dt(None) == math.inf


def test_auto_dt_is_below_the_smallest_limit_and_divides_the_frame():
    sim = Simulation(small_doublet())
    limit, term = sim.stable_dt()
    limits = {t.name: t.stable_dt(sim.state) for t in sim.terms}
    assert limit == min(limits.values()) and term.name in limits
    solid = sim.term("solid")
    # the P-wave speed, raised by the hourglass control's stiffness (forces.elastic.HOURGLASS_WAVE)
    c = math.sqrt((solid.lam[0] + 2 * solid.mu[0] + solid.kv[0]) * (1 + HOURGLASS_WAVE * solid.hg_beta[0])
                  / sim.state.rho0[0])
    assert solid.hg_beta[0] == 2.0
    assert limits["solid"] == pytest.approx(0.5 * sim.spacing / c)
    sim.advance_frame()
    assert sim.state.dt <= DT_SAFETY * limit * (1 + 1e-12)
    assert sim.time == pytest.approx(sim.frame_time)
    assert sim.frame_time == pytest.approx(10 * 0.01)


def test_solid_stable_step_shrinks_with_spacing():
    coarse = Simulation(small_doublet()).term("solid")
    fine_sim = Simulation(small_doublet(**{"spheroids.0.particles": 480, "spheroids.1.particles": 480}))
    coarse_sim = Simulation(small_doublet())
    ratio = fine_sim.term("solid").stable_dt(fine_sim.state) / coarse.stable_dt(coarse_sim.state)
    assert ratio == pytest.approx(fine_sim.spacing / coarse_sim.spacing)


def test_an_automatic_step_that_would_never_end_is_refused_by_check_and_run(tmp_path, capsys):
    # each parameter within its own bounds, yet a Lennard-Jones sigma of 1e-9 makes the stable step 1e-10:
    # 5e11 steps; check and run refuse it (exit 2, nothing written) naming solver.dt and the term
    sc = small_doublet(**{"interactions.lennard_jones.sigma": 1e-9, "solver.frames": 500})
    with pytest.raises(InputError, match=r'^solver\.dt: "auto" takes [0-9.e-]+, from the stable step .* of the '
                                         r"lennard_jones term .* allowed at most"):
        Simulation(sc)
    toml = tmp_path / "s.toml"
    toml.write_text(sc.to_toml())
    capsys.readouterr()
    assert main(["check", str(toml)]) == 2
    assert main(["run", str(toml), "--out", str(tmp_path / "run"), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "lennard_jones" in err and not (tmp_path / "run").exists()


def test_given_dt_above_the_limit_is_refused_naming_it(tmp_path, capsys):
    sim = Simulation(small_doublet())
    limit, term = sim.stable_dt()
    with pytest.raises(InputError, match=rf"^solver\.dt: .* above the stable step .* of the {term.name} term"):
        Simulation(small_doublet(**{"solver.dt": 1.5 * limit}))
    Simulation(small_doublet(**{"solver.dt": 0.9 * limit}))  # below: accepted
    toml = tmp_path / "s.toml"
    toml.write_text(small_doublet(**{"solver.dt": 2 * limit}).to_toml())
    assert main(["check", str(toml)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "solver.dt" in err[0] and term.name in err[0]


def test_nan_guard_stops_the_step_with_one_line():
    sim = Simulation(small_doublet())
    sim.step(1)
    sim.v[3, 1] = np.nan
    with pytest.raises(SimulationUnstable, match=r"^step 2 \(time .*\): non-finite velocities") as err:
        sim.step(1)
    assert "\n" not in str(err.value)


# ---- neo-Hookean law --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def nh_ball():
    pts, _ = sample_sphere(1.0, 300)
    vol = np.full(len(pts), 4.0 / 3.0 * np.pi / len(pts))
    return (MLSBody(pts, youngs=2.0, poisson=0.4, kv=1.0, vol=vol, law=NEO_HOOKEAN),
            MLSBody(pts, youngs=2.0, poisson=0.4, kv=1.0, vol=vol, law=ST_VENANT_KIRCHHOFF))


def test_neo_hookean_is_objective_and_matches_svk_at_small_strain(nh_ball):
    nh, svk = nh_ball
    rng = np.random.default_rng(3)
    q = random_rotation(rng)
    assert np.abs(nh.forces(nh.x0 @ q.T + 0.3)).max() < 1e-10  # rigid motion: no force
    strain = np.eye(3) + 1e-5 * rng.normal(size=(3, 3))
    x = nh.x0 @ strain.T
    f_nh, f_svk = nh.forces(x), svk.forces(x)
    assert np.abs(f_nh - f_svk).max() < 1e-3 * np.abs(f_svk).max()  # same linearisation


def test_neo_hookean_resists_compression_without_bound(nh_ball):
    nh, svk = nh_ball
    outer = np.linalg.norm(nh.x0, axis=1) > 0.7

    def inward_force(body, scale):  # net radial force on the outer shell under uniform compression
        f = body.forces(body.x0 * scale)
        r = body.x0[outer] / np.linalg.norm(body.x0[outer], axis=1)[:, None]
        return float(np.sum(f[outer] * r))

    nh_push = [inward_force(nh, s) for s in (0.9, 0.7, 0.5, 0.3)]
    svk_push = [inward_force(svk, s) for s in (0.9, 0.7, 0.5, 0.3)]
    assert all(b > a > 0 for a, b in zip(nh_push, nh_push[1:], strict=False))  # ever stronger outward push
    assert svk_push[-1] < max(svk_push)  # the paper's law softens as J -> 0


def test_free_sphere_keeps_volume_and_momentum_under_neo_hookean():
    sc = Scenario.default().with_overrides({"spheroids.0.particles": 200})
    raw = sc.data.copy()
    raw["spheroids"] = raw["spheroids"][:1]
    sim = Simulation(Scenario.from_dict(raw))
    sim.v[:] = 0.05 * (sim.x - sim.x.mean(0))  # breathing
    for _ in range(20):
        sim.advance_frame()
    p = (sim.m[:, None] * sim.v).sum(0)
    assert np.abs(p).max() < 1e-12
    assert sim.det_f.min() > 0.8 and np.isfinite(sim.x).all()


# ---- contact and the overlap measures ---------------------------------------------------------------------

def two_balls(distance, n=200):
    a, _ = sample_sphere(1.0, n)
    x = np.vstack([a - [distance / 2, 0, 0], a + [distance / 2, 0, 0]])
    group = np.repeat([0, 1], len(a))
    return np.ascontiguousarray(x), group


def test_contact_force_is_the_gradient_of_its_energy_and_conserves_momentum():
    x, group = two_balls(1.6, 100)
    n = len(x)
    vol = np.full(n, 4.0 / 3.0 * np.pi / 100)
    h = np.full(n, 0.75)
    k = np.full(n, 3.0)

    def energy_force(xx):
        start, index = neighbour_list(xx, 0.75, group, cross_only=True)
        c = other_colour(xx, vol, h, group, start, index)
        f = np.zeros_like(xx)
        return contact_forces(xx, vol, h, group, start, index, k, 0.4, c, f), f

    e, f = energy_force(x)
    assert e > 0
    assert np.abs(f.sum(0)).max() < 1e-10 * np.abs(f).max()
    torque = np.cross(x, f).sum(0)
    assert np.abs(torque).max() < 1e-10 * np.abs(f).max()
    rng = np.random.default_rng(1)
    dx = rng.normal(size=x.shape) * 1e-7
    e2, _ = energy_force(x + dx)
    assert e2 - e == pytest.approx(-np.sum(f * dx), rel=1e-3)


def test_overlap_measures_see_interpenetration_and_not_contact():
    sim = Simulation(small_doublet(**{"spheroids.0.particles": 200, "spheroids.1.particles": 200}))
    body, overlap = sim.overlap()
    assert overlap == 0.0 and body == pytest.approx(1.0)
    n0 = int(np.sum(sim.spheroid == 0))
    sim.x[n0:] = sim.x[:n0] + [1e-3, 0, 0]  # the second ball placed onto the first
    body, overlap = sim.overlap()
    assert overlap > 0.8 and body == pytest.approx(0.5, abs=0.1)
    sim.x[n0:] = sim.x[:n0] + [2.0, 0, 0]  # touching
    assert sim.overlap()[1] == 0.0
    m = sim.metrics()
    assert {"body_volume_ratio", "overlap_fraction", "dt"} <= set(m)


def mixed_marks(sim):
    """The particles :func:`beyond_contact_planes` marks in the simulation's current state."""
    st = sim.state
    start, index = neighbour_list(st.x, float(st.h.max()))
    return beyond_contact_planes(st.x, st.m, st.h, st.spheroid, st.group_first, st.group_last, start, index,
                                 0.5 * st.spacing)


@pytest.mark.parametrize("theta_deg", [10.0, 50.0, 85.0])
@pytest.mark.parametrize("jitter", [0.0, 0.3])
def test_mixing_measure_marks_nothing_at_a_clean_pressed_contact(theta_deg, jitter):
    # two halves of a doublet pressed to the sintering angle theta (one lattice across the neck at the
    # smallest clean spacing): the largest clean contact there is; its particle sets are split by the neck plane
    sim = Simulation(small_doublet(**{"spheroids.0.particles": 100, "spheroids.1.particles": 100}))
    half, _ = sample_pressed_half(1.0, math.radians(theta_deg), 100, jitter=jitter, rng=np.random.default_rng(2))
    sim.x[:100] = half * [-1.0, 1.0, 1.0]
    sim.x[100:] = half
    assert not mixed_marks(sim).any()
    if jitter == 0.0:  # and no particle's kernel is half filled by the other half: overlap_fraction 0
        assert sim.overlap()[1] == 0.0


def test_mixing_measure_sees_mixed_particle_sets_and_one_spheroid_inside_the_other():
    sim = Simulation(small_doublet(**{"spheroids.0.particles": 200, "spheroids.1.particles": 200}))
    ball, _ = sample_sphere(2.0 ** (1.0 / 3.0), 400)  # the volume of both spheroids
    order = np.random.default_rng(3).permutation(400)
    sim.x[:] = ball[order]  # one ball, its particles dealt at random to the two spheroids: mixed one by one
    # with coinciding sets every plane leaves about half of each on the wrong side, less the particles within
    # the tolerance band of half a spacing on either side of it (about 2 of the 8 layers across the ball)
    marked = np.mean(mixed_marks(sim))
    assert 0.3 < marked < 0.5
    assert sim.overlap()[1] >= marked
    n0 = 200
    sim.x[:] = sim.state.x0  # back to the rest doublet
    assert sim.overlap()[1] == 0.0
    sim.x[n0:] = 0.6 * (sim.x[:n0] - sim.x[:n0].mean(0)) + sim.x[:n0].mean(0)  # the second inside the first
    assert np.mean(mixed_marks(sim)) > 0.3 and sim.overlap()[1] > 0.3


def test_contact_keeps_the_default_doublet_one_body_without_overlap():
    sim = Simulation(small_doublet(**{"spheroids.0.particles": 100, "spheroids.1.particles": 100}))
    for _ in range(150):
        sim.advance_frame()
    m = sim.metrics()
    assert m["com_distance_0_1"] < 1.9  # they fused ...
    assert m["overlap_fraction"] <= 0.02 and m["body_volume_ratio"] >= 0.95  # ... without passing into each other


# ---- dissipation and drag ---------------------------------------------------------------------------------

def test_relative_damping_leaves_rigid_motion_and_damps_deformation():
    x, group = two_balls(3.0, 100)
    first, last = np.array([0, 100]), np.array([100, 200])
    m = np.linspace(1.0, 2.0, 200)
    w = np.array([0.3, -0.2, 0.5])
    v = np.cross(w, x - x[:100].mean(0)) + [0.1, 0.0, 0.2]
    v[100:] = np.cross(-w, x[100:] - x[100:].mean(0))
    v0 = v.copy()
    rng = np.random.default_rng(0)
    x = x + 0.0  # rigid velocities about the mass-weighted centres
    damp_relative_motion(x, v, m, first, last, 0.5)
    c0 = np.average(x[:100], axis=0, weights=m[:100])
    p_before = (m[:100, None] * v0[:100]).sum(0)
    p_after = (m[:100, None] * v[:100]).sum(0)
    assert np.allclose(p_before, p_after)
    l_before = np.cross(x[:100] - c0, m[:100, None] * v0[:100]).sum(0)
    l_after = np.cross(x[:100] - c0, m[:100, None] * v[:100]).sum(0)
    assert np.allclose(l_before, l_after)
    noise = rng.normal(size=v.shape) * 0.01
    v2 = v + noise
    damp_relative_motion(x, v2, m, first, last, 0.5)
    residual = v2 - v
    assert np.linalg.norm(residual) < 0.6 * np.linalg.norm(noise)


def test_hydrogel_drag_acts_on_the_centre_of_mass_only():
    x, group = two_balls(3.0, 100)
    m = np.ones(200)
    v = np.cross([0, 0, 1.0], x - np.repeat([x[:100].mean(0), x[100:].mean(0)], 100, axis=0)) + [0.2, 0, 0]
    spin = v - [0.2, 0, 0]
    implicit_drag(v, m, group.astype(np.int64), 2, np.full(200, 1.0), 1.0)
    assert np.allclose(v - spin, [0.1, 0, 0])  # V -> V / (1 + c dt), rotation untouched


def test_absolute_damping_is_still_available():
    sc = small_doublet(**{"medium.damping_mode": "absolute"})
    assert Simulation(sc).damping_mode == "absolute"


# ---- per-area interactions --------------------------------------------------------------------------------

def test_lennard_jones_and_links_scale_with_the_contact_area():
    over = {"interactions.links.enabled": True}
    coarse = Simulation(small_doublet(**over))
    fine = Simulation(small_doublet(**{"spheroids.0.particles": 480, "spheroids.1.particles": 480, **over}))
    r = fine.spacing / coarse.spacing
    assert fine.term("lennard_jones").epsilon / coarse.term("lennard_jones").epsilon == pytest.approx(r**2)
    assert fine.links.stiffness / coarse.links.stiffness == pytest.approx(r)
    col = Simulation(small_doublet(**{"interactions.collisions.enabled": True})).term("collisions")
    assert col.contact == pytest.approx((3 * np.median(coarse.vol) / (4 * np.pi)) ** (1 / 3))


def test_rigid_motions_over_several_work_items_and_thread_counts():
    """Groups larger than one work item of the per-group sums (integrate.GROUP_CHUNK): the rigid fit is the NumPy
    one (c, V, w = I^-1 L), rigid velocities are recovered exactly, and 1 and 2 threads give the same bits."""
    import numba

    from spherofuse.integrate import GROUP_CHUNK, rigid_motions

    rng = np.random.default_rng(8)
    sizes = np.array([GROUP_CHUNK * 2 + 17, 300, GROUP_CHUNK + 5])
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    last = np.cumsum(sizes)
    x = rng.normal(size=(sizes.sum(), 3)) * [1.0, 0.6, 0.3]
    m = rng.uniform(0.5, 2.0, len(x))
    omegas = rng.normal(size=(3, 3))
    vels = rng.normal(size=(3, 3))
    v = np.empty_like(x)
    for g in range(3):
        s = slice(first[g], last[g])
        c = np.average(x[s], axis=0, weights=m[s])
        v[s] = vels[g] + np.cross(omegas[g], x[s] - c)
    runs = []
    for threads in (1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        runs.append(rigid_motions(x, v, m, first, last))
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)
    c, vel, w = runs[0]
    np.testing.assert_allclose(vel, vels, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w, omegas, rtol=0, atol=1e-11)
    for g in range(3):
        s = slice(first[g], last[g])
        np.testing.assert_allclose(c[g], np.average(x[s], axis=0, weights=m[s]), rtol=0, atol=1e-13)
    v2 = v + 0.0
    damp_relative_motion(x, v2, m, first, last, 0.3)  # rigid motion alone: left as it is
    np.testing.assert_allclose(v2, v, rtol=0, atol=1e-11)
