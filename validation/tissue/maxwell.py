"""Validation: a viscoelastic (Maxwell) tissue, whose viscosity η stays its long-time viscosity.

The pressed doublet of :mod:`arrest` (2 x 500 particles, 20°, a0 = 118 µm, γ = 5 mN/m, η = 1e5 Pa·s) with a
Maxwell element of shear modulus G and relaxation time λ carrying the share G λ / η = ``--share`` of the
viscosity (the rest Newtonian; docs/tissue.md).  The limit to check: as λ → 0 the element is a viscosity G λ
and the tissue the liquid of viscosity η, so the neck curve must approach the liquid's (Bi = 0 of arrest.py); at
λ of the order of τ the elasticity shows.  Prints, per λ, the largest difference of the neck angle from the
liquid's over 0.25-4 τ, and plots ``maxwell_n<N>.png``.

Usage::

    .venv/bin/python validation/tissue/maxwell.py --lam 0.05 0.2 1 --share 0.5   # λ in τ
    .venv/bin/python validation/tissue/maxwell.py --plot
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
from arrest import HERE, THETA0, run, run_case

from spherofuse.analysis.sintering import pokluda_angle

#: τ of the doublet in hours and γ / a0 in Pa (a0 = 118 µm, γ = 5 mN/m, η = 1e5 Pa·s)
TAU_H = 1e5 * 118e-6 / 5e-3 / 3600.0
STRESS_PA = 5e-3 / 118e-6
PATTERN = re.compile(r"maxwell_n(\d+)_share([0-9.]+)_lam([0-9.]+)\.csv$")


def material(lam_tau: float, share: float) -> dict:
    """shear_modulus (Pa) and relaxation_time (h) of the element with λ = ``lam_tau`` τ and G λ = share x η."""
    return {"shear_modulus": share / lam_tau * STRESS_PA, "relaxation_time": lam_tau * TAU_H}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lam", type=float, nargs="+", default=[0.05, 0.2, 1.0], help="relaxation times in τ")
    ap.add_argument("--share", type=float, default=0.5, help="G λ / η")
    ap.add_argument("--particles", type=int, default=500)
    ap.add_argument("--tau", type=float, default=4.0)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--liquid", type=Path, default=None,
                    help="the liquid's CSV (default: arrest_n<N>_bi0.csv in --out, run to 10 τ if missing)")
    ap.add_argument("--plot", action="store_true", help="only compare and plot the CSV files in --out")
    args = ap.parse_args()
    liquid_path = args.liquid or args.out / f"arrest_n{args.particles}_bi0.csv"
    if not args.plot:
        if not liquid_path.exists():
            run(0.0, args.particles, 10.0, 40, args.out)
        for lam in args.lam:
            run_case(f"maxwell_n{args.particles}_share{args.share:g}_lam{lam:g}", material(lam, args.share),
                     args.particles, args.tau, args.frames, args.out)
    liquid = np.loadtxt(liquid_path, delimiter=",", skiprows=1)
    runs = {}
    for path in sorted(args.out.glob(f"maxwell_n{args.particles}_share*_lam*.csv")):
        m = PATTERN.search(path.name)
        if m:
            runs[(float(m.group(2)), float(m.group(3)))] = np.loadtxt(path, delimiter=",", skiprows=1)
    print(f"{args.particles} particles per spheroid; neck angle against the liquid's (same η), 0.25 τ onward")
    print("| G λ / η | λ (τ) | λ (h) | G (Pa) | angle at 1 / 2 / 4 τ | liquid's | max abs difference |")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    t_end = max([d[-1, 0] for d in runs.values()] + [4.0])
    ref = liquid[liquid[:, 0] <= t_end + 1e-9]
    ax.plot(ref[:, 0], ref[:, 4], "k-", lw=2, label="liquid (Newtonian η)")
    t_ref = np.linspace(0, t_end, 200)
    ax.plot(t_ref, np.degrees(pokluda_angle(t_ref, theta0=np.radians(THETA0))), "k--", lw=1,
            label="Pokluda et al. 1997 from 20°")
    for (share, lam), d in sorted(runs.items()):
        t, a = d[:, 0], d[:, 4]
        sel = t >= 0.25 - 1e-9
        base = np.interp(t, liquid[:, 0], liquid[:, 4])
        gm = material(lam, share)
        at = np.interp([1, 2, 4], t, a).round(1)
        print(f"| {share:g} | {lam:g} | {lam * TAU_H:.3g} | {gm['shear_modulus']:.3g} | {at} | "
              f"{np.interp([1, 2, 4], t, base).round(1)} | {np.abs(a - base)[sel].max():.2f} |")
        ax.plot(t, a, lw=1.2, label=f"Maxwell share {share:g}, λ = {lam:g} τ ({gm['shear_modulus']:.0f} Pa)")
    ax.set_xlabel("t / τ  (τ = η a0 / γ, η the long-time viscosity)")
    ax.set_ylabel("sintering angle from the neck (deg)")
    ax.set_ylim(0, 92)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"viscoelastic tissue, 2 x {args.particles} particles", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out / f"maxwell_n{args.particles}.png", dpi=110)
    print(f"wrote {args.out / f'maxwell_n{args.particles}.png'}")


if __name__ == "__main__":
    main()
