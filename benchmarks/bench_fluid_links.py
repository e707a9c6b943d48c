"""Benchmark: adhesion-link bookkeeping cost against the number of contacts (it must grow linearly).

Two flat slabs of particles (a cubic lattice each, different spheroid ids) face each other across a gap
shorter than the contact distance, so every particle of the facing layers has contacts across it.  For slabs of
growing area this times one :meth:`Links.update` (contact pairs from the cross-spheroid CSR list, creep, break,
and the sorted merge) and one force evaluation, and prints the time per contact and per link.  Usage::

    .venv/bin/python benchmarks/bench_fluid_links.py
"""

from __future__ import annotations

import time

import numpy as np

from spherofuse.forces.links import Links
from spherofuse.neighbors import neighbour_list


def slabs(side: int, layers: int = 3, spacing: float = 0.35, gap: float = 0.3):
    g = np.arange(side) * spacing
    z = np.arange(layers) * spacing
    a = np.stack(np.meshgrid(g, g, -z - gap / 2, indexing="ij"), -1).reshape(-1, 3)
    b = np.stack(np.meshgrid(g, g, z + gap / 2, indexing="ij"), -1).reshape(-1, 3)
    x = np.ascontiguousarray(np.vstack([a, b]))
    group = np.repeat([0, 1], len(a)).astype(np.int64)
    return x, group


def main() -> int:
    rng = np.random.default_rng(0)
    print(f"{'particles':>10s} {'contacts':>10s} {'links':>10s} {'update ms':>10s} {'ns/contact':>11s} "
          f"{'forces ms':>10s}")
    for side in (40, 125, 400):
        x, group = slabs(side)
        start, index = neighbour_list(x, 0.45, group, cross_only=True)
        links = Links(len(x), distance=0.42, stiffness=0.1, creep_time=1.0, breaking_strain=0.5, dt=0.01)
        links.update(x, start, index)  # forms them all
        x2 = x + rng.normal(scale=0.01, size=x.shape)
        best = 1e9
        for _ in range(5):
            t = time.perf_counter()
            links.update(x2, start, index)
            best = min(best, time.perf_counter() - t)
        f = np.zeros_like(x)
        t = time.perf_counter()
        links.add_forces(x2, f)
        tf = time.perf_counter() - t
        contacts = len(index) // 2
        print(f"{len(x):>10d} {contacts:>10d} {len(links):>10d} {best * 1e3:>10.3f} {best / contacts * 1e9:>11.1f} "
              f"{tf * 1e3:>10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
