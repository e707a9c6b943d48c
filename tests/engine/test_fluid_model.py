"""Fluid-based model (paper §2.2, algorithm 2): rest state, conservation, pressure, volume, mixed materials."""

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
        # the squeeze below is calibrated at the paper's step and damping
        "solver": {"dt": 0.01}, "medium": {"damping_mode": "absolute"},
    }))


def doublet(model0="fluid", model1="fluid", **overrides):
    d = Scenario.default().to_dict()
    d["materials"] = {"a": {"model": model0, "youngs_modulus": 3.0}, "b": {"model": model1, "youngs_modulus": 3.0}}
    d["spheroids"][0].update(material="a", particles=60)
    d["spheroids"][1].update(material="b", particles=60)
    return Scenario.from_dict(d).with_overrides(overrides) if overrides else Scenario.from_dict(d)


def com(sim):
    return (sim.m[:, None] * sim.x).sum(0) / sim.m.sum()


def test_sphere_sampled_at_rest_has_zero_pressure_and_force():
    sim = single()
    f = sim.compute_forces()
    assert np.abs(sim.fluid.p).max() < 1e-12  # own rest-density reference: p = 0 at rest, surface included
    assert np.abs(f).max() < 1e-12
    sim.step(300)
    assert np.abs(sim.x - sim.x0).max() < 1e-10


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
    sim.x[:] = c + 0.95 * (sim.x0 - c)  # uniform 5 % compression
    f = sim.compute_forces()
    assert (sim.fluid.p > 0).mean() > 0.95  # p = k (rho - rho0) > 0 (eq. 8)
    radial = np.einsum("ij,ij->i", f, sim.x - c)
    assert radial.sum() > 0 and (radial > 0).mean() > 0.7


def test_rest_density_matches_neighbour_list_density():
    sim = single()
    fl = sim.fluid
    start, index = neighbour_list(sim.x0, fl.radius)
    rho = fluid_density(sim.x0, fl.m, fl.h, fl.group, start, index)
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


def test_fluid_changes_volume_permanently_solid_does_not():
    # measured: solid 0.91 squeezed -> 0.98 released; fluid 0.89 -> 0.91 (stays flattened and smaller)
    # the paper's law: with the neo-Hookean default at this plastic limit the squeezed solid's convex hull grows
    # to 1.36 (its MLS volume stays 0.999: the surface roughens) -- an open defect, see docs/solid-model.md
    solid = single("solid", plastic_limit=0.9, law="st_venant_kirchhoff")
    fluid = single("fluid", plastic_limit=0.9)
    s_sq, s_end = squeeze_and_release(solid)
    f_sq, f_end = squeeze_and_release(fluid)
    assert s_sq < 0.95 and f_sq < 0.95  # both were compressed
    assert s_end == pytest.approx(1.0, abs=0.03)  # the volume term restores the solid's volume
    assert abs(f_end - 1.0) > 0.05  # the fluid's changed for good
    assert abs(fluid.metrics()["volume_ratio_0"] - 1.0) > 0.05  # det F_e agrees with the hull
    assert np.ptp(fluid.x[:, 2]) < 0.6 * np.ptp(fluid.x[:, 0])  # and it stays flattened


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


def test_per_step_neighbourhoods_match_brute_force():
    sim = Simulation(doublet())
    fl = sim.fluid
    sim.step(800)  # the spheroids have deformed and come into contact
    fl.compute(sim.x, sim.v, sim.state.dt, np.zeros_like(sim.x))
    d = np.linalg.norm(sim.x[:, None] - sim.x[None], axis=-1)
    hij = 0.5 * (fl.h[:, None] + fl.h[None])
    want = (d < hij) & (fl.group[:, None] == fl.group[None]) & ~np.eye(fl.n, dtype=bool)
    for i in range(fl.n):
        row = fl.neighbours(i)
        assert len(row) == want[i].sum() and set(row.tolist()) == set(np.flatnonzero(want[i]).tolist())
