"""One body at contact: fused solid spheroids keep their volume and do not pass into each other.

Usage::

    .venv/bin/python validation/contact/validate_contact.py [--cases doublet fig04_three hexagonal_sheet]

Runs each case to its last frame with the defaults (``doublet`` is ``Scenario.default()``, the others are
``examples/NAME.toml``) and measures

* the construct's volume from splashsurf meshes of all particles (``spherofuse.surface.particles``, voxel =
  particle radius / 2) of the first and last frames, last over first;
* the engine's estimates written to metrics.csv every frame: ``body_volume_ratio`` and ``overlap_fraction``
  (the fraction of particles inside another spheroid; ``Simulation.overlap``).

Writes ``contact.csv`` (per case: frame, time, body volume, overlap), ``contact.png`` and prints one line per
case.  Pass: splashsurf ratio >= 0.95 and overlap <= 0.02 at every frame.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from spherofuse import Scenario, Simulation
from spherofuse.surface.mesh import volume_area
from spherofuse.surface.particles import particle_radius, reconstruct_particles

HERE = Path(__file__).resolve().parent
EXAMPLES = HERE.parents[1] / "examples"


def splash_volume(x, spacing) -> float:
    radius = particle_radius(spacing)
    return volume_area(reconstruct_particles(x, radius, 0.5 * radius))[0]


def run_case(name: str):
    sc = Scenario.default() if name == "doublet" else Scenario.from_toml(EXAMPLES / f"{name}.toml")
    sim = Simulation(sc)
    v_first = splash_volume(sim.x, sim.spacing)
    rows = []
    for frame in range(sc.solver["frames"] + 1):
        if frame:
            sim.advance_frame()
            sim.check_stable(frame)
        body, overlap = sim.overlap()
        rows.append((frame, sim.time, body, overlap))
    v_last = splash_volume(sim.x, sim.spacing)
    return rows, v_last / v_first, sim


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["doublet", "fig04_three", "hexagonal_sheet"])
    ap.add_argument("--out", default=str(HERE))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for name in args.cases:
        rows, ratio, sim = run_case(name)
        results[name] = rows
        worst = max(r[3] for r in rows)
        print(f"{name}: {sim.n} particles, {sim.steps_done} steps; splashsurf volume last/first {ratio:.4f}; "
              f"engine body volume {rows[-1][2]:.4f} (min {min(r[2] for r in rows):.4f}); overlap fraction last "
              f"{rows[-1][3]:.4f}, largest {worst:.4f}")
    with (out / "contact.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "frame", "time", "body_volume_ratio", "overlap_fraction"])
        for name, rows in results.items():
            for r in rows:
                w.writerow([name, r[0], f"{r[1]:.6g}", f"{r[2]:.6g}", f"{r[3]:.6g}"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.5))
    for name, rows in results.items():
        t = np.array([r[1] for r in rows])
        a.plot(t, [r[2] for r in rows], label=name)
        b.plot(t, [r[3] for r in rows], label=name)
    a.axhline(0.95, color="k", ls=":")
    b.axhline(0.02, color="k", ls=":")
    a.set_xlabel("time")
    a.set_ylabel("body volume ratio (engine)")
    b.set_xlabel("time")
    b.set_ylabel("fraction inside another spheroid")
    a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "contact.png", dpi=120)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
