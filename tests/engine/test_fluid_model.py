"""Fluid-based model (paper §2.2, algorithm 2): rest state, conservation, pressure, volume, mixed materials,
objectivity, angular momentum, plastic flow and the step limits (issue 11)."""

import re

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from spherofuse.errors import InputError
from spherofuse.forces.fluid import FluidModel, fluid_density
from spherofuse.neighbors import neighbour_list
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def single(model="fluid", particles=120, **material):
    mat = {"model": model, "youngs_modulus": 1.0, "poisson_ratio": 0.45, "stiffness": 1.0, "viscosity": 0.5}
    mat.update(material)
    return Simulation(Scenario.from_dict({
        "materials": {"c": mat},
        "spheroids": [{"centre": [0.3, -0.2, 0.1], "radius": 1.0, "particles": particles, "material": "c"}],
        # the solid's squeeze below is calibrated at the paper's step and damping; the fluid takes the stable
        # step of its own sound speed and viscous limit (0.01 is above the latter for these materials)
        "solver": {"dt": 0.01 if model == "solid" else "auto"}, "medium": {"damping_mode": "absolute"},
    }))


def doublet(model0="fluid", model1="fluid", **overrides):
    d = Scenario.default().to_dict()
    d["materials"] = {"a": {"model": model0, "youngs_modulus": 3.0, "viscosity": 0.5},
                      "b": {"model": model1, "youngs_modulus": 3.0, "viscosity": 0.5}}
    d["spheroids"][0].update(material="a", particles=60)
    d["spheroids"][1].update(material="b", particles=60)
    return Scenario.from_dict(d).with_overrides(overrides) if overrides else Scenario.from_dict(d)


def com(sim):
    return (sim.m[:, None] * sim.x).sum(0) / sim.m.sum()


def test_sphere_sampled_at_rest_has_zero_pressure_and_force():
    # the paper's own-rest-density reference: p = 0 exactly at rest, surface included
    sim = single(pressure_reference="own_rest")
    f = sim.compute_forces()
    assert np.abs(sim.fluid.p).max() < 1e-12
    assert np.abs(f).max() < 1e-12
    sim.step(300)
    assert np.abs(sim.x - sim.x0).max() < 1e-10


def test_free_surface_sphere_starts_nearly_free_of_pressure_and_stays_put():
    # the default free-surface reference: no tension at rest, a few bulk particles above the calibration
    # quantile push slightly; measured: max |x - x0| 0.6 % of the radius after 300 steps
    sim = single()
    sim.compute_forces()
    fl = sim.fluid
    assert fl.p.min() >= 0.0 and fl.p.max() < 0.1 * fl.k.max() * fl.rho0.max()
    sim.step(300)
    assert np.abs(sim.x - sim.x0).max() < 0.02


def test_perturbed_fluid_spheroid_stays_put_and_keeps_its_volume():
    sim = single()
    rng = np.random.default_rng(3)
    sim.v[:] = rng.normal(scale=0.02, size=sim.v.shape)
    sim.v -= (sim.m[:, None] * sim.v).sum(0) / sim.m.sum()  # zero total momentum
    c0 = com(sim)
    v0 = ConvexHull(sim.x0).volume
    ke0 = sim.metrics()["kinetic_energy"]
    sim.step(800)
    # no drift of the centre of mass: the fluid forces sum to zero (1e-12 is far below the 0.02 x 8 = 0.16
    # a particle travels at the initial speed)
    assert np.linalg.norm(com(sim) - c0) < 1e-12
    m = sim.metrics()
    assert m["kinetic_energy"] < 0.05 * ke0  # damping and viscosity calm it down
    # volume within a few percent, by the particle hull and by det F_e (measured: within 1.5 %)
    assert ConvexHull(sim.x).volume / v0 == pytest.approx(1.0, abs=0.04)
    assert m["volume_ratio_0"] == pytest.approx(1.0, abs=0.04)


def test_fluid_forces_conserve_momentum_and_viscosity_acts_on_relative_velocity():
    sim = single(viscosity=2.0)
    rng = np.random.default_rng(0)
    sim.x += rng.normal(scale=0.04, size=sim.x.shape)
    sim.v[:] = rng.normal(scale=0.1, size=sim.v.shape)
    f = sim.compute_forces()
    scale = np.abs(f).sum()
    assert scale > 1e-3
    np.testing.assert_allclose(f.sum(0), 0.0, atol=1e-13 * scale)
    # viscosity alone (no pressure, no shear modulus): a uniform velocity gives no force, a random one
    # gives forces that sum to zero and dissipate energy (sum f.v < 0)
    fl = sim.fluid
    fl.k[:] = 1e-300
    fl.mu[:] = 0.0
    sim.v[:] = [0.3, -0.1, 0.2]
    assert np.abs(sim.compute_forces()).max() < 1e-12
    sim.v[:] = rng.normal(scale=0.1, size=sim.v.shape)
    f = sim.compute_forces()
    np.testing.assert_allclose(f.sum(0), 0.0, atol=1e-13 * np.abs(f).sum())
    assert np.sum(f * sim.v) < 0.0


def test_compressed_fluid_pushes_outward():
    sim = single()
    c = sim.x0.mean(0)
    sim.x[:] = c + 0.95 * (sim.x0 - c)  # uniform 5 % compression (positions set: det F_e stays 1)
    f = sim.compute_forces()
    assert (sim.fluid.p >= 0).all() and (sim.fluid.p > 0).any()  # bulk particles read the compression
    radial = np.einsum("ij,ij->i", f, sim.x - c)
    assert radial.sum() > 0


def test_compressed_flow_raises_pressure_at_the_surface_too():
    # a uniform inward flow: the surface particles' kernels are cut (their SPH sum under-reads), but det F_e
    # from the corrected velocity gradient reads the compression there too
    sim = single()
    fl = sim.fluid
    c = sim.x0.mean(0)
    steps = int(round(0.2 / sim.state.dt))
    for _ in range(steps):  # prescribed flow v = -0.1 (x - c) for t = 0.2: volume 0.94
        sim.v[:] = -0.1 * (sim.x - c)
        fl.compute(sim.x, sim.v, sim.state.dt, np.zeros_like(sim.x))
        fl.commit()
        sim.x += sim.state.dt * sim.v
    fl.compute(sim.x, 0 * sim.v, sim.state.dt, np.zeros_like(sim.x))
    surface = np.linalg.norm(sim.x0 - c, axis=1) > 0.8
    assert (fl.p[surface] > 0.9 * fl.k[surface] * (np.exp(3 * 0.1 * steps * sim.state.dt) - 1)).all()


def test_pressure_depends_on_positions_not_labels():
    # swap a centre and a surface particle of equal mass: their pressures swap (issue 11: the own-rest
    # reference gave pressures up to 43 % of k rho0 after such a swap)
    sim = single(particles=400)
    c = sim.x0.mean(0)
    sim.x[:] = c + 0.97 * (sim.x0 - c)  # compressed a little, so the bulk pressure is not zero
    fl = sim.fluid
    fl.compute(sim.x, sim.v, sim.state.dt, np.zeros_like(sim.x))
    p_before = fl.p.copy()
    r = np.linalg.norm(sim.x0 - c, axis=1)
    centre, surface = int(np.argmin(r)), int(np.argmax(r))
    assert sim.m[centre] == sim.m[surface] and p_before[centre] > 0.01 and p_before[surface] == 0.0
    sim.x[[centre, surface]] = sim.x[[surface, centre]]
    fl.compute(sim.x, sim.v, sim.state.dt, np.zeros_like(sim.x))
    assert fl.p[centre] == pytest.approx(p_before[surface], abs=1e-12)
    assert fl.p[surface] == pytest.approx(p_before[centre], rel=1e-12)
    others = np.setdiff1d(np.arange(sim.n), [centre, surface])
    np.testing.assert_allclose(fl.p[others], p_before[others], rtol=1e-12, atol=1e-12)


def test_bulk_modulus_defaults_well_above_the_shear_modulus():
    sim = single(stiffness="auto")
    fl = sim.fluid
    bulk = fl.k * fl.rho0
    np.testing.assert_allclose(bulk, 1.0 / (3 * (1 - 2 * 0.45)))  # E / (3 (1 - 2 nu)), E = 1
    assert (bulk > 9 * fl.mu).all()  # K / mu = 2 (1 + nu) / (3 (1 - 2 nu)) = 9.7 at nu = 0.45


def test_rest_density_matches_neighbour_list_density():
    sim = single()
    fl = sim.fluid
    start, index = neighbour_list(sim.x0, fl.radius)
    rho = fluid_density(sim.x0, fl.m, fl.h, start, index)
    np.testing.assert_allclose(rho, fl.rho_rest, rtol=1e-12)
    assert isinstance(fl, FluidModel) and fl.n == sim.n


def squeeze_and_release(sim, steps_on=1500, steps_off=3000):
    """Squeeze toward the mid-plane z = z_com with f_z = -0.5 m (z - z_com), then release; hull volumes."""
    v0 = ConvexHull(sim.x).volume
    original = sim.compute_forces
    state = {"on": True}

    def forces():
        f = original()
        if state["on"]:
            z = sim.x[:, 2] - com(sim)[2]
            f[:, 2] -= 0.5 * sim.m * z
        return f

    sim.compute_forces = forces
    sim.step(steps_on)
    squeezed = ConvexHull(sim.x).volume / v0
    state["on"] = False
    sim.step(steps_off)
    return squeezed, ConvexHull(sim.x).volume / v0


def test_squeezed_fluid_keeps_its_volume_and_its_new_shape():
    # measured: solid 0.91 squeezed -> 0.98 released; fluid 0.97 -> 1.01 (its bulk modulus, ten times the
    # shear modulus, resists the squeeze), and it stays flattened to 0.41 of its width: plastic flow changed
    # its shape, the pressure kept its volume (the own-rest reference lost 9 %)
    # the solid uses the paper's law here: with the neo-Hookean default at this plastic limit its
    # convex hull grows to 1.36 on release (an open defect, docs/solid-model.md)
    solid = single("solid", plastic_limit=0.9, law="st_venant_kirchhoff")
    fluid = single("fluid", plastic_limit=0.9)
    s_sq, s_end = squeeze_and_release(solid)
    f_sq, f_end = squeeze_and_release(fluid)
    assert s_sq < 0.95 and f_sq < 0.99  # both were compressed
    assert s_end == pytest.approx(1.0, abs=0.03)  # the volume term restores the solid's volume
    assert f_end == pytest.approx(1.0, abs=0.03)  # the fluid's pressure restores its volume too
    assert np.ptp(fluid.x[:, 2]) < 0.6 * np.ptp(fluid.x[:, 0])  # but it stays flattened


@pytest.mark.parametrize("models", [("fluid", "fluid"), ("solid", "fluid")])
def test_doublets_fuse_and_conserve_momentum(models):
    sc = doublet(*models, **{"medium.damping": 0.0, "interactions.collisions.enabled": True})
    sim = Simulation(sc)
    assert sim.spheroid_table["model"] == list(models)
    d0 = sim.metrics()["com_distance_0_1"]
    sim.step(1500)
    m = sim.metrics()
    assert m["com_distance_0_1"] < 0.9 * d0  # attraction (pull + LJ) acts across the two models
    p = (sim.m[:, None] * sim.v).sum(0)
    np.testing.assert_allclose(p, 0.0, atol=1e-12 * (sim.m[:, None] * np.abs(sim.v)).sum() * 1500)
    assert np.isfinite(sim.x).all()


def test_too_large_fluid_step_is_refused_naming_the_limit(tmp_path):
    # dt = 0.5 used to blow up at run time; the stable step of the active terms now refuses it up front
    sc = doublet(**{"solver.dt": 0.5, "solver.frames": 20, "solver.steps_per_frame": 5})
    with pytest.raises(InputError, match=r"^solver\.dt: 0\.5 is above the stable step [0-9.e-]+ of the \w+ term"):
        Simulation(sc).run(tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("material, limit", [({"stiffness": 400.0, "viscosity": 0.01}, "sound-speed (CFL) limit"),
                                             ({"viscosity": 50.0}, "explicit viscous limit")])
def test_a_refused_fluid_step_names_the_fluid_limit_it_breaks(material, limit):
    # the fluid has two limits (sound speed, viscosity): the refusal names the tighter one, as the unstable-run
    # messages do
    sets = {f"materials.{m}.{k}": v for m in ("a", "b") for k, v in material.items()}
    dt, term = Simulation(doublet(**sets)).stable_dt()
    assert term.name == "fluid"
    with pytest.raises(InputError, match=rf"above the stable step .* of the fluid term \({re.escape(limit)}"):
        Simulation(doublet(**sets, **{"solver.dt": 2.0 * dt}))


def test_per_step_neighbourhoods_match_brute_force():
    sim = Simulation(doublet())
    fl = sim.fluid
    sim.step(800)  # the spheroids have deformed and come into contact
    fl.compute(sim.x, sim.v, sim.state.dt, np.zeros_like(sim.x))
    d = np.linalg.norm(sim.x[:, None] - sim.x[None], axis=-1)
    hij = 0.5 * (fl.h[:, None] + fl.h[None])
    want = (d < hij) & ~np.eye(fl.n, dtype=bool)  # neighbours of any spheroid (issue 11: one body at contact)
    assert (want & (fl.group[:, None] != fl.group[None])).any()  # the two spheroids do touch
    for i in range(fl.n):
        row = fl.neighbours(i)
        assert len(row) == want[i].sum() and set(row.tolist()) == set(np.flatnonzero(want[i]).tolist())


def fluid_term(sim):
    return next(t for t in sim.terms if t.name == "fluid")


def test_rigidly_spinning_spheroid_keeps_det_fe_one_and_no_stress():
    # prescribed rigid rotation (omega = 1 about z, 1,000 steps to t = 10): the midpoint update of F_e is
    # objective; the forward update (I + dt L) F_e gave det F_e = 1.105 by t = 10 (issue 11)
    sim = single(particles=400)
    fl = sim.fluid
    c = sim.x0.mean(0)
    w = np.array([0.0, 0.0, 1.0])
    dt = sim.state.dt
    for step in range(1000):
        angle = step * dt
        rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
        x = c + (sim.x0 - c) @ rot.T
        v = np.cross(w, x - c)
        fl.compute(x, v, dt, np.zeros_like(x))
        fl.commit()
    assert np.abs(fl.det - 1.0).max() < 1e-9
    fe = fl.fe.reshape(-1, 3, 3)
    np.testing.assert_allclose(fe @ fe.transpose(0, 2, 1), np.broadcast_to(np.eye(3), fe.shape), atol=1e-9)
    assert fl.plastic_norm.max() < 1e-9


def test_undamped_spinning_fluid_doublet_keeps_its_angular_momentum():
    sc = doublet(**{"medium.damping": 0.0})
    sim = Simulation(sc)
    c = com(sim)
    sim.v[:] = np.cross([0.0, 0.0, 0.05], sim.x - c)  # rigid spin about the doublet's centre of mass

    def angular_momentum():
        return (sim.m[:, None] * np.cross(sim.x - com(sim), sim.v)).sum(0)

    l0 = angular_momentum()
    sim.step(3000)
    assert sim.metrics()["com_distance_0_1"] < 0.95 * np.linalg.norm(sim.x0[:60].mean(0) - sim.x0[60:].mean(0))
    assert np.linalg.norm(angular_momentum() - l0) < 1e-3 * np.linalg.norm(l0)


def shear_stress(plastic_law, strain):
    """Steady simple shear v_x = rate z of a fluid spheroid, prescribed to ``strain``: the mean shear stress."""
    sim = single(particles=400, plastic_law=plastic_law, plastic_limit=0.1, elastic_limit=0.02)
    fl = sim.fluid
    rate = 0.5
    x = sim.x0.copy()
    v = np.zeros_like(x)
    dt = sim.state.dt
    for _ in range(int(round(strain / (rate * dt)))):
        v[:, 0] = rate * (x[:, 2] - x[:, 2].mean())
        fl.compute(x, v, dt, np.zeros_like(x))
        fl.commit()
        x = x + dt * v
    inner = np.linalg.norm(sim.x0 - sim.x0.mean(0), axis=1) < 0.6
    return float(np.median(fl.stress_norm[inner]))


def test_steady_shear_relaxes_under_the_default_plastic_law():
    # Maxwell-like (no cap): the stress stays at the yield level as the shear goes 0.1 -> 2; the paper's capped
    # law stores all further shear elastically (issue 11: 0.04 -> 3.7)
    assert shear_stress("maxwell", 2.0) < 1.5 * shear_stress("maxwell", 0.1)
    assert shear_stress("capped", 2.0) > 5 * shear_stress("capped", 0.1)


def test_stable_dt_from_sound_speed_and_viscosity():
    sim = single(particles=400, viscosity=1.0)
    term = fluid_term(sim)
    fl = sim.fluid
    limits = term.step_limits(sim.state)
    h = fl.h.min()
    wave = np.sqrt(fl.k[0] + 4 / 3 * fl.mu[0] / fl.rho0[0])
    assert limits["sound"] == pytest.approx(0.4 * h / wave)
    assert limits["viscous"] == pytest.approx(0.0125 * h * h * fl.rho0[0] / 1.0)
    assert term.stable_dt(sim.state) == min(limits.values())


def test_fluid_spheroid_of_1600_particles_at_rest_runs_with_the_stable_dt():
    # issue 11: at dt = 0.01 it blew up at t = 0.5 (dt above the viscous limit); run to t = 1
    probe = single(particles=1600, viscosity=1.0, youngs_modulus=3.0)
    dt = fluid_term(probe).stable_dt(probe.state)
    d = probe.scenario.to_dict()
    d["solver"]["dt"] = dt
    sim = Simulation(Scenario.from_dict(d))
    sim.step(int(1.0 / dt) + 1)
    assert np.isfinite(sim.x).all()
    assert np.abs(sim.x - sim.x0).max() < 0.05
