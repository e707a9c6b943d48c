"""Solid-model step throughput (issue: >= 1e6 particle-steps/s at 20,000 and 200,000 particles on 2 cores).

Each step includes the MLS stress and force passes, the centre-of-mass pull, the Verlet-list check (and its
rebuilds) and Lennard-Jones forces between the two spheroids, and the integrator: everything `Simulation.step`
does.  Run: `python benchmarks/bench_solid_step.py [N ...]`.
"""

import sys
import time

import numba

from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def bench(n_total: int, steps: int) -> None:
    per = n_total // 2
    radius = (per / 100) ** (1 / 3)  # keep the particle spacing of the default doublet
    sc = Scenario.default().with_overrides({
        "spheroids.0.particles": per, "spheroids.1.particles": per,
        "spheroids.0.radius": radius, "spheroids.1.radius": radius,
        "spheroids.0.centre": [-radius - 0.05, 0.0, 0.0], "spheroids.1.centre": [radius + 0.05, 0.0, 0.0],
    })
    t0 = time.perf_counter()
    sim = Simulation(sc)
    setup = time.perf_counter() - t0
    sim.step(3)  # compile / warm caches
    t0 = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t0
    rate = sim.n * steps / wall
    print(f"{sim.n:>8} particles  threads {sim.threads}  setup {setup:6.2f} s  {wall / steps * 1e3:8.3f} ms/step  "
          f"{rate / 1e6:6.2f} M particle-steps/s  pair-list builds {sim.pairs.builds}")


if __name__ == "__main__":
    sizes = [int(a) for a in sys.argv[1:]] or [200, 20_000, 200_000]
    print(f"numba {numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads available")
    for n in sizes:
        bench(n, steps=max(20, min(2000, 4_000_000 // n)))
