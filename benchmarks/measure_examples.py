"""Run every example of ``examples/`` to its last frame and print the figures of ``examples/README.md``.

For each scenario file (the tissue constructs have their own script, ``measure_tissue_constructs.py``; pass
them by name to include them): ``spherofuse run`` into a temporary folder, then the last frame's morphology
(``spherofuse.analysis.summary.final_row``, the 3D measures ``analyze`` writes) and the run's ``metrics.csv``.
Prints one markdown row per example:

- two spheroids: fusion class and sin²θ, final contact length / initial diameter, centre distance / initial
  diameter;
- more: pairs in contact and the classes of the fused pairs;
- all: the engine's fused-body volume ratio (last frame, and the lowest over the run), the share of particles
  inside another spheroid (largest over the run), the spheroids' own volume ratios, steps and wall time.

Run::

    .venv/bin/python benchmarks/measure_examples.py [--only NAME ...] [--out DIR] [--frames N]

``--frames`` shortens the runs (a smoke check; the README's figures are full runs).
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
#: measured by benchmarks/measure_tissue_constructs.py (long runs in hours)
TISSUE = {"sintering_doublet", "tissue_ring", "tissue_line", "tissue_hexagonal_sheet"}


def _metrics(run: Path) -> dict:
    with (run / "metrics.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    last = rows[-1]

    def col(name):
        return [float(r[name]) for r in rows if r.get(name) not in (None, "")]

    ratios = [float(last[k]) for k in last if k.startswith("volume_ratio_")]
    return {
        "body_last": float(last["body_volume_ratio"]), "body_min": min(col("body_volume_ratio")),
        "overlap_max": max(col("overlap_fraction")), "own_min": min(ratios), "own_max": max(ratios),
    }


def _wall(run: Path) -> tuple[float, int]:
    for line in (run / "run.log").read_text(encoding="utf-8").splitlines():
        if line.startswith("wall time"):
            parts = line.replace(",", "").split()
            return float(parts[2]), int(parts[4])
    return float("nan"), 0


def measure(path: Path, out: Path, frames: int | None) -> str:
    from spherofuse.analysis.summary import final_row
    from spherofuse.scenario import Scenario

    run = out / path.stem
    cmd = [sys.executable, "-m", "spherofuse", "run", str(path), "--out", str(run), "-q", "--force"]
    if frames:
        cmd += ["--set", f"solver.frames={frames}"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        return f"| {path.stem} | run failed (exit {proc.returncode}): {proc.stderr.strip().splitlines()[-1:]} |"
    sc = Scenario.from_toml(run / "scenario.toml")
    row = final_row(run)
    m = _metrics(run)
    wall, steps = _wall(run)
    n = len(sc.spheroids)
    if n == 2:
        diameter = sc.spheroids[0]["radius"] + sc.spheroids[1]["radius"]
        shape = (f"**{row['fusion_class']}** (sin²θ {float(row['sin2_theta']):.2f}), contact "
                 f"{float(row['contact_length']) / diameter:.2f}, centre distance "
                 f"{float(row['com_distance_0_1']) / diameter:.2f} diameters")
    else:
        classes = sorted(str(v) for k, v in row.items()
                         if k.startswith("pair_") and k.endswith("_fusion_class") and "silhouette" not in k)
        fused = {c: classes.count(c) for c in set(classes) if c not in ("none", "")}
        shape = (f"{n} spheroids, {int(float(row.get('n_touching_pairs', 0)))} pairs in contact"
                 + ("; fused pairs " + ", ".join(f"{k} {c}" for c, k in sorted(fused.items())) if fused else ""))
    return (f"| {path.stem} | {shape} | {m['body_last']:.3f} ({m['body_min']:.3f}) | "
            f"{100 * m['overlap_max']:.1f} % | {m['own_min']:.3f}–{m['own_max']:.3f} | {steps} | "
            f"{wall:.1f} s (run {elapsed:.0f} s) |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", help="example names (file stems) to run; default all but the tissue ones")
    ap.add_argument("--out", help="keep the run folders here (default: a temporary folder)")
    ap.add_argument("--frames", type=int, help="shorten every run to this many frames (a smoke check)")
    args = ap.parse_args(argv)
    files = sorted(EXAMPLES.glob("*.toml"))
    if args.only:
        files = [f for f in files if f.stem in set(args.only)]
    else:
        files = [f for f in files if f.stem not in TISSUE]
    print(f"# load average {os.getloadavg()[0]:.1f}, NUMBA_NUM_THREADS {os.environ.get('NUMBA_NUM_THREADS', '-')}")
    print("| example | last frame | body volume last (lowest) | inside another, largest | own volume ratios "
          "| steps | wall |")
    print("|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        for f in files:
            print(measure(f, out, args.frames), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
