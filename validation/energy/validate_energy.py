"""Energy balance of an undamped solid doublet with collisions: total energy against the pull energy released.

Usage::

    .venv/bin/python validation/energy/validate_energy.py [--particles 100] [--time 30] [--dt auto]

The default doublet made elastic (plastic flow off), without damping, with ``interactions.collisions`` on (the
paper's elastic collisions at the particle radius), stepped with solver.dt = "auto" (or a given dt).  The total
energy E = kinetic + elastic (the law's stored energy) + pull + Lennard-Jones + contact should stay constant;
the drift max |E(t) - E(0)| is reported against the pull energy released, U_pull(0) - min U_pull(t).  Writes
``energy.csv`` and ``energy.png``.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from spherofuse import Scenario, Simulation
from spherofuse.forces.elastic import stored_energy
from spherofuse.forces.pairwise import lennard_jones_forces
from spherofuse.forces.pull import pull_forces
from spherofuse.integrate import kinetic_energy

HERE = Path(__file__).resolve().parent


def energies(sim) -> dict:
    st = sim.state
    scratch = np.zeros_like(st.x)
    pull = sim.term("pull")
    e_pull = pull_forces(st.x, st.m, st.spheroid, st.n_spheroids, pull.strength, pull.softening, scratch,
                         st.group_first, st.group_last, pull.range, pull.merged)
    sim.compute_forces()  # contact energy and neighbour lists at this state
    lj = sim.term("lennard_jones")
    e_lj = lennard_jones_forces(st.x, st.pairs.start, st.pairs.index, lj.epsilon, lj.sigma, lj.cutoff,
                                scratch) if lj else 0.0
    contact = sim.term("contact")
    out = {"time": st.time, "kinetic": kinetic_energy(st.v, st.m), "elastic": stored_energy(sim.term("solid"), st),
           "pull": e_pull, "lennard_jones": e_lj, "contact": contact.energy if contact else 0.0,
           "collisions": sim.collision_count}
    out["total"] = out["kinetic"] + out["elastic"] + out["pull"] + out["lennard_jones"] + out["contact"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=100)
    ap.add_argument("--time", type=float, default=30.0)
    ap.add_argument("--dt", default="auto")
    ap.add_argument("--no-collisions", action="store_true")
    ap.add_argument("--collision-distance", default="auto", help="contact distance of the collisions (auto: the "
                    "particle radius)")
    ap.add_argument("--scheme", default="synchronous", choices=("synchronous", "paper"),
                    help="interactions.collisions.scheme")
    ap.add_argument("--no-contact", action="store_true", help="switch the contact pressure off (the paper's set-up)")
    ap.add_argument("--out", default=str(HERE))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sc = Scenario.default().with_overrides({
        "spheroids.0.particles": args.particles, "spheroids.1.particles": args.particles,
        "materials.cells.plastic_limit": 0.0, "medium.damping": 0.0,
        "interactions.collisions.enabled": not args.no_collisions,
        "interactions.contact.enabled": not args.no_contact,
        "interactions.collisions.scheme": args.scheme,
        "interactions.collisions.distance": (args.collision_distance if args.collision_distance == "auto"
                                             else float(args.collision_distance)),
        "solver.dt": args.dt if args.dt == "auto" else float(args.dt)})
    sim = Simulation(sc)
    rows = [energies(sim)]
    while sim.time < args.time - 1e-9:
        sim.advance_frame()
        sim.check_stable(len(rows))
        rows.append(energies(sim))
    total = np.array([r["total"] for r in rows])
    pull = np.array([r["pull"] for r in rows])
    released = pull[0] - pull.min()
    drift = np.abs(total - total[0]).max()
    print(f"{args.particles} particles per spheroid, dt {sim.state.dt:.4g}, {sim.steps_done} steps, "
          f"{rows[-1]['collisions']} collisions: pull energy released {released:.4g}, largest total-energy drift "
          f"{drift:.4g} = {100 * drift / released:.3f} % of it; final kinetic {rows[-1]['kinetic']:.4g}")
    with (out / "energy.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r["time"] for r in rows])
    fig, ax = plt.subplots(figsize=(6, 4))
    for key in ("kinetic", "elastic", "pull", "contact", "total"):
        vals = np.array([r[key] for r in rows])
        ax.plot(t, vals - vals[0], label=key)
    ax.set_xlabel("time")
    ax.set_ylabel("energy change since t = 0")
    ax.set_title(f"Undamped solid doublet with collisions ({args.particles} per spheroid)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "energy.png", dpi=120)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
