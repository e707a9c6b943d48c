"""The tissue model: its scenario keys and derived units, its kernels' constants, conservation, a short run."""

import math

import numpy as np
import pytest
from test_kernels import radial_integral

from spherofuse.errors import InputError
from spherofuse.forces import tissue as T
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def tissue_dict(particles=150, gap=0.0, viscosity=1e5, surface_tension=5.0, radius=1.0, units=None, **tissue):
    return {
        "materials": {"tissue": {"model": "tissue", "surface_tension": surface_tension, "viscosity": viscosity}},
        "spheroids": [{"centre": [-radius - gap / 2, 0, 0], "radius": radius, "particles": particles,
                       "material": "tissue"},
                      {"centre": [radius + gap / 2, 0, 0], "radius": radius, "particles": particles,
                       "material": "tissue"}],
        "units": units or {"length_um": 118.0},
        "tissue": {"duration": 0.05, **tissue},
        "solver": {"frames": 2, "threads": 1},
    }


def test_time_and_stress_units_follow_from_tension_viscosity_and_length():
    sc = Scenario.from_dict(tissue_dict())
    u = sc.units
    # time unit η L / γ: 1e5 Pa s x 118e-6 m / 5e-3 N/m = 2360 s
    assert u["time_h"] == pytest.approx(1e5 * 118e-6 / 5e-3 / 3600.0, rel=1e-12)
    assert u["stress_pa"] == pytest.approx(5e-3 / 118e-6, rel=1e-12)
    again = Scenario.from_toml_string(sc.to_toml())  # the resolved file keeps the derived values and parses back
    assert again.data == sc.data
    assert not sc.interactions["pull"]["enabled"] and not sc.interactions["lennard_jones"]["enabled"]


@pytest.mark.parametrize("change, message", [
    (lambda d: d["materials"]["tissue"].pop("viscosity"), "materials.tissue.viscosity: required"),
    (lambda d: d["materials"]["tissue"].pop("surface_tension"), "materials.tissue.surface_tension: required"),
    (lambda d: d.pop("units"), "units.length_um: required for model 'tissue'"),
    (lambda d: d["units"].update(time_h=1.0), "units.time_h: derived for model 'tissue'"),
    (lambda d: d["tissue"].update(ohnesorge=0.5), "tissue.ohnesorge"),
])
def test_bad_tissue_input_names_the_key(change, message):
    d = tissue_dict()
    change(d)
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        Scenario.from_dict(d)


def test_kernel_and_flat_colour_profile():
    big_h = 0.7
    assert radial_integral(np.vectorize(lambda r, h: T.wendland(r, h)), big_h) == pytest.approx(1.0, rel=1e-6)
    r = np.linspace(0.0, big_h, 20001)
    wend = np.array([T.wendland(x, big_h) for x in r])
    dw = np.gradient(wend, r)
    assert np.allclose([T.wendland_grad(x, big_h) for x in r[100:-100]], dw[100:-100], atol=1e-4 * abs(dw).max())
    # colour at depth d inside a sharp flat surface: 1/2 at the surface, 1 a support deep; check against a
    # direct quadrature of the kernel over the filled half-space at one depth
    c, d = T.flat_colour_profile(big_h)
    assert c[0] == pytest.approx(0.5) and c[-1] == pytest.approx(1.0, abs=1e-6)
    depth = 0.3 * big_h
    rr = np.linspace(0, big_h, 801)[:, None]
    mu = np.linspace(-1, 1, 801)[None, :]  # cos of the angle to the inward normal
    w = np.array([T.wendland(x, big_h) for x in rr[:, 0]])[:, None]
    inside = (depth + rr * mu) > 0  # points of the ball that lie in the filled half-space
    direct = np.trapezoid(np.trapezoid(w * inside * 2 * np.pi * rr**2, mu[0], axis=1), rr[:, 0])
    assert np.interp(depth, d, c) == pytest.approx(direct, abs=2e-3)


def test_forces_conserve_momentum_and_angular_momentum():
    rng = np.random.default_rng(3)
    n = 300
    x = rng.uniform(-1, 1, (n, 3))
    v = rng.normal(size=(n, 3))
    vol0 = rng.uniform(0.5, 1.5, n) * 0.01
    rel = rng.uniform(0.98, 1.02, n)
    eta = rng.uniform(0.5, 2.0, n)
    from spherofuse.neighbors import neighbour_list

    big_h = 0.5
    start, index = neighbour_list(x, big_h)
    vol, p = np.zeros(n), np.zeros(n)
    T.tissue_state(vol0, rel, 50.0, vol, p)
    f, drho, vir = np.zeros((n, 3)), np.zeros(n), np.zeros(n)
    T.tissue_forces(x, v, rel, vol, p, eta, start, index, big_h, f, drho, np.zeros((n, 3)), np.zeros(n), vir,
                    *near_arrays(start, index))
    scale = np.abs(f).max()
    assert np.abs(f.sum(axis=0)).max() < 1e-10 * scale * n
    assert np.abs(np.cross(x, f).sum(axis=0)).max() < 1e-10 * scale * n


def random_particles(seed, n):
    """Random positions in a cube, velocities, and the volumes and pressures of densities within 2 % of rest."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 3))
    v = rng.normal(size=(n, 3))
    vol, p = np.zeros(n), np.zeros(n)
    rel = rng.uniform(0.98, 1.02, n)
    T.tissue_state(rng.uniform(0.5, 1.5, n) * 0.01, rel, 50.0, vol, p)
    return x, v, vol, p, rel


def near_arrays(start, index):
    """Empty outputs for the pairs within the support (``near``, ``weight``, ``count``) of a neighbour list."""
    return np.full(len(index), -1, np.int64), np.full(len(index), np.nan), np.full(len(start) - 1, -1, np.int64)


def test_the_pairs_within_the_support_are_the_exact_list_and_the_same_from_both_kernels():
    """From a list with a skin (pairs within 1.3 H), ``tissue_forces`` and ``near_pairs`` keep exactly the pairs of
    the list within H (in its order), with the weight V_j W'(r)/r (the two to rounding: their fused multiply-adds
    may differ); the forces are those of the exact list."""
    from spherofuse.forces.tissue_stress import near_pairs
    from spherofuse.neighbors import neighbour_list

    n = 400
    x, v, vol, p, rel = random_particles(11, n)
    big_h = 0.4
    start, index = neighbour_list(x, 1.3 * big_h)
    exact_start, exact_index = neighbour_list(x, big_h)
    f, drho, grad_c, col, vir = np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros(n), np.zeros(n)
    fused = near_arrays(start, index)
    T.tissue_forces(x, v, rel, vol, p, np.ones(n), start, index, big_h, f, drho, grad_c, col, vir, *fused, True)
    alone = near_arrays(start, index)
    near_pairs(x, vol, start, index, big_h, *alone)
    near, weight, count = fused
    assert np.array_equal(count, alone[2]) and count.sum() < 0.7 * len(index)  # the skin holds pairs to skip
    for i in range(n):
        row = slice(start[i], start[i] + count[i])
        assert np.array_equal(near[row], exact_index[exact_start[i]:exact_start[i + 1]])
        assert np.array_equal(near[row], alone[0][row])
        # near r = H the weight is a difference 1 - r/H: rounding there is relative to the largest weight
        assert np.abs(weight[row] - alone[1][row]).max() < 1e-14 * np.abs(weight[row]).max()
        r = np.linalg.norm(x[i] - x[near[row]], axis=1)
        q = r / big_h
        want = vol[near[row]] * -20.0 * (21.0 / (2.0 * math.pi)) / big_h**5 * (1.0 - q) ** 3
        assert np.abs(weight[row] - want).max() < 1e-12 * np.abs(want).max()
    # the same forces and colour gradient as from the exact list
    f2, grad_c2 = np.zeros((n, 3)), np.zeros((n, 3))
    T.tissue_forces(x, v, rel, vol, p, np.ones(n), exact_start, exact_index, big_h, f2, np.zeros(n), grad_c2,
                    np.zeros(n), np.zeros(n), *near_arrays(exact_start, exact_index), True)
    assert np.array_equal(f, f2) and np.array_equal(grad_c, grad_c2)


def test_the_models_pairs_within_the_support_follow_its_verlet_list_as_it_grows_and_shrinks():
    """TissueModel keeps its pairs within the support right across rebuilds of its Verlet list, the list growing
    (compressed) and shrinking (stretched: the arrays keep their capacity): the rows equal ``near_pairs``' of the
    list of the moment, and the forces those of a model built at that state; too short arrays are refused."""
    from spherofuse.forces.tissue_stress import near_pairs

    sim = Simulation(Scenario.from_dict(tissue_dict(particles=150)))
    model = sim.term("tissue").model
    x0, v = model._local(sim.state.x).copy(), np.random.default_rng(3).normal(size=(model.n, 3))
    sizes = []
    for scale in (0.95, 1.3, 1.0):
        x = x0 * scale
        force = model.compute(x, v).copy()
        start, index = model.pairs.start, model.pairs.index
        sizes.append(len(index))
        assert len(model.near) >= len(index)
        want = np.zeros(len(index), np.int64), np.zeros(len(index)), np.zeros(model.n, np.int64)
        near_pairs(x, model._volume, start, index, model.big_h, *want)
        assert np.array_equal(model.near_count, want[2])
        for i in range(model.n):
            row = slice(start[i], start[i] + want[2][i])
            assert np.array_equal(model.near[row], want[0][row])
        fresh = Simulation(Scenario.from_dict(tissue_dict(particles=150))).term("tissue").model
        fresh.colour_bulk = model.colour_bulk  # set by a model's first call, from its rest state
        assert np.array_equal(fresh.compute(x, v), force)
    assert sizes[0] > sizes[1] < sizes[2] and len(model.near) == max(sizes)
    with pytest.raises(ValueError, match="len\\(index\\)"):
        near_pairs(x0, model._volume, model.pairs.start, model.pairs.index, model.big_h, np.zeros(1, np.int64),
                   np.zeros(1), np.zeros(model.n, np.int64))


def test_uniform_viscosity_path_and_surface_normals_match_their_general_forms():
    """``uniform_eta`` (the harmonic mean skipped) gives the general path's forces to rounding; the normals of
    :func:`surface_normals` are -grad c / |grad c| above the threshold and zero rows below it."""
    from spherofuse.neighbors import neighbour_list

    n = 300
    x, v, vol, p, rel = random_particles(5, n)
    big_h = 0.5
    start, index = neighbour_list(x, big_h)
    eta = np.full(n, 1.7)
    out = []
    for uniform in (False, True):
        f, drho, grad_c, col, vir = np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros(n), np.zeros(n)
        T.tissue_forces(x, v, rel, vol, p, eta, start, index, big_h, f, drho, grad_c, col, vir,
                        *near_arrays(start, index), uniform)
        out.append((f, drho, grad_c, col, vir))
    for general, fast in zip(*out, strict=True):
        assert np.allclose(fast, general, rtol=1e-12, atol=1e-14 * np.abs(general).max())
    grad_c = out[0][2]
    threshold = float(np.median(np.linalg.norm(grad_c, axis=1)))  # half the particles have a normal
    normal = np.full((n, 3), np.nan)
    T.surface_normals(grad_c, threshold, normal)
    g = np.linalg.norm(grad_c, axis=1)
    has = g >= threshold
    assert 0 < has.sum() < n
    assert np.allclose(normal[has], -grad_c[has] / g[has, None], rtol=1e-14)
    assert np.array_equal(normal[~has], np.zeros(((~has).sum(), 3)))


def test_short_run_keeps_volume_and_time_h_scales_with_viscosity(tmp_path):
    sc = Scenario.from_dict(tissue_dict(particles=120))
    sim = Simulation(sc)
    term = sim.term("tissue")
    assert sim.state.dt <= 0.5 * term.model.dt_stable * (1 + 1e-12)  # solver.dt = "auto": half the limit
    assert sim.frame_time * 2 == pytest.approx(0.05 * 1.0)
    sim.advance_frame()
    sim.advance_frame()
    assert np.isfinite(sim.x).all()
    assert sim.volume_ratio(0) == pytest.approx(1.0, abs=0.01)
    # a neck forms: particles of the two spheroids within one spacing at the contact
    gap = np.abs(sim.x[:, 0]).min()
    assert gap < sim.spacing
    slow = Scenario.from_dict(tissue_dict(particles=120, viscosity=2e5))
    assert slow.units["time_h"] == pytest.approx(2 * sc.units["time_h"])
    assert Simulation(slow).state.dt == pytest.approx(sim.state.dt)  # same simulation, twice the hours


def test_run_folder_reports_time_in_hours(tmp_path):
    import pandas as pd

    sc = Scenario.from_dict(tissue_dict(particles=60))
    out = Simulation(sc).run(tmp_path / "run", progress=False)
    table = pd.read_csv(out / "metrics.csv")
    assert np.allclose(table["time_h"], table["time"] * sc.units["time_h"])
    assert table["time"].iloc[-1] == pytest.approx(0.05)
    assert "tissue:" in (out / "run.log").read_text()
    assert math.isclose(Scenario.from_toml(out / "scenario.toml").units["time_h"], sc.units["time_h"])


def test_stokes_scaling_doubling_the_radius_doubles_the_time():
    """A doublet of radius 2 is the radius-1 doublet with lengths x 2 at times x 2 (every term scales)."""
    runs = []
    for radius in (1.0, 2.0):
        d = tissue_dict(particles=80, radius=radius)
        d["tissue"]["duration"] = 0.02
        sim = Simulation(Scenario.from_dict(d))
        assert sim.term("tissue").tau == pytest.approx(radius)
        sim.advance_frame()
        sim.advance_frame()
        runs.append((sim.x / radius, sim.time / radius))
    (x1, t1), (x2, t2) = runs
    assert t2 == pytest.approx(t1)
    assert np.allclose(x1, x2, atol=1e-9)


def test_surface_force_correction_removes_net_force_and_torque_only():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(400, 3)) + np.array([3.0, -1.0, 0.5])
    vol = rng.uniform(0.5, 1.5, 400)
    f = rng.normal(size=(400, 3))
    g = T.remove_net_force_and_torque(x, vol, f)
    c = (vol[:, None] * x).sum(axis=0) / vol.sum()
    assert np.abs(g.sum(axis=0)).max() < 1e-10
    assert np.abs(np.cross(x - c, g).sum(axis=0)).max() < 1e-10
    assert np.abs(np.cross(x, g).sum(axis=0)).max() < 1e-9  # no net force: the torque about any point is zero
    # a force field without net force or torque is left as it is
    assert np.allclose(T.remove_net_force_and_torque(x, vol, g), g, atol=1e-12)
