"""One thread against two, interleaved, for the solid and the fluid step (issue 15: more threads never slower).

For each model and size, blocks of steps (each from a fresh start of the same scenario: the same work) are
timed in turn on 1 thread, on 2 threads fixed (``solver.thread_policy = "fixed"``) and on at most 2 threads chosen
by measurement (``"adaptive"``, the default: :mod:`spherofuse.governor`), so all see the same machine load; the
throughput is over all blocks of each (the governed run's probes included).  Prints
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
from bench_args import count  # noqa: E402
from bench_fluid_step import scenario as fluid_scenario  # noqa: E402
from bench_solid_step import doublet as solid_scenario  # noqa: E402

from spherofuse.governor import ThreadGovernor  # noqa: E402
from spherofuse.simulation import Simulation  # noqa: E402


def measure(model: str, n: int, reps: int, most: int) -> dict[str, tuple[float, float]]:
    """Wall and CPU throughput of each mode: "1" and "<most> fixed" threads, "<most> adaptive" (governed).

    Every block starts a fresh simulation of the same scenario and steps it the same number of steps, so every
    mode does exactly the same work (the results are the same bits on any thread count); the modes take turns,
    so all see the same machine load.  Block 0 compiles and warms each build and is not counted.  The governed
    mode keeps its governor from block to block, as one long run would, and its probes count.
    """
    sc = solid_scenario(n, 0) if model == "solid" else fluid_scenario(n)
    modes = {"1": (1, None)}
    if most > 1:
        modes.update({f"{most} fixed": (most, None), f"{most} adaptive": (most, ThreadGovernor(most))})
    # the scaled solid doublet (radius 4.6 at 20,000 particles) collides within ~150 steps, after which a step
    # costs up to 8x more: blocks stay in the first phase
    steps = max(10, min(100, 6_000_000 // n))
    total = {name: [0.0, 0.0] for name in modes}
    for block in range(reps + 1):
        for name, (threads, governor) in modes.items():
            sim = Simulation(sc)
            sim.threads, sim.governor = threads, governor
            w0, c0 = time.perf_counter(), time.process_time()
            sim.step(steps)
            if block:
                total[name][0] += time.perf_counter() - w0
                total[name][1] += time.process_time() - c0
    return {name: (sim.n * steps * reps / w, sim.n * steps * reps / c) for name, (w, c) in total.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hog", action="store_true", help="run a CPU-bound job beside the benchmark")
    parser.add_argument("--models", nargs="+", default=["solid", "fluid"], choices=["solid", "fluid"])
    parser.add_argument("--sizes", nargs="+", type=count(200), default=[20_000, 200_000],
                        help="particles in all (at least 200)")
    parser.add_argument("--reps", type=count(1), default=3, help="interleaved blocks per mode")
    args = parser.parse_args(argv)
    most = min(2, numba.config.NUMBA_NUM_THREADS)
    hog = subprocess.Popen([sys.executable, "-c", "while 1: pass"]) if args.hog else None
    try:
        for model in args.models:
            for n in args.sizes:
                rates = measure(model, n, args.reps, most)
                cells = "   ".join(f"{name}: {w / 1e6:5.2f} M/s wall {c / 1e6:5.2f} M/CPU-s"
                                   for name, (w, c) in rates.items())
                ratios = "".join(f"   {name}/1 = {rates[name][0] / rates['1'][0]:4.2f}" for name in rates
                                 if name != "1")
                print(f"{model:5s} N = {n:>7d}: {cells}{ratios}   load {os.getloadavg()[0]:.1f}"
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
