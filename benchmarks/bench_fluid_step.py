"""Benchmark: fluid-model step throughput (particle-steps per second), neighbour rebuild every step included.

Two fluid spheroids (each half the particles, radius scaled so the particle spacing matches the default
~100-particle spheroid of radius 1) a small gap apart, with the default pull and Lennard-Jones interactions
and adhesion links on.  Prints the throughput of whole steps (``Simulation.step``) by wall clock and by CPU
time (particle-steps per CPU-second: on a machine shared with other jobs the wall figure drops, the CPU one
much less), the machine's load average, and a breakdown of the fluid part of one step.  Usage::

    .venv/bin/python benchmarks/bench_fluid_step.py [N ...]      # default: 20000 200000
"""

from __future__ import annotations

import os
import sys
import time

import numba
import numpy as np

from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def scenario(n_total: int) -> Scenario:
    n = n_total // 2
    radius = (n / 100.0) ** (1.0 / 3.0)
    gap = 0.1  # as the default doublet: the surfaces start within the Lennard-Jones range
    return Scenario.from_dict({
        "name": f"bench_fluid_{n_total}",
        "materials": {"cells": {"model": "fluid", "youngs_modulus": 3.0, "poisson_ratio": 0.45,
                                "plastic_limit": 0.1, "stiffness": 1.0, "viscosity": 1.0}},
        "spheroids": [{"centre": [-(radius + gap / 2), 0.0, 0.0], "radius": radius, "particles": n,
                       "material": "cells"},
                      {"centre": [radius + gap / 2, 0.0, 0.0], "radius": radius, "particles": n,
                       "material": "cells"}],
        "interactions": {"links": {"enabled": True}},
        "solver": {"thread_policy": "fixed"},  # the kernels' throughput on the threads given, not the governor's
    })


def bench(n_total: int, steps: int) -> float:
    """Throughput of whole steps: wall clock (what a run sees) and CPU time (what the machine spent)."""
    t0 = time.perf_counter()
    sim = Simulation(scenario(n_total))
    setup = time.perf_counter() - t0
    sim.step(3)  # warm-up (compilation is cached after the first run)
    t0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rate = sim.n * steps / wall
    fl = sim.fluid
    f = np.zeros_like(sim.x)
    with sim._threads():  # breakdown: best of a few repetitions of the fluid part
        best_grid = best_fluid = 1e9
        for _ in range(5):
            t = time.perf_counter()
            fl._grid(sim.x, sim.v)
            best_grid = min(best_grid, time.perf_counter() - t)
            t = time.perf_counter()
            fl.compute(sim.x, sim.v, sim.state.dt, f)
            best_fluid = min(best_fluid, time.perf_counter() - t)
    print(f"N = {sim.n:>7d}: {rate / 1e6:5.2f} M particle-steps/s wall ({wall / steps * 1e3:7.2f} ms/step), "
          f"{sim.n * steps / cpu / 1e6:5.2f} M per CPU-second x {sim.threads} threads; {steps} steps, setup "
          f"{setup:.1f} s; neighbours/particle {fl.pairs_last / fl.n:.1f}; per step: grid {best_grid * 1e3:.2f} ms, "
          f"fluid (grid + search + density + stress + forces) {best_fluid * 1e3:.2f} ms; links {len(sim.links)}; "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)
    return rate


def main(argv: list[str]) -> int:
    sizes = [int(a) for a in argv] or [20000, 200000]
    for n in sizes:
        bench(n, steps=50 if n <= 50000 else 20)
    print(f"numba {numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads, threading layer "
          f"{numba.threading_layer()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
