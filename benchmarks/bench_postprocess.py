"""Benchmark: ``make demo``'s simulation against its post-processing (mesh, analyze, plot, render, report).

Usage::

    .venv/bin/python benchmarks/bench_postprocess.py [--out FOLDER] [--repeat N] [--no-warm]

Runs the commands of the Makefile's ``demo`` target, each as its own ``spherofuse`` process (as ``make demo``
does, so start-up and imports count), and prints each stage's wall time and CPU time (user + system of the
process and its children, e.g. ffmpeg), then the ratio post-processing / simulation, wall and CPU.  The
target of issue 15 is a ratio of at most 5.

A first pass warms the Numba caches (a fresh clone compiles the kernels once); ``--no-warm`` skips it and
then the times include compiling.  With ``--repeat N`` every stage runs N times and the fastest wall time
(with its CPU time) is kept.  The machine's load average is printed at the start and end: other processes on
the cores slow the wall time, not the CPU time.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def stages(run: Path) -> list[tuple[str, list[str]]]:
    """The Makefile's ``demo`` recipe, stage by stage."""
    r = str(run)
    return [
        ("simulation", ["demo", "--out", r, "--force", "-q"]),
        ("mesh", ["mesh", r, "--force"]),
        ("analyze", ["analyze", r, "--every", "5", "--force"]),
        ("plot", ["plot", r, "--force"]),
        ("render", ["render", r, "--no-png", "--size", "960x540", "--force", "-q"]),
        ("report", ["report", r, "--force"]),
    ]


def children_cpu() -> float:
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return c.ru_utime + c.ru_stime


def run_stage(args: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds of one ``spherofuse`` command (which must succeed)."""
    c0, t0 = children_cpu(), time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "spherofuse", *args], capture_output=True, text=True
    )
    wall, cpu = time.perf_counter() - t0, children_cpu() - c0
    if p.returncode != 0:
        raise SystemExit(f"spherofuse {' '.join(args)} failed ({p.returncode}): {p.stderr.strip()[-400:]}")
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", help="run folder to write (default: a temporary folder, removed afterwards)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per stage; the fastest is kept")
    ap.add_argument("--no-warm", action="store_true", help="skip the warm-up pass (times include compiling)")
    a = ap.parse_args()
    if a.repeat < 1:
        raise SystemExit("--repeat: must be at least 1")
    tmp = None
    if a.out:
        run = Path(a.out)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="bench_post_"))
        run = tmp / "demo"
    threads = os.environ.get("NUMBA_NUM_THREADS", "default")
    print(f"cores: {os.cpu_count()}, NUMBA_NUM_THREADS={threads}, "
          f"load average at start: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    try:
        if not a.no_warm:
            for _, args in stages(run):
                run_stage(args)
        rows = []
        for name, args in stages(run):
            best = min((run_stage(args) for _ in range(a.repeat)), key=lambda wc: wc[0])
            rows.append((name, *best))
            print(f"  {name:<11s} wall {best[0]:7.2f} s   CPU {best[1]:7.2f} s", flush=True)
        sim_wall, sim_cpu = rows[0][1], rows[0][2]
        post_wall = sum(r[1] for r in rows[1:])
        post_cpu = sum(r[2] for r in rows[1:])
        print(f"  {'post total':<11s} wall {post_wall:7.2f} s   CPU {post_cpu:7.2f} s")
        print(f"post-processing / simulation: wall {post_wall / sim_wall:.2f}x, CPU {post_cpu / sim_cpu:.2f}x "
              "(target: at most 5x)")
        print(f"load average at end: {' '.join(f'{v:.1f}' for v in os.getloadavg())}")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
