"""Benchmark: the paper's 46-run study of the default doublet (examples/studies/table1.toml) on 2 cores.

Runs the study on a local Dask cluster of 2 worker processes (1 thread each) into a temporary folder and prints
the wall time (target: under 2 minutes), the simulation time per run and the failures.

    .venv/bin/python benchmarks/bench_studies_table1.py [--workers 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from spherofuse.studies.spec import load_study
from spherofuse.studies.sweep import run_sweep

HERE = Path(__file__).resolve().parent


def _makespan(costs, slots: int) -> float:
    """Finish time of ``costs`` packed longest first onto ``slots`` workers (what Dask's greedy queue achieves)."""
    loads = [0.0] * slots
    for c in sorted(costs, reverse=True):
        loads[loads.index(min(loads))] += c
    return max(loads)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", default=None, help="write the study here instead of a temporary folder")
    args = ap.parse_args()
    study = load_study(HERE.parent / "examples" / "studies" / "table1.toml")
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep) if args.keep else Path(tmp) / "table1"
        t0 = time.perf_counter()
        df, s = run_sweep(study, out, workers=args.workers, force=True, quiet=True)
        wall = time.perf_counter() - t0
    load1 = os.getloadavg()
    ok = df[df.status == "ok"]
    print(f"table-1 study: {len(df)} runs ({len(ok)} ok, {len(df) - len(ok)} failed) on {s.where}")
    print(f"wall time {wall:.1f} s (target < 120 s); cpu cores {os.cpu_count()}; "
          f"load average before {load0[0]:.1f}, after {load1[0]:.1f}")
    print(f"simulation time per run: mean {df.sim_s.mean():.2f} s, min {df.sim_s.min():.2f} s, "
          f"max {df.sim_s.max():.2f} s, sum {df.sim_s.sum():.1f} s")
    cpu = df.sim_cpu_s.to_numpy(float)
    print(f"CPU time per run: mean {cpu.mean():.2f} s, max {cpu.max():.2f} s, sum {cpu.sum():.1f} s; on 2 idle "
          f"cores the runs need about {_makespan(cpu, args.workers):.1f} s (longest-first packing)")
    print(f"point overhead outside the simulation (worker side): mean {(df.wall_s - df.sim_s).mean() * 1e3:.1f} ms")
    print(f"study overhead (start-up, warm-up, table): {wall - df.sim_s.sum() / args.workers:.1f} s")
    for _, r in df[df.status != "ok"].iterrows():
        print(f"failed: point {r.point} YM {r.YM} PR {r.PR} VolC {r.VolC} PL {r.PL} RD {r.RD}: {r.error[:100]}")


if __name__ == "__main__":
    main()
