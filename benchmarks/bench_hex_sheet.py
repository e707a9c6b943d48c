"""Benchmark: a hexagonal sheet of many spheroids (issue: 100 spheroids x 1,000 particles, 500 frames < 10 min).

Prints the set-up time, the step rate (particle-steps per second), the time of a whole run of ``--frames`` frames
(writing the run folder: trajectory, metrics), and the peak memory against the particle count (each size in a
fresh process, so the peaks do not mix).

Run::

    .venv/bin/python benchmarks/bench_hex_sheet.py                      # full: 100 x 1000, 500 frames + memory
    .venv/bin/python benchmarks/bench_hex_sheet.py --frames 20          # quick
    .venv/bin/python benchmarks/bench_hex_sheet.py --memory-only
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

PULL_RANGE = 0.0  # set by --pull-range


def scenario(spheroids: int, particles: int, frames: int, steps: int, model: str = "solid"):
    from spherofuse.scenario import Scenario

    return Scenario.from_dict({
        "name": f"hex_sheet_{spheroids}x{particles}",
        "solver": {"frames": frames, "steps_per_frame": steps},
        "materials": {"cells": {"model": model, "youngs_modulus": 1.0, "poisson_ratio": 0.45,
                                "volume_constant": 1.4, "plastic_limit": 0.1}},
        # the pull is summed over all other spheroids: scaled down as in examples/hexagonal_sheet.toml; the
        # Lennard-Jones well depth is per particle pair, so it is scaled with the particle mass (the default 0.001
        # suits 100-particle spheroids; with 1,000 particles and dt 0.01 it inverts elements at contact, frame ~22)
        "interactions": {"pull": {"strength": 0.003, "range": PULL_RANGE},
                         "lennard_jones": {"epsilon": 0.001 * 100 / particles}},
        "layout": {"kind": "hexagonal", "count": spheroids, "radius": 1.0, "particles": particles, "gap": 0.1,
                   "material": "cells"},
    })


def peak_rss_mb() -> float:
    """Peak resident memory of this process (VmHWM; ru_maxrss where /proc is missing) in MB."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kilobytes


def child_memory(spheroids: int, particles: int, steps: int) -> dict:
    """Run in a fresh process: build, take ``steps`` steps, report the peak resident memory."""
    import spherofuse.forces.elastic  # noqa: F401  (imports and Numba caches count as the baseline)
    from spherofuse.simulation import Simulation

    base = peak_rss_mb()
    sim = Simulation(scenario(spheroids, particles, 1, steps))
    sim.step(2)  # compile / load caches before timing
    t0 = time.perf_counter()
    sim.step(steps)
    dt = time.perf_counter() - t0
    return {"spheroids": spheroids, "particles": sim.n, "peak_rss_mb": peak_rss_mb(), "import_rss_mb": base,
            "particle_steps_per_s": sim.n * steps / dt}


def memory_table(sizes, steps: int):
    print(f"\nmemory vs particle count (fresh process each, {steps} steps after set-up)")
    print(f"{'spheroids':>9s} {'particles':>10s} {'peak RSS MB':>12s} {'above import':>13s} {'MB / 1k particles':>18s}"
          f" {'p-steps/s':>10s}")
    rows = []
    for s in sizes:
        out = subprocess.run([sys.executable, __file__, "--child", str(s), "1000", str(steps)], capture_output=True,
                             text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(r)
        extra = r["peak_rss_mb"] - r["import_rss_mb"]
        print(f"{r['spheroids']:9d} {r['particles']:10d} {r['peak_rss_mb']:12.0f} {extra:13.0f} "
              f"{1000 * extra / r['particles']:18.2f} {r['particle_steps_per_s']:10.3g}", flush=True)
    if len(rows) >= 2:
        a, b = rows[0], rows[-1]
        slope = ((b["peak_rss_mb"] - b["import_rss_mb"]) - (a["peak_rss_mb"] - a["import_rss_mb"])) / (
            b["particles"] - a["particles"])
        print(f"marginal memory: {1000 * slope:.2f} MB per 1,000 particles "
              f"({slope * 1048576:.0f} bytes per particle)")


def full_run(spheroids: int, particles: int, frames: int, steps: int, keep: str | None):
    from spherofuse.simulation import Simulation

    t0 = time.perf_counter()
    sim = Simulation(scenario(spheroids, particles, frames, steps))
    setup = time.perf_counter() - t0
    print(f"hexagonal sheet: {spheroids} spheroids x {particles} particles = {sim.n} particles; "
          f"{frames} frames x {steps} steps; threads {sim.threads}; set-up {setup:.1f} s", flush=True)
    t0 = time.perf_counter()
    sim.step(2)
    print(f"first steps (compile or cache load): {time.perf_counter() - t0:.1f} s", flush=True)
    sim = Simulation(scenario(spheroids, particles, frames, steps))
    out = keep or tempfile.mkdtemp(prefix="bench_hex_")
    t0 = time.perf_counter()
    c0 = os.times()
    try:
        sim.run(os.path.join(out, "run"), force=True, progress=sys.stderr.isatty())
        wall = time.perf_counter() - t0
        c1 = os.times()
        cpu = (c1.user - c0.user) + (c1.system - c0.system)
        size = sum(f.stat().st_size for f in os.scandir(os.path.join(out, "run")) if f.is_file())
    finally:
        if keep is None:
            shutil.rmtree(out, ignore_errors=True)
    print(f"run of {frames} frames: {wall:.1f} s wall ({wall / 60:.2f} min), "
          f"{sim.n * sim.steps_done / wall:.3g} particle-steps/s, run folder {size / 1e6:.0f} MB, "
          f"peak RSS {peak_rss_mb():.0f} MB", flush=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"process CPU time {cpu:.1f} s ({cpu / wall:.2f} cores busy on average; load average {load:.1f}); "
          f"on {sim.threads} otherwise idle cores the run takes between {cpu / sim.threads:.0f} s (perfect "
          f"parallel scaling) and {cpu:.0f} s", flush=True)
    limit = 600.0
    scaled = f" (x {frames and 500 / frames:.3g} for 500 frames: {wall * 500 / frames / 60:.2f} min)" if frames != 500 \
        else ""
    print(f"target: 500 frames in < {limit / 60:.0f} min on 2 cores{scaled}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spheroids", type=int, default=100)
    ap.add_argument("--particles", type=int, default=1000, help="particles per spheroid")
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--steps-per-frame", type=int, default=10)
    ap.add_argument("--keep", help="write the run folder here and keep it")
    ap.add_argument("--memory-only", action="store_true")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--memory-sizes", default="10,25,50,100", help="spheroid counts (x 1,000 particles)")
    ap.add_argument("--pull-range", type=float, default=0.0, help="interactions.pull.range (0 = every pair; 3.0 = "
                    "nearest neighbours of the 2.1-spaced sheet only)")
    ap.add_argument("--child", nargs=3, type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    global PULL_RANGE
    PULL_RANGE = args.pull_range
    if args.child:
        print(json.dumps(child_memory(*args.child)))
        return
    if not args.memory_only:
        full_run(args.spheroids, args.particles, args.frames, args.steps_per_frame, args.keep)
    if not args.no_memory:
        memory_table([int(s) for s in args.memory_sizes.split(",")], steps=20)


if __name__ == "__main__":
    main()
