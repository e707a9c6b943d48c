"""Benchmark: a 1,000-run study of a tiny doublet: flat memory, a correct table, overhead per run < 0.5 s.

The study (written to a temporary folder) is a 10 x 10 x 10 factorial over Young's modulus, pull strength and
damping of a doublet of 2 x 20 particles with 3 frames of 5 steps, so the simulation itself is a few tens of
milliseconds and what remains is the study's own cost per run: scheduling on Dask, resolving the scenario on the
worker, the run folder's bookkeeping, point.json, and reading the results back into the table.

Prints the resident memory of the parent and of the workers every 100 runs, the overhead per run, and checks
the table against the run folders (every row: its parameters and its final metrics equal metrics.csv).

    .venv/bin/python benchmarks/bench_studies_overhead.py [--workers 2] [--runs 1000] [--in-process]
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import psutil

from spherofuse.studies.execute import Executor
from spherofuse.studies.spec import load_study
from spherofuse.studies.sweep import execute_points, pending_points, prepare_study_dir, run_dir_of
from spherofuse.studies.table import assemble, write_table

STUDY = """
[study]
name = "overhead"

[fixed]
"spheroids.*.particles" = 20
"solver.frames" = 3
"solver.steps_per_frame" = 5

[[axes]]
parameter = "materials.cells.youngs_modulus"
num = {n}
min = 0.5
max = 3.5

[[axes]]
parameter = "interactions.pull.strength"
num = {n}
min = 0.01
max = 0.1

[[axes]]
parameter = "medium.damping"
num = {n}
min = 0.005
max = 0.05
"""


def rss_mb(proc: psutil.Process) -> tuple[float, float]:
    parent = proc.memory_info().rss / 2**20
    kids = 0.0
    for c in proc.children(recursive=True):
        try:
            kids += c.memory_info().rss / 2**20
        except psutil.Error:
            pass
    return parent, kids


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--in-process", action="store_true")
    args = ap.parse_args()
    n = round(args.runs ** (1 / 3))
    me = psutil.Process()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "overhead.toml"
        path.write_text(STUDY.format(n=n), encoding="utf-8")
        study = load_study(path)
        points = study.points()
        out = prepare_study_dir(Path(tmp) / "out", True, study)
        queue, skipped = pending_points(points, out)
        samples = []
        count = [0]

        def on_done(spec, rec):
            count[0] += 1
            if count[0] % 100 == 0 or count[0] == 1:
                samples.append((count[0], *rss_mb(me)))

        with Executor(workers=None if args.in_process else args.workers, in_process=args.in_process) as ex:
            slots = ex.slots
            t0 = time.perf_counter()
            done, failed = execute_points(queue, skipped, len(points), out, ex, quiet=True, on_done=on_done)
            run_wall = time.perf_counter() - t0
        t1 = time.perf_counter()
        df = assemble(points, [run_dir_of(out, p) for p in points], out, study.axes, study.outputs)
        write_table(df, out)
        table_s = time.perf_counter() - t1
        # correctness: every row against its run folder and its point
        bad = 0
        for p, (_, row) in zip(points, df.iterrows(), strict=True):
            m = pd.read_csv(out / row.run_dir / "metrics.csv")
            same = (row.digest == p.digest and row.status == "ok"
                    and row["materials.cells.youngs_modulus"] == p.values["materials.cells.youngs_modulus"]
                    and row.final_com_distance_0_1 == m.com_distance_0_1.iloc[-1]
                    and row.final_kinetic_energy == m.kinetic_energy.iloc[-1])
            bad += not same
    print(f"{len(df)} runs ({done} ok, {failed} failed) on {slots} worker(s); table rows checked against run "
          f"folders: {len(df) - bad} correct, {bad} wrong")
    sim = df.sim_s.to_numpy(float)
    print(f"run phase {run_wall:.1f} s; simulation (run_scenario) per run: mean {sim.mean() * 1e3:.1f} ms "
          f"(cpu {df.sim_cpu_s.mean() * 1e3:.1f} ms)")
    per_run_total = run_wall * slots / len(df)
    print(f"overhead per run outside the simulation: {(per_run_total - sim.mean()) * 1e3:.1f} ms "
          f"(= run phase x {slots} workers / runs - simulation time); worker side only "
          f"{(df.wall_s - df.sim_s).mean() * 1e3:.2f} ms; table assembly {table_s / len(df) * 1e3:.2f} ms per run")
    print("memory (MB resident) after k runs: k, parent, workers")
    for k, p_mb, w_mb in samples:
        print(f"  {k:5d} {p_mb:8.1f} {w_mb:8.1f}")
    first = next((s for s in samples if s[0] >= 100), samples[0])
    last = samples[-1]
    print(f"growth from run {first[0]} to {last[0]}: parent {last[1] - first[1]:+.1f} MB, "
          f"workers {last[2] - first[2]:+.1f} MB; load average {os.getloadavg()[0]:.1f}")
    assert bad == 0 and not math.isnan(float(np.mean(sim)))


if __name__ == "__main__":
    main()
