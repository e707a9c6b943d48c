"""Run every example of ``examples/`` to its last frame and print the figures of ``examples/README.md``.

For each scenario file (the tissue constructs have their own script, ``measure_tissue_constructs.py``; pass
them by name to include them): ``spherofuse run`` into a temporary folder, then the last frame's morphology
(``spherofuse.analysis.summary.final_row``, the 3D measures ``analyze`` writes) and the run's ``metrics.csv``.
Prints one markdown row per example, as examples/README.md's table has them (the definitions are there):

- two spheroids: fusion class, sin²θ and contact length of the 3D neck (``measure_pair``, as ``analyze``), the
  contact over the initial diameter, centre distance over the initial diameter;
- more: the initially neighbouring pairs in contact (``layouts.contact_length``), their mean contact, and the
  connected bodies;
- all: the engine's fused-body volume ratio (last frame, and the lowest over the run), the share of particles
  inside another spheroid (largest over the run), the spheroids' own volume ratios, steps and wall time.

Run::

    .venv/bin/python benchmarks/measure_examples.py [--only NAME ...] [--out DIR [--reuse]] [--frames N]

``--frames`` shortens the runs (a smoke check; the README's figures are full runs).
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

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
        "overlap_max": max(col("overlap_fraction")),
        # metrics.csv has per-spheroid volume ratios only for a few spheroids
        "own": f"{min(ratios):.3f}–{max(ratios):.3f}" if ratios else "—",
    }


def _wall(run: Path) -> tuple[float, int]:
    for line in (run / "run.log").read_text(encoding="utf-8").splitlines():
        if line.startswith("wall time"):
            parts = line.replace(",", "").split()
            return float(parts[2]), int(parts[4])
    return float("nan"), 0


def _bodies(n: int, touching: list[tuple[int, int]]) -> int:
    """Connected bodies: spheroids joined by a contact (union-find)."""
    parent = list(range(n))

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in touching:
        parent[root(a)] = root(b)
    return len({root(a) for a in range(n)})


def final_state(run: Path, radii: np.ndarray) -> str:
    """The README's "final state" text of a finished run folder (definitions in examples/README.md)."""
    from spherofuse.analysis.shape3d import measure_pair
    from spherofuse.geometry import nearest_spacing
    from spherofuse.io import TrajectoryReader
    from spherofuse.layouts import contact_length

    with TrajectoryReader(run) as traj:
        x0 = traj.positions(0)
        x = traj.positions(traj.n_frames - 1)
        group = np.asarray(traj.spheroid)
        mass = np.asarray(traj.mass)
    spacing = float(np.median(nearest_spacing(x0)))
    n = int(group.max()) + 1
    centres0 = np.array([x0[group == s].mean(0) for s in range(n)])
    m = _metrics(run)
    volume = (f"body volume {m['body_last']:.3f} (lowest {m['body_min']:.3f}), {100 * m['overlap_max']:.1f} % of "
              f"particles inside another spheroid (largest over the run)")
    if m["own"] != "—":
        volume += f"; spheroid volume ratio {m['own']}"
    if n == 2:
        diameter = float(radii.sum())
        pair = measure_pair(x, group, 0.5 * spacing, spacing=spacing)
        contact = float(pair["contact"])  # the 3D neck, as analyze writes it (the contact of sin²θ)
        centre = float(np.linalg.norm(x[group == 0].mean(0) - x[group == 1].mean(0)))
        return (f"**{pair['fusion_class']}** fusion (sin²θ {float(pair['sin2_theta']):.2f}): final contact length "
                f"{contact:.2f} = {contact / diameter:.2f} of the initial diameter; centre distance "
                f"{centre / diameter:.2f} diameters; {volume}")
    pairs = [(a, b) for a in range(n) for b in range(a + 1, n)
             if np.linalg.norm(centres0[a] - centres0[b]) <= 1.2 * (radii[a] + radii[b])]
    contacts = {(a, b): contact_length(x, group, a, b, spacing, mass) for a, b in pairs}
    touching = [p for p, c in contacts.items() if c > 0.0]
    mean = np.mean([contacts[p] / (radii[p[0]] + radii[p[1]]) for p in touching]) if touching else 0.0
    bodies = _bodies(n, touching)
    return (f"{len(touching)} of {len(pairs)} neighbouring pairs in contact, mean contact {mean:.2f} diameters, "
            f"**{bodies} connected bod{'y' if bodies == 1 else 'ies'}**; {volume}")


def measure(path: Path, out: Path, frames: int | None, reuse: bool = False) -> str:
    from spherofuse.scenario import Scenario

    run = out / path.stem
    if reuse and (run / "run.log").is_file() and "wall time" in (run / "run.log").read_text(encoding="utf-8"):
        sc = Scenario.from_toml(run / "scenario.toml")
        wall, steps = _wall(run)
        return (f"| [`{path.name}`]({path.name}) | {sc['description']} | "
                f"{final_state(run, np.array([s['radius'] for s in sc.spheroids]))}; {steps:,} steps, {wall:.0f} s |")
    cmd = [sys.executable, "-m", "spherofuse", "run", str(path), "--out", str(run), "-q", "--force"]
    if frames:
        cmd += ["--set", f"solver.frames={frames}"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        return f"| {path.stem} | run failed (exit {proc.returncode}): {proc.stderr.strip().splitlines()[-1:]} |"
    sc = Scenario.from_toml(run / "scenario.toml")
    wall, steps = _wall(run)
    state = final_state(run, np.array([s["radius"] for s in sc.spheroids]))
    return (f"| [`{path.name}`]({path.name}) | {sc['description']} | {state}; {steps:,} steps, "
            f"{wall:.0f} s |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", help="example names (file stems) to run; default all but the tissue ones")
    ap.add_argument("--out", help="keep the run folders here (default: a temporary folder)")
    ap.add_argument("--frames", type=int, help="shorten every run to this many frames (a smoke check)")
    ap.add_argument("--reuse", action="store_true", help="measure finished run folders in --out instead of rerunning")
    args = ap.parse_args(argv)
    files = sorted(EXAMPLES.glob("*.toml"))
    if args.only:
        files = [f for f in files if f.stem in set(args.only)]
    else:
        files = [f for f in files if f.stem not in TISSUE]
    print(f"# load average {os.getloadavg()[0]:.1f}, NUMBA_NUM_THREADS {os.environ.get('NUMBA_NUM_THREADS', '-')}")
    print("| file | what | final state |")
    print("|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        for f in files:
            print(measure(f, out, args.frames, args.reuse), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
