"""Validation: how the start of a tissue doublet decides its convergence over resolutions (liquid and yield stress).

Reads the CSV files of two scripts beside this one (no runs here) and plots them against Pokluda et al. (1997):

- the liquid from two *touching* spheroids (the examples' start), 125 / 500 / 2,000 particles each, from the
  jittered lattice (``arrest.py --bingham 0 --start touching --tau 2 --frames 16 --particles N``:
  ``arrest_n<N>_bi0_touching``) and, at 500 / 1,000 / 2,000, from two drops each settled 2 τ alone under its own
  tension (``sintering.py --theta0 0 --settled --tau 2 --frames 16 --particles N``:
  ``sintering_n<N>_oh3_th0_settled``), against Pokluda's curve from contact;
- the yield stress across resolutions: Bi = 2 from the settled pressed start (``arrest.py --bingham 2 --start
  settled --tau 2 --frames 16 --particles N``) and Bi = 1 from touching jittered balls (``arrest.py --bingham 1
  --start touching --tau 2 --frames 16 --particles N``).

Give those scripts ``--out DIR`` (and copy the CSV files here): they also redraw their own plots in it.  Single
seeds, 2 τ: what the comparison can and cannot show is in ``results.md`` section 10.

Writes ``starts.png`` beside this file and prints the angles at 0.5, 1 and 2 τ with their spread over the
resolutions.  Usage::

    .venv/bin/python validation/tissue/starts.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spherofuse.analysis.sintering import pokluda_angle

HERE = Path(__file__).parent
TIMES = (0.5, 1.0, 2.0)
#: (panel, label, file pattern with {n}, resolutions, start angle of Pokluda's curve or None)
SERIES = [
    ("liquid", "jittered lattice, touching", "arrest_n{n}_bi0_touching.csv", (125, 500, 2000)),
    ("liquid", "settled drops, touching", "sintering_n{n}_oh3_th0_settled.csv", (500, 1000, 2000)),
    ("yield", "Bi = 2, settled pressed to 20°", "arrest_n{n}_bi2_settled.csv", (500, 1000, 2000)),
    ("yield", "Bi = 1, jittered lattice, touching", "arrest_n{n}_bi1_touching.csv", (125, 500, 2000)),
]


def load(pattern: str, n: int) -> np.ndarray | None:
    path = HERE / pattern.format(n=n)
    return np.loadtxt(path, delimiter=",", skiprows=1) if path.exists() else None


def summarise() -> None:
    for panel, label, pattern, sizes in SERIES:
        rows = {n: d for n in sizes if (d := load(pattern, n)) is not None}
        if not rows:
            continue
        print(f"{label} ({panel}): neck angle (deg) at t/τ = {', '.join(f'{t:g}' for t in (0.0, *TIMES))}")
        at = {n: np.interp((0.0, *TIMES), d[:, 0], d[:, 4]) for n, d in rows.items()}
        for n, a in at.items():
            print(f"  {n:>5} per spheroid: {' / '.join(f'{v:.1f}' for v in a)}   volume {rows[n][-1, 6]:.4f}")
        spread = np.ptp(np.array(list(at.values())), axis=0)
        print(f"  spread over the resolutions: {' / '.join(f'{v:.1f}' for v in spread)}")
    print("Pokluda from contact at 0.5 / 1 / 2 τ:",
          " / ".join(f"{v:.1f}" for v in np.degrees(pokluda_angle(np.array(TIMES), theta0=0.0))))


def plot(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {125: ":", 500: "--", 1000: "-.", 2000: "-"}
    t = np.linspace(0.0, 2.0, 200)
    axes[0].plot(t, np.degrees(pokluda_angle(t, theta0=0.0)), "k", lw=2.5, alpha=0.35,
                 label="Pokluda et al. 1997 from contact")
    colours = {}
    for panel, label, pattern, sizes in SERIES:
        ax = axes[0] if panel == "liquid" else axes[1]
        colour = colours.setdefault(label, f"C{len(colours)}")
        for n in sizes:
            d = load(pattern, n)
            if d is not None:
                ax.plot(d[:, 0], d[:, 4], color=colour, ls=styles[n], lw=1.4, label=f"{label}, {n}/spheroid")
    axes[0].set_title("liquid from touching spheroids: the start decides")
    axes[1].set_title("yield stress across resolutions")
    for ax in axes:
        ax.set_xlabel("t / τ  (τ = η a0 / γ)")
        ax.set_ylabel("sintering angle from the neck (deg)")
        ax.set_ylim(0, 80)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    summarise()
    plot(HERE / "starts.png")


if __name__ == "__main__":
    main()
