"""Benchmark: fluid-model step throughput (particle-steps per second), neighbour rebuild every step included.

Two fluid spheroids (each half the particles, radius scaled so the particle spacing matches the default
~100-particle spheroid of radius 1) a small gap apart, with the default pull and Lennard-Jones interactions
and adhesion links on.  Prints the throughput of whole steps (``Simulation.step``) and a breakdown of one
step into its parts.  Usage::

    .venv/bin/python benchmarks/bench_fluid_step.py [N ...]      # default: 20000 200000
"""

from __future__ import annotations

import sys
import time

import numba
import numpy as np

from spherofuse.neighbors import neighbour_list
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def scenario(n_total: int) -> Scenario:
    n = n_total // 2
    radius = (n / 100.0) ** (1.0 / 3.0)
    gap = 0.1 * radius
    return Scenario.from_dict({
        "name": f"bench_fluid_{n_total}",
        "materials": {"cells": {"model": "fluid", "youngs_modulus": 3.0, "poisson_ratio": 0.45,
                                "plastic_limit": 0.1, "stiffness": 1.0, "viscosity": 1.0}},
        "spheroids": [{"centre": [-(radius + gap / 2), 0.0, 0.0], "radius": radius, "particles": n,
                       "material": "cells"},
                      {"centre": [radius + gap / 2, 0.0, 0.0], "radius": radius, "particles": n,
                       "material": "cells"}],
        "interactions": {"links": {"enabled": True}},
    })


def bench(n_total: int, steps: int) -> float:
    t0 = time.perf_counter()
    sim = Simulation(scenario(n_total))
    setup = time.perf_counter() - t0
    sim.step(3)  # warm-up (compilation is cached after the first run)
    t0 = time.perf_counter()
    sim.step(steps)
    wall = time.perf_counter() - t0
    rate = sim.n * steps / wall
    # breakdown of one step's fluid part
    fl = sim.fluid
    with sim._threads():
        x = np.ascontiguousarray(sim.x)
        reps = max(3, steps // 4)
        t = time.perf_counter()
        for _ in range(reps):
            start, index = neighbour_list(x, fl.radius)
        t_nb = (time.perf_counter() - t) / reps
        f = np.zeros_like(x)
        t = time.perf_counter()
        for _ in range(reps):
            fl.compute(sim.x, sim.v, 0.01, f)
        t_fluid = (time.perf_counter() - t) / reps
    print(f"N = {sim.n:>7d}: {rate / 1e6:6.2f} M particle-steps/s  ({wall / steps * 1e3:7.2f} ms/step, "
          f"{steps} steps, threads {sim.threads}, setup {setup:.1f} s; fluid pairs/particle "
          f"{fl.pairs_last / fl.n:.1f}; neighbour rebuild {t_nb * 1e3:.2f} ms, fluid total {t_fluid * 1e3:.2f} ms "
          f"per step; links {len(sim.links)})")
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
