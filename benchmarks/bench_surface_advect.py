"""Benchmark: mesh a doublet run (2 x ~100 particles, 500 frames) with the paper's ``advect`` method.

Usage::

    .venv/bin/python benchmarks/bench_surface_advect.py [RUN_DIR] [--formats obj,ply,vtk]

Without RUN_DIR a synthetic doublet is written to a temporary folder: two lattice balls of radius 1 (~100
particles each, spacing 0.35, 0.1 apart) that approach, flatten against each other and spin slowly over 500
frames (a smooth non-rigid motion).  With RUN_DIR (e.g. ``spherofuse demo --out /tmp/demo``) that run is
meshed into a temporary output folder.  Prints the wall time, the time per stage and frames per second; the
first run of a fresh checkout also pays the Numba compilation (run it twice for the steady figure).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "surface"))


def synthetic_doublet(run_dir: Path, n_frames: int = 500) -> Path:
    from surface_synth import fusing_doublet_frames, write_trajectory

    frames, sph = fusing_doublet_frames(n_frames=n_frames)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_trajectory(run_dir / "trajectory.h5", frames, sph, [1.0, 1.0], [(-1.05, 0, 0), (1.05, 0, 0)],
                     fields=("density",))
    return run_dir


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", nargs="?")
    ap.add_argument("--formats", default="obj,ply,vtk")
    ap.add_argument("--spacing", type=float, default=None)
    args = ap.parse_args()
    from spherofuse.surface import reconstruct

    with tempfile.TemporaryDirectory() as tmp:
        run = Path(args.run_dir) if args.run_dir else synthetic_doublet(Path(tmp) / "run")
        # warm-up (Numba compilation, cached on disk afterwards) on two frames
        reconstruct(run, method="advect", frames="0:2", out=Path(tmp) / "warm", formats=args.formats, force=True,
                    per_spheroid=True)
        t0 = time.perf_counter()
        c0 = time.process_time()
        result = reconstruct(run, method="advect", spacing=args.spacing, out=Path(tmp) / "out",
                             formats=args.formats, force=True, per_spheroid=True)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        m = result["metrics"]
        n_files = len(os.listdir(Path(tmp) / "out" / "surfaces"))
    print(f"advect benchmark: {len(m)} frames, grid {result['shape']} (h = {result['spacing']:.4g}), "
          f"formats {args.formats}, {n_files} files")
    print(f"  wall time {wall:.1f} s ({len(m) / wall:.1f} frames/s), CPU time {cpu:.1f} s, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for key, val in sorted(result["timings"].items(), key=lambda kv: -kv[1]):
        print(f"  {key:<11s} {val:7.2f} s")
    print(f"  volume frame 0 -> last: {m['volume'].iloc[0]:.4f} -> {m['volume'].iloc[-1]:.4f}; "
          f"bodies {int(m['n_bodies'].iloc[0])} -> {int(m['n_bodies'].iloc[-1])}; "
          f"all watertight: {bool(m['watertight'].all())}")


if __name__ == "__main__":
    main()
