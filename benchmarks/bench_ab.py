"""Old code against new, interleaved: step throughput of the solid or fluid doublet (issue 15's A/B figures).

Runs one short measuring process per round, alternating between the source tree under test (this checkout) and
an older one (``--old-src``: a ``src`` folder, e.g. from ``git archive main src | tar -x -C /tmp/old``), so both
see the same machine load; keeps the best round of each.  Each process sets the doublet up, warms up (compiled
code is cached), times ``--steps`` steps and reports wall and CPU seconds per step (``time.process_time``: the
fair figure on a shared machine).  Prints M particle-steps/s wall and per CPU-second, new/old, and the load.
Run::

    .venv/bin/python benchmarks/bench_ab.py --old-src /tmp/old/src --model fluid --sizes 20000 200000
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
NEW_SRC = HERE.parent / "src"

CHILD = r"""
import json, sys, time
sys.path.insert(0, {bench!r})
import numba
from spherofuse.simulation import Simulation
model, n, steps, threads = {model!r}, {n}, {steps}, {threads}
if model == "solid":
    from bench_solid_step import doublet
    sc = doublet(n, threads)
else:
    from bench_fluid_step import scenario
    sc = scenario(n).with_overrides({{"solver.threads": threads}})
sim = Simulation(sc)
sim.step(3)
w0, c0 = time.perf_counter(), time.process_time()
sim.step(steps)
print(json.dumps({{"n": sim.n, "wall": (time.perf_counter() - w0) / steps, "cpu": (time.process_time() - c0) / steps}}))
"""


def run(src: Path, model: str, n: int, steps: int, threads: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src))
    code = CHILD.format(bench=str(HERE), model=model, n=n, steps=steps, threads=threads)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old-src", type=Path, required=True, help="the older tree's src folder")
    parser.add_argument("--model", choices=["solid", "fluid"], default="fluid")
    parser.add_argument("--sizes", nargs="+", type=int, default=[20_000, 200_000])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds per tree (best kept)")
    args = parser.parse_args(argv)
    for n in args.sizes:
        steps = max(5, min(200, 1_000_000 // n))
        best = {"old": None, "new": None}
        for _ in range(args.rounds):
            for name, src in (("old", args.old_src), ("new", NEW_SRC)):
                r = run(src, args.model, n, steps, args.threads)
                if best[name] is None or r["wall"] < best[name]["wall"]:
                    best[name] = r
        o, w = best["old"], best["new"]
        print(f"{args.model} N = {w['n']:>7d}, {args.threads} thread(s), {steps} steps, best of {args.rounds}: "
              f"old {o['n'] / o['wall'] / 1e6:5.2f} M/s wall {o['n'] / o['cpu'] / 1e6:5.2f} M/CPU-s, "
              f"new {w['n'] / w['wall'] / 1e6:5.2f} M/s wall {w['n'] / w['cpu'] / 1e6:5.2f} M/CPU-s, "
              f"new/old {o['wall'] / w['wall']:4.2f} wall {o['cpu'] / w['cpu']:4.2f} CPU; "
              f"load {os.getloadavg()[0]:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
