"""Time series of a tissue construct's run folder in µm and hours (the figures of examples/README.md).

Measures, on the principal axes of the whole body (so a rigid rotation of the construct changes nothing):

- every construct: the mean and smallest contact length of the initially neighbouring spheroids
  (:func:`spherofuse.layouts.contact_length`), and the body's rigid rotation rate |ω| (angular momentum over
  the inertia tensor, in 1/τ: a creeping flow has no reason to spin);
- ``ring``: the hole's radius (innermost particle from the ring's axis), the outer radius and the height;
- ``line``: the length and the radius profile (largest radius in 10 slices of the middle 70 %);
- ``sheet``: the in-plane radius and the thickness (whole body and inside 0.3 of the radius).

Usage::

    .venv/bin/spherofuse run examples/tissue_ring.toml --out runs/tissue_ring
    .venv/bin/python benchmarks/measure_tissue_constructs.py runs/tissue_ring ring [--every 5]
"""

from __future__ import annotations

import argparse

import numpy as np

from spherofuse.geometry import nearest_spacing
from spherofuse.io import TrajectoryReader
from spherofuse.layouts import contact_length


def spin_rate(x: np.ndarray, v: np.ndarray, m: np.ndarray) -> float:
    """|ω| of the rigid rotation carrying the body's angular momentum about its centre of mass."""
    c = (m[:, None] * x).sum(0) / m.sum()
    u = v - (m[:, None] * v).sum(0) / m.sum()
    r = x - c
    ang = (m[:, None] * np.cross(r, u)).sum(0)
    inertia = np.einsum("i,ij->", m, r ** 2) * np.eye(3) - np.einsum("i,ij,ik->jk", m, r, r)
    return float(np.linalg.norm(np.linalg.solve(inertia, ang)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder of a tissue construct")
    ap.add_argument("kind", choices=("ring", "line", "sheet"))
    ap.add_argument("--every", type=int, default=5, help="every Nth frame (and the last)")
    args = ap.parse_args()
    with TrajectoryReader(args.run) as tr:
        um, hours = tr.units["length_um"], tr.units["time_h"]
        g = np.asarray(tr.spheroid)
        t = tr.time()
        m = np.asarray(tr.mass, float)
        x0 = tr.positions(0).astype(float)
        n = int(g.max()) + 1
        c0 = np.array([x0[g == i].mean(0) for i in range(n)])
        r = np.asarray(tr.spheroids["radius"], float)
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)
                 if np.linalg.norm(c0[i] - c0[j]) < 1.2 * (r[i] + r[j])]
        spacing = float(np.median(nearest_spacing(x0)))
        frames = list(range(0, tr.n_frames, args.every))
        if frames[-1] != tr.n_frames - 1:
            frames.append(tr.n_frames - 1)
        for f in frames:
            x = tr.positions(f).astype(float)
            d = x - x.mean(0)
            _, axes = np.linalg.eigh(d.T @ d / len(d))
            p = d @ axes  # principal coordinates, smallest variance first
            cl = np.array([contact_length(x, g, i, j, spacing) for i, j in pairs]) * um
            omega = spin_rate(x, tr.velocities(f).astype(float), m)
            line = (f"{t[f]:5.1f} τ {t[f] * hours:5.2f} h  contact {cl.mean():4.0f} µm (min {cl.min():4.0f})  "
                    f"spin {omega:.3f}/τ  ")
            if args.kind == "ring":
                rho = np.hypot(p[:, 1], p[:, 2])
                line += (f"hole radius {rho.min() * um:4.0f} µm, outer {rho.max() * um:4.0f} µm, "
                         f"height {np.ptp(p[:, 0]) * um:4.0f} µm")
            elif args.kind == "line":
                ax, rad = p[:, 2], np.hypot(p[:, 0], p[:, 1])
                edges = np.linspace(ax.min() + 0.15 * np.ptp(ax), ax.max() - 0.15 * np.ptp(ax), 11)
                prof = [rad[(ax >= a) & (ax < b)].max() for a, b in zip(edges[:-1], edges[1:], strict=True)]
                line += (f"length {np.ptp(ax) * um:5.0f} µm, radius {min(prof) * um:4.0f}-{max(prof) * um:4.0f} µm, "
                         f"aspect {np.ptp(ax) / (2 * max(prof)):.2f}")
            else:
                rho = np.hypot(p[:, 1], p[:, 2])
                core = rho < 0.3 * rho.max()
                line += (f"radius {rho.max() * um:4.0f} µm, thickness {np.ptp(p[:, 0]) * um:4.0f} µm "
                         f"(centre {np.ptp(p[core, 0]) * um:4.0f})")
            print(line)


if __name__ == "__main__":
    main()
