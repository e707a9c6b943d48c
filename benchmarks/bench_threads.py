"""One thread against two, interleaved, for the solid and the fluid step (issue 15: more threads never slower).

For each model and size one simulation is set up, then blocks of steps are timed alternately on 1 and on 2
threads (``Simulation.threads``), so both see the same machine load; the best block of each is kept.  Prints
wall-clock throughput (M particle-steps/s), throughput per CPU-second (``time.process_time``), the 2-vs-1
ratio, the load average, Numba's threading layer and OMP_WAIT_POLICY (the package sets PASSIVE unless the user
set a value: ``spherofuse/__init__.py``).  ``--hog`` runs a CPU-bound job (``python -c 'while 1: pass'``)
beside the benchmark, the "loaded machine" of the issue.  Run::

    .venv/bin/python benchmarks/bench_threads.py [--hog] [--models solid fluid] [--sizes 20000 200000]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numba  # noqa: E402
from bench_fluid_step import scenario as fluid_scenario  # noqa: E402
from bench_solid_step import doublet as solid_scenario  # noqa: E402

from spherofuse.simulation import Simulation  # noqa: E402


def measure(model: str, n: int, reps: int, threads: tuple[int, ...]) -> dict[int, tuple[float, float]]:
    sc = solid_scenario(n, 0) if model == "solid" else fluid_scenario(n)
    sim = Simulation(sc)
    # short blocks: the scaled 20,000-particle solid doublet diverges at step 503 (in main too; a bench only)
    steps = max(2, min(40, 2_000_000 // (n * (4 if model == "fluid" else 1))))
    for t in threads:  # compile and warm for each thread count
        sim.threads = t
        sim.step(2)
    best = {t: (float("inf"), float("inf")) for t in threads}
    for _ in range(reps):
        for t in threads:
            sim.threads = t
            w0, c0 = time.perf_counter(), time.process_time()
            sim.step(steps)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            best[t] = (min(best[t][0], wall / steps), min(best[t][1], cpu / steps))
    return {t: (sim.n / w, sim.n / c) for t, (w, c) in best.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hog", action="store_true", help="run a CPU-bound job beside the benchmark")
    parser.add_argument("--models", nargs="+", default=["solid", "fluid"], choices=["solid", "fluid"])
    parser.add_argument("--sizes", nargs="+", type=int, default=[20_000, 200_000])
    parser.add_argument("--reps", type=int, default=3, help="interleaved blocks per thread count (best kept)")
    args = parser.parse_args(argv)
    threads = tuple(sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}))
    hog = subprocess.Popen([sys.executable, "-c", "while 1: pass"]) if args.hog else None
    try:
        for model in args.models:
            for n in args.sizes:
                rates = measure(model, n, args.reps, threads)
                cells = "   ".join(f"{t} thread(s) {w / 1e6:5.2f} M/s wall {c / 1e6:5.2f} M/CPU-s"
                                   for t, (w, c) in rates.items())
                ratio = rates[threads[-1]][0] / rates[1][0]
                print(f"{model:5s} N = {n:>7d}: {cells}   2/1 = {ratio:4.2f}   load {os.getloadavg()[0]:.1f}"
                      f"{'  (+ CPU hog)' if hog else ''}", flush=True)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    print(f"numba {numba.__version__}, threading layer {numba.threading_layer()}, "
          f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', '(unset)')}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
