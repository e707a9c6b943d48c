"""Benchmark: the tissue sintering doublet (examples/sintering_doublet.toml) from contact to 10 τ.

Runs two equal touching tissue spheroids of N particles each for ``--tau`` visco-capillary times and prints the
particle-steps per second (wall clock and CPU time: on a shared machine the wall figure drops, the CPU one much
less), the wall and CPU time per τ, the steps per τ, the load average and the final sintering angle.  Usage::

    .venv/bin/python benchmarks/bench_tissue.py [--particles 2000] [--tau 10] [--threads 0]
"""

from __future__ import annotations

import argparse
import math
import os
import time

from spherofuse.analysis.sintering import angle_from_neck, doublet_geometry
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=2000, help="particles per spheroid")
    ap.add_argument("--tau", type=float, default=10.0, help="simulated time in τ")
    ap.add_argument("--threads", type=int, default=0, help="Numba threads (0: automatic)")
    args = ap.parse_args()
    sc = Scenario.from_dict({
        "name": "bench_tissue",
        "materials": {"tissue": {"model": "tissue", "surface_tension": 5.0, "viscosity": 1e5}},
        "spheroids": [{"centre": [-1.0, 0, 0], "radius": 1.0, "particles": args.particles, "material": "tissue"},
                      {"centre": [1.0, 0, 0], "radius": 1.0, "particles": args.particles, "material": "tissue"}],
        "units": {"length_um": 118.0},
        "tissue": {"duration": args.tau},
        "solver": {"frames": 10, "threads": args.threads},
    })
    sim = Simulation(sc)
    sim.step(1)  # compile
    st = sim.state
    steps = int(round(args.tau * sim.term("tissue").tau / st.dt)) - 1
    w0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    g = doublet_geometry(st.x, st.spheroid, st.spacing)
    angle = math.degrees(float(angle_from_neck(g["neck"])))
    print(f"tissue doublet 2 x {args.particles} particles, {args.tau:g} τ = {args.tau * sc.units['time_h']:.3g} h, "
          f"{steps} steps (dt {st.dt:.3g} τ, {1 / st.dt:.0f} steps/τ), threads {sim.threads}, "
          f"load average {os.getloadavg()[0]:.1f}")
    print(f"  wall {wall:.1f} s ({wall / args.tau:.2f} s/τ), {st.n * steps / wall:.3g} particle-steps/s; "
          f"cpu {cpu:.1f} s ({cpu / args.tau:.2f} s/τ), {st.n * steps / cpu:.3g} particle-steps per CPU-second")
    print(f"  final sintering angle {angle:.1f}° (from the neck), neck {g['neck']:.3f} a0")


if __name__ == "__main__":
    main()
