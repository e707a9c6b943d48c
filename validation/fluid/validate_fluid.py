"""Validation of the fluid model (issue 11): one body at contact, angular momentum, objectivity, the step limit.

Four cases, each measured and plotted to ``fluid_validation.png`` (numbers to stdout, copied into results.md):

1. *Fusion of two touching fluid spheroids* (the default doublet with a fluid material, 400 particles per
   spheroid, dt = 0.9 x ``stable_dt``): the fused body's volume (splashsurf mesh of all particles via
   ``spherofuse.surface.particles``, relative to the first frame) and the fraction of particles inside the other
   spheroid.  A particle counts as inside when at least 9 of its 12 nearest neighbours belong to the other
   spheroid: across a flat interface between two packings a particle has at most about half of its nearest
   neighbours on the other side, while a particle that has passed into the other packing has nearly all of
   them there.  The convex hull of the other spheroid's particles is also reported; it over-counts (the hull
   of one half of a fused doublet spans the concave neck, where the other half's particles legitimately are).
2. *Undamped spinning fluid doublet* (60 particles per spheroid, spin 0.05 about the doublet's axis normal,
   pull and Lennard-Jones on, 3,000 steps): |L(t) - L(0)| / |L(0)|.
3. *Rigidly spinning fluid spheroid* (400 particles, prescribed rotation omega = 1 for t = 10): max |det F_e - 1|.
4. *A fluid spheroid of 1,600 particles at rest* with the automatic step (``stable_dt``) to t = 2: the largest
   displacement (at dt = 0.01 it blew up at t = 0.5 before issue 11).

Usage::

    .venv/bin/python validation/fluid/validate_fluid.py [--fusion-time 40] [--out validation/fluid]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation
from spherofuse.surface.mesh import volume_area
from spherofuse.surface.particles import particle_radius, reconstruct_particles

#: a particle is inside the other spheroid when at least this many of its NEIGHBOURS nearest neighbours are
INSIDE_MAJORITY, NEIGHBOURS = 9, 12


def fluid_term(sim):
    return next(t for t in sim.terms if t.name == "fluid")


def with_stable_dt(d: dict, fraction: float = 0.9) -> Simulation:
    """A simulation of scenario dict ``d`` at ``fraction`` of the fluid's stable step (measured at rest)."""
    probe = Simulation(Scenario.from_dict(d))
    d.setdefault("solver", {})["dt"] = fraction * fluid_term(probe).stable_dt(probe.state)
    return Simulation(Scenario.from_dict(d))


def body_volume(x: np.ndarray, spacing: float) -> float:
    r = particle_radius(spacing)
    return volume_area(reconstruct_particles(x, r, 0.5 * r))[0]


def inside_fractions(x: np.ndarray, group: np.ndarray) -> tuple[float, float]:
    """(neighbour-majority fraction, convex-hull fraction) of particles inside the other spheroid."""
    _, nearest = cKDTree(x).query(x, NEIGHBOURS + 1)
    other = (group[nearest[:, 1:]] != group[:, None]).sum(1)
    majority = float((other >= INSIDE_MAJORITY).mean())
    hull = 0
    for s in (0, 1):
        hull += int((Delaunay(x[group == 1 - s]).find_simplex(x[group == s]) >= 0).sum())
    return majority, hull / len(x)


def fusion(total_time: float, particles: int = 400) -> dict:
    d = Scenario.default().to_dict()
    d["materials"] = {"cells": {"model": "fluid", "viscosity": 0.5}}
    for s in d["spheroids"]:
        s.update(material="cells", particles=particles)
    sim = with_stable_dt(d)
    dt = sim.state.dt
    spacing = (4.0 / 3.0 * np.pi / particles) ** (1.0 / 3.0)
    group = sim.state.spheroid
    v0 = body_volume(sim.x, spacing)
    rows = []
    chunk = max(int(round(total_time / 20 / dt)), 1)
    t = 0.0
    while True:
        c0, c1 = sim.x[group == 0].mean(0), sim.x[group == 1].mean(0)
        majority, hull = inside_fractions(sim.x, group)
        rows.append((t, float(np.linalg.norm(c1 - c0)), body_volume(sim.x, spacing) / v0, majority, hull))
        print(f"  fusion t {t:6.2f}: centre distance {rows[-1][1]:.3f}, volume {rows[-1][2]:.3f}, inside "
              f"{majority:.3f} (hull {hull:.3f})", flush=True)
        if t >= total_time - 1e-9:
            break
        sim.step(chunk)
        t += chunk * dt
    return {"dt": dt, "rows": np.array(rows)}


def spinning_doublet(steps: int = 3000, spin: float = 0.05) -> dict:
    d = Scenario.default().to_dict()
    d["materials"] = {"cells": {"model": "fluid", "youngs_modulus": 3.0, "viscosity": 0.5}}
    for s in d["spheroids"]:
        s.update(material="cells", particles=60)
    d.setdefault("medium", {})["damping"] = 0.0
    sim = Simulation(Scenario.from_dict(d))

    def com():
        return (sim.m[:, None] * sim.x).sum(0) / sim.m.sum()

    sim.v[:] = np.cross([0.0, 0.0, spin], sim.x - com())
    lz = []

    def angular_momentum():
        return (sim.m[:, None] * np.cross(sim.x - com(), sim.v)).sum(0)

    l0 = angular_momentum()
    for _ in range(steps // 50):
        sim.step(50)
        lz.append(np.linalg.norm(angular_momentum() - l0) / np.linalg.norm(l0))
    return {"dt": sim.state.dt, "steps": np.arange(1, len(lz) + 1) * 50, "error": np.array(lz),
            "distance": sim.metrics()["com_distance_0_1"]}


def rigid_spin(particles: int = 400, omega: float = 1.0, t_end: float = 10.0) -> dict:
    sim = Simulation(Scenario.from_dict({
        "materials": {"c": {"model": "fluid", "youngs_modulus": 3.0}},
        "spheroids": [{"centre": [0.0, 0.0, 0.0], "radius": 1.0, "particles": particles, "material": "c"}]}))
    fl = sim.fluid
    dt = sim.state.dt
    err = []
    for step in range(int(round(t_end / dt))):
        a = omega * step * dt
        rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        x = sim.x0 @ rot.T
        fl.compute(x, np.cross([0.0, 0.0, omega], x), dt, np.zeros_like(x))
        fl.commit()
        err.append(np.abs(fl.det - 1.0).max())
    return {"t": (np.arange(len(err)) + 1) * dt, "error": np.array(err)}


def at_rest(particles: int = 1600, t_end: float = 2.0) -> dict:
    d = {"materials": {"c": {"model": "fluid", "youngs_modulus": 3.0, "viscosity": 1.0}},
         "spheroids": [{"centre": [0.0, 0.0, 0.0], "radius": 1.0, "particles": particles, "material": "c"}]}
    sim = with_stable_dt(d, fraction=1.0)
    dt = sim.state.dt
    t, disp = [], []
    chunk = max(int(round(0.1 / dt)), 1)
    while len(t) == 0 or t[-1] < t_end:
        sim.step(chunk)
        t.append(len(t) * chunk * dt + chunk * dt)
        disp.append(float(np.abs(sim.x - sim.x0).max()))
    return {"dt": dt, "t": np.array(t), "disp": np.array(disp)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fusion-time", type=float, default=40.0)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    args = ap.parse_args()
    t0 = time.perf_counter()
    fu = fusion(args.fusion_time)
    sp = spinning_doublet()
    rs = rigid_spin()
    ar = at_rest()
    rows = fu["rows"]
    print(f"1. fusion (400 + 400 particles, dt {fu['dt']:.4g}): centre distance {rows[0, 1]:.3f} -> {rows[-1, 1]:.3f}, "
          f"volume min {rows[:, 2].min():.3f} end {rows[-1, 2]:.3f}, inside max {rows[:, 3].max():.3f} "
          f"(convex hull {rows[-1, 4]:.3f} at the end)")
    print(f"2. spinning doublet (dt {sp['dt']:g}, 3,000 steps): max |dL|/|L| {sp['error'].max():.2e}, centre "
          f"distance at the end {sp['distance']:.3f}")
    print(f"3. rigid spin (omega 1, t = 10): max |det F_e - 1| {rs['error'].max():.2e}")
    print(f"4. 1,600 particles at rest (stable dt {ar['dt']:.4g}, t = {ar['t'][-1]:.1f}): max displacement "
          f"{ar['disp'].max():.4f}")
    print(f"total {time.perf_counter() - t0:.0f} s")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(10, 7.5))
    a = ax[0, 0]
    a.plot(rows[:, 0], rows[:, 2], "o-", label="fused body volume / start (splashsurf)")
    a.plot(rows[:, 0], rows[:, 1] / rows[0, 1], "s-", label="centre distance / start")
    a.axhline(0.95, color="grey", ls=":", label="0.95")
    a2 = a.twinx()
    a2.plot(rows[:, 0], 100 * rows[:, 3], "r^-", label="inside other spheroid (%)")
    a2.axhline(2.0, color="r", ls=":")
    a2.set_ylabel("inside other spheroid (%)", color="r")
    a2.set_ylim(0, 10)
    a.set_xlabel("time")
    a.set_title("1. two touching fluid spheroids (400 + 400)")
    a.legend(loc="lower left", fontsize=8)
    a = ax[0, 1]
    a.semilogy(sp["steps"], np.maximum(sp["error"], 1e-17))
    a.axhline(1e-3, color="grey", ls=":")
    a.set_xlabel("step")
    a.set_ylabel("|L - L0| / |L0|")
    a.set_title("2. undamped spinning fluid doublet")
    a = ax[1, 0]
    a.semilogy(rs["t"], np.maximum(rs["error"], 1e-17))
    a.axhline(1e-9, color="grey", ls=":")
    a.set_xlabel("time")
    a.set_ylabel("max |det F_e - 1|")
    a.set_title("3. rigidly spinning fluid spheroid (omega = 1)")
    a = ax[1, 1]
    a.plot(ar["t"], ar["disp"])
    a.set_xlabel("time")
    a.set_ylabel("max |x - x0|")
    a.set_title(f"4. 1,600 at rest, dt = stable_dt = {ar['dt']:.2g}")
    fig.tight_layout()
    fig.savefig(args.out / "fluid_validation.png", dpi=90)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
