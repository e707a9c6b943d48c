"""Solid-model step throughput (issue: >= 1e6 particle-steps/s at 20,000 and 200,000 particles on 2 cores).

Each step includes the MLS stress and force passes, the centre-of-mass pull, the Verlet-list check (and its
rebuilds), Lennard-Jones forces and the contact pressure between the two spheroids, the integrator and the
relative-velocity damping: everything `Simulation.step` does (with the default solver.dt = "auto").  Timed for
1 thread and for all threads; prints the median and the best of repeated blocks of steps (the best is what an
idle machine sustains, the median what this one did).
Run: `python benchmarks/bench_solid_step.py [N ...]`.
"""

import statistics
import sys
import time

import numba

from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def doublet(n_total: int, threads: int) -> Scenario:
    per = n_total // 2
    radius = (per / 100) ** (1 / 3)  # keep the particle spacing of the default doublet
    return Scenario.default().with_overrides({
        "spheroids.0.particles": per, "spheroids.1.particles": per,
        "spheroids.0.radius": radius, "spheroids.1.radius": radius,
        "spheroids.0.centre": [-radius - 0.05, 0.0, 0.0], "spheroids.1.centre": [radius + 0.05, 0.0, 0.0],
        "solver.threads": threads,
        "solver.thread_policy": "fixed",  # the kernels' throughput on the threads given, not the governor's
    })


def bench(n_total: int, threads: int, block: int, blocks: int = 7) -> None:
    t0 = time.perf_counter()
    sim = Simulation(doublet(n_total, threads))
    setup = time.perf_counter() - t0
    sim.step(3)  # compile / warm caches
    per_step = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        sim.step(block)
        per_step.append((time.perf_counter() - t0) / block)
    med, best = statistics.median(per_step), min(per_step)
    print(f"{sim.n:>8} particles  {sim.threads} thread(s)  setup {setup:6.2f} s  "
          f"median {med * 1e3:8.3f} ms/step = {sim.n / med / 1e6:5.2f} M particle-steps/s   "
          f"best {best * 1e3:8.3f} ms/step = {sim.n / best / 1e6:5.2f} M/s   pair-list builds {sim.pairs.builds}")


if __name__ == "__main__":
    sizes = [int(a) for a in sys.argv[1:]] or [200, 20_000, 200_000]
    print(f"numba {numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads available")
    for n in sizes:
        for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            bench(n, threads, block=max(5, min(500, 400_000 // n)))
