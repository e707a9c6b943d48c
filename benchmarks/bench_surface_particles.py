"""Benchmark: one 100,000-particle frame meshed with the ``particles`` method (pysplashsurf).

Usage::

    .venv/bin/python benchmarks/bench_surface_particles.py [N_PARTICLES]

Writes a one-frame synthetic doublet (two touching lattice balls, N/2 particles each) and times
``reconstruct(method="particles")`` for that frame: the construct and both spheroids, metrics and OBJ/PLY/VTK
files included, then splashsurf alone on the construct.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "surface"))


def main() -> None:
    from surface_synth import lattice_ball, write_trajectory

    from spherofuse.surface import reconstruct
    from spherofuse.surface.particles import particle_radius, reconstruct_particles

    n_target = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
    spacing = (2 * 4 / 3 * np.pi / n_target) ** (1 / 3)        # two unit balls holding n_target particles
    a = lattice_ball(spacing=spacing, centre=(-0.95, 0, 0))
    b = lattice_ball(spacing=spacing, centre=(0.95, 0, 0))
    x = np.concatenate([a, b])
    sph = np.concatenate([np.zeros(len(a), int), np.ones(len(b), int)])
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        run.mkdir()
        write_trajectory(run / "trajectory.h5", x[None], sph, [1.0, 1.0], [(-0.95, 0, 0), (0.95, 0, 0)])
        reconstruct_particles(x[:2000], particle_radius(spacing), particle_radius(spacing))   # warm-up
        t0 = time.perf_counter()
        c0 = time.process_time()
        result = reconstruct(run, method="particles", out=Path(tmp) / "out", formats=("obj", "ply", "vtk"),
                             per_spheroid=True)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        t0 = time.perf_counter()
        mesh = reconstruct_particles(x, particle_radius(spacing), result["spacing"])
        alone = time.perf_counter() - t0
    m = result["metrics"].iloc[0]
    print(f"particles benchmark: {len(x)} particles, voxel {result['spacing']:.4g}, load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"  full frame (construct + 2 spheroids + metrics + OBJ/PLY/VTK): {wall:.2f} s wall, "
          f"{cpu:.2f} s CPU")
    print(f"  splashsurf alone on the construct: {alone:.2f} s ({mesh.n_faces} triangles)")
    print(f"  volume {m['volume']:.4f} (particle volume {len(x) * spacing ** 3:.4f}), "
          f"bodies {int(m['n_bodies'])}, "
          f"watertight {bool(m['watertight'])}")
    for key, val in sorted(result["timings"].items(), key=lambda kv: -kv[1]):
        print(f"  {key:<11s} {val:7.2f} s")


if __name__ == "__main__":
    main()
