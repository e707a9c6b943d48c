"""Validation: arrested coalescence — a tissue with a yield stress stops fusing short of a sphere.

Two equal tissue spheroids pressed to a sintering angle of 20° (the doublet of :mod:`cases`: a0 = 118 µm,
γ = 5 mN/m, η = 1e5 Pa·s, jittered start) with the yield stress τ_y of the Bingham number Bi = τ_y a0 / γ
(``yield_stress`` in Pa = Bi x γ / a0 = Bi x 42.4 Pa), run to ``--tau`` τ.  Below τ_y the tissue is an elastic
solid, above it a liquid of the viscosity η (Saramito's elastic-viscoplastic law with λ = 0, docs/tissue.md).
What the issue asks (Ongenae et al. 2021: fusion stopping short of a sphere): with a yield stress fusion arrests,
and the final angle falls as the yield stress rises.  Measured: the neck angle against t/τ per Bi, the final
angle, and the arrest rate dθ/dt over the last 2 τ against the liquid's (Bi = 0) over its first 2 τ.

Writes ``arrest_n<N>_bi<Bi>.csv`` per run and ``arrest.png`` (the curves with Pokluda's liquid from 20°; the final
angle against Bi) beside this file (or ``--out``), and prints the figures.  ``--start settled`` cuts the pressed
halves from drops settled 2 τ alone (with the material's yield stress), ``--start touching`` starts from two
touching jittered balls (as ``examples/arrested_doublet.toml``); their CSV files gain ``_settled`` /
``_touching`` (and ``_s<seed>`` for another ``--seed``) and stay out of the pressed-start plot
(``starts.py`` compares them across resolutions).

Usage::

    .venv/bin/python validation/tissue/arrest.py --bingham 0 0.25 0.5 1 2 --particles 500 --tau 10
    .venv/bin/python validation/tissue/arrest.py --plot          # only the plot, from the CSV files
    .venv/bin/python validation/tissue/arrest.py --bingham 2 --start settled --tau 2 --frames 16 --out /tmp/a
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
from cases import doublet_scenario, run_doublet

from spherofuse.analysis.sintering import pokluda_angle

HERE = Path(__file__).parent
COLUMNS = ["t_tau", "time_h", "neck", "length", "angle_neck", "angle_length", "volume_ratio", "gyr0", "gyr1",
           "gyr2"]
PATTERN = re.compile(r"arrest_n(\d+)_bi([0-9.]+)\.csv$")
THETA0 = 20.0


def yield_stress_pa(bingham: float, surface_tension=5.0, radius_um=118.0) -> float:
    """τ_y = Bi γ / a0 in Pa (γ in mN/m, a0 in µm)."""
    return bingham * surface_tension * 1e-3 / (radius_um * 1e-6)


#: the doublet's start: ``pressed`` to 20° (jittered lattice, seed 1), ``settled`` (each half cut from a drop
#: settled under its own tension: :func:`cases.settled_pressed_half`, free of the lattice's stall) or ``touching``
#: (two jittered balls, as ``examples/arrested_doublet.toml``); label suffix ``_<start>`` except for ``pressed``
STARTS = ("pressed", "settled", "touching")


def run_case(label: str, material: dict, particles: int, tau: float, frames: int, out: Path,
             start: str = "pressed", seed: int = 1) -> dict:
    """Run the doublet from ``start`` with the extra ``material`` keys; write ``<label>.csv`` into ``out``."""
    res = run_doublet(doublet_scenario(particles=particles, duration=tau, frames=frames, seed=seed, **material),
                      theta0_deg=None if start == "touching" else THETA0, settled=start == "settled")
    np.savetxt(out / f"{label}.csv", np.column_stack([res[c] for c in COLUMNS]), delimiter=",",
               header=",".join(COLUMNS), comments="")
    print(f"{label} {material}: {res['particles']} particles in all, {res['steps']} steps, wall {res['wall_s']:.0f} s; "
          f"neck angle at 1 / 2 / 5 / {tau:g} τ: {np.interp([1, 2, 5, tau], res['t_tau'], res['angle_neck']).round(1)}"
          f" deg, volume ratio {res['volume_ratio'][-1]:.4f}", flush=True)
    return res


def run(bingham: float, particles: int, tau: float, frames: int, out: Path, modulus: float = 0.0,
        start: str = "pressed", seed: int = 1) -> dict:
    """One doublet at Bingham number ``bingham`` from ``start`` (:data:`STARTS`); ``modulus`` (Pa) > 0 replaces the
    numerical G = K/4 of the unyielded tissue (label suffix ``_g<Pa>``); other starts than ``pressed`` and other
    seeds than 1 add ``_<start>`` and ``_s<seed>`` (none of these are in the Bi curves of the plot)."""
    material = {"yield_stress": yield_stress_pa(bingham)} if bingham > 0 else {}
    if modulus > 0:
        material["shear_modulus"] = modulus
    label = (f"arrest_n{particles}_bi{bingham:g}" + (f"_g{modulus:g}" if modulus > 0 else "")
             + (f"_{start}" if start != "pressed" else "") + (f"_s{seed}" if seed != 1 else ""))
    return run_case(label, material, particles, tau, frames, out, start, seed)


def rate(t: np.ndarray, angle: np.ndarray, t0: float, t1: float) -> float:
    """Mean dθ/dt (degrees per τ) over [t0, t1] by a least-squares line."""
    sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    return float(np.polyfit(t[sel], angle[sel], 1)[0])


def load(folder: Path) -> dict[tuple[int, float], np.ndarray]:
    out = {}
    for path in sorted(folder.glob("arrest_n*_bi*.csv")):
        m = PATTERN.search(path.name)
        if m:
            out[(int(m.group(1)), float(m.group(2)))] = np.loadtxt(path, delimiter=",", skiprows=1)
    return out


def summarise(runs: dict[tuple[int, float], np.ndarray]) -> None:
    for n in sorted({k[0] for k in runs}):
        cases = sorted(b for m, b in runs if m == n)
        liquid = runs.get((n, 0.0))
        early = rate(liquid[:, 0], liquid[:, 4], 0.0, 2.0) if liquid is not None else float("nan")
        print(f"{n} particles per spheroid (liquid's mean rate over 0-2 τ: {early:.1f} deg/τ)")
        print("| Bi | τ_y (Pa) | angle at 2 τ | final angle | t_end / τ | rate over the last 2 τ (deg/τ) | "
              "/ liquid's early rate | volume ratio |")
        for b in cases:
            d = runs[(n, b)]
            t, a = d[:, 0], d[:, 4]
            late = rate(t, a, t[-1] - 2.0, t[-1])
            share = f"{late / early:.3f}" if np.isfinite(early) else "-"
            print(f"| {b:g} | {yield_stress_pa(b):.1f} | {np.interp(2.0, t, a):.1f} | {a[-1]:.1f} | {t[-1]:.3g} | "
                  f"{late:.2f} | {share} | {d[-1, 6]:.4f} |")


def plot(runs: dict[tuple[int, float], np.ndarray], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    t_ref = np.linspace(0, max(d[-1, 0] for d in runs.values()), 200)
    ax.plot(t_ref, np.degrees(pokluda_angle(t_ref, theta0=np.radians(THETA0))), "k--", lw=1,
            label="liquid: Pokluda et al. 1997 from 20°")
    cmap = plt.get_cmap("viridis")
    bis = sorted({b for _, b in runs})
    for (n, b), d in sorted(runs.items()):
        colour = cmap(bis.index(b) / max(len(bis) - 1, 1))
        ax.plot(d[:, 0], d[:, 4], color=colour, lw=1.5 if n == 500 else 1.0, ls="-" if n == 500 else ":",
                label=f"Bi = {b:g} ({yield_stress_pa(b):.0f} Pa), {n}/spheroid")
    ax.set_xlabel("t / τ  (τ = η a0 / γ)")
    ax.set_ylabel("sintering angle from the neck (deg)")
    ax.set_ylim(0, 92)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("pressed doublet with a yield stress")
    for n in sorted({k[0] for k in runs}):
        pts = sorted((b, d[-1, 4], d[-1, 0]) for (m, b), d in runs.items() if m == n)
        ends = sorted({round(p[2], 3) for p in pts})
        bx.plot([p[0] for p in pts], [p[1] for p in pts], "o-",
                label=f"{n} particles per spheroid, at {'/'.join(f'{e:g}' for e in ends)} τ")
    bx.set_xlabel("Bingham number Bi = τ_y a0 / γ")
    bx.set_ylabel("sintering angle at the end of the run (deg)")
    bx.set_ylim(0, 92)
    bx.axhline(90, color="grey", lw=0.8, ls=":")
    bx.legend(fontsize=8)
    bx.set_title("the angle reached falls as the yield stress rises")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bingham", type=float, nargs="+", default=[0.0, 0.25, 0.5, 1.0, 2.0])
    ap.add_argument("--particles", type=int, default=500)
    ap.add_argument("--tau", type=float, default=10.0)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--modulus", type=float, default=0.0,
                    help="shear modulus of the unyielded tissue in Pa (default: the numerical K/4)")
    ap.add_argument("--start", choices=STARTS, default="pressed",
                    help="pressed to 20 deg (jittered lattice), settled halves, or touching balls")
    ap.add_argument("--seed", type=int, default=1, help="the sampling's seed (settled: the drops' seeds 2S, 2S+1)")
    ap.add_argument("--plot", action="store_true", help="only summarise and plot the CSV files in --out")
    args = ap.parse_args()
    if not args.plot:
        args.out.mkdir(parents=True, exist_ok=True)
        for b in args.bingham:
            run(b, args.particles, args.tau, args.frames, args.out, args.modulus, args.start, args.seed)
    runs = load(args.out)
    if not runs:  # only runs with a suffix (another start, seed or modulus): not in the Bi curves
        print(f"no pressed-start runs (arrest_n<N>_bi<Bi>.csv) in {args.out}: nothing to plot")
        return
    summarise(runs)
    plot(runs, args.out / "arrest.png")


if __name__ == "__main__":
    main()
