"""Compare the sintering doublet's start: the jittered lattice against the settled liquid, over seeds.

Reads ``sintering_n<N>_oh3_th20[_settled][_s<seed>].csv`` beside this file (written by ``sintering.py --theta0 20
[--settled] --seed S``; seed 1 has no ``_s`` suffix), plots the neck angle against t/τ for each resolution,
start and seed with Pokluda et al. 1997 integrated from 20° (``sintering_seeds.png``), and prints, per
resolution and start, the angles at 1 and 2 τ, their spread over the seeds and the mean's distance to Pokluda,
and the spread of the settled runs' seed-averaged curves across the resolutions, frame by frame.

Usage: ``.venv/bin/python validation/tissue/sintering_seeds.py``
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from spherofuse.analysis.sintering import pokluda_angle

HERE = Path(__file__).parent
PATTERN = re.compile(r"sintering_n(\d+)_oh3_th20(_settled)?(?:_s(\d+))?\.csv$")


def runs() -> dict[tuple[int, str], dict[int, np.ndarray]]:
    out: dict[tuple[int, str], dict[int, np.ndarray]] = {}
    for path in sorted(HERE.glob("sintering_n*_oh3_th20*.csv")):
        m = PATTERN.search(path.name)
        if not m:
            continue
        key = (int(m.group(1)), "settled" if m.group(2) else "jittered")
        out.setdefault(key, {})[int(m.group(3) or 1)] = np.loadtxt(path, delimiter=",", skiprows=1)
    return out


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = runs()
    sizes = sorted({n for n, _ in data})
    theta0 = math.radians(20.0)
    t = np.linspace(0.0, 2.0, 201)
    pok = np.degrees(pokluda_angle(t, theta0=theta0))
    at = np.array([1.0, 2.0])
    pok_at = np.degrees(pokluda_angle(at, theta0=theta0))
    fig, axes = plt.subplots(1, len(sizes), figsize=(4.2 * len(sizes), 3.8), sharey=True, squeeze=False)
    print(f"Pokluda from 20°: {pok_at.round(1)} at t = 1, 2 τ")
    for ax, n in zip(axes[0], sizes, strict=True):
        ax.plot(t, pok, "k--", label="Pokluda from 20°")
        for start, colour in (("jittered", "tab:orange"), ("settled", "tab:blue")):
            seeds = data.get((n, start), {})
            for k, (_seed, d) in enumerate(sorted(seeds.items())):
                w = d[:, 0] <= 2.0 + 1e-9
                ax.plot(d[w, 0], d[w, 4], color=colour, alpha=0.85, lw=1.2,
                        label=f"{start} start ({len(seeds)} seeds)" if k == 0 else None)
            if seeds:
                vals = np.array([np.interp(at, d[:, 0], d[:, 4]) for d in seeds.values()])
                spread = vals.max(axis=0) - vals.min(axis=0)
                print(f"{n:>5} per half, {start:8s} seeds {sorted(seeds)}: angle at 1 τ {vals[:, 0].round(1)}, "
                      f"at 2 τ {vals[:, 1].round(1)}; spread {spread.round(1)}°; mean - Pokluda "
                      f"{(vals.mean(axis=0) - pok_at).round(1)}°")
        ax.set_title(f"2 × {n} particles")
        ax.set_xlabel("t / τ")
        ax.grid(alpha=0.3)
    # the seed-averaged settled curves against each other (every run records the same frame times)
    means = {n: np.mean([d[:, 4] for d in seeds.values()], axis=0)
             for (n, start), seeds in sorted(data.items()) if start == "settled"}
    if len(means) > 1:
        lengths = {len(m) for m in means.values()}
        if len(lengths) == 1:
            stack = np.array(list(means.values()))
            times = next(iter(data[(min(means), "settled")].values()))[:, 0]
            print(f"settled seed means of {sorted(means)} per half: spread across resolutions per frame "
                  f"(t/τ {times.round(2)}): {(stack.max(axis=0) - stack.min(axis=0)).round(1)}°")
    axes[0][0].set_ylabel("neck angle (°)")
    axes[0][0].legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(HERE / "sintering_seeds.png", dpi=110)


if __name__ == "__main__":
    main()
