"""Validation: two equal tissue spheroids sintering, against Frenkel (1945) and Pokluda et al. (1997).

Runs the doublet of :mod:`cases` (a0 = 118 µm, γ = 5 mN/m, η = 1e5 Pa·s) for each requested resolution and
numerical Ohnesorge number, and records per frame t/τ, the neck x/a0, the sintering angle from the neck (through
the volume-conserving two-cap geometry) and from the end-to-end length, the volume ratio and the gyration radii.
The references are integrated by :mod:`spherofuse.analysis.sintering` (Pokluda's ODE by an adaptive Runge-Kutta
solve from its small-angle solution; Frenkel's x² = (3/2) a0² t/τ).  Writes ``sintering_<label>.csv`` and
``sintering.png`` beside this file and prints the comparison figures.

Usage::

    .venv/bin/python validation/tissue/sintering.py --particles 500 1000 2000 --ohnesorge 3
    .venv/bin/python validation/tissue/sintering.py --particles 500 --ohnesorge 2.12 3 4.24   # inertia x2, /2
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from cases import doublet_scenario, run_doublet

from spherofuse.analysis.sintering import angle_from_neck, frenkel_neck, pokluda_angle

HERE = Path(__file__).parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, nargs="+", default=[500, 1000, 2000])
    ap.add_argument("--ohnesorge", type=float, nargs="+", default=[3.0])
    ap.add_argument("--tau", type=float, default=10.0)
    ap.add_argument("--frames", type=int, default=40)
    args = ap.parse_args()
    results = {}
    for n in args.particles:
        for oh in args.ohnesorge:
            label = f"n{n}_oh{oh:g}"
            res = run_doublet(doublet_scenario(particles=n, duration=args.tau, frames=args.frames, ohnesorge=oh))
            results[label] = res
            cols = ["t_tau", "time_h", "neck", "length", "angle_neck", "angle_length", "volume_ratio", "gyr0",
                    "gyr1", "gyr2"]
            np.savetxt(HERE / f"sintering_{label}.csv", np.column_stack([res[c] for c in cols]), delimiter=",",
                       header=",".join(cols), comments="")
            pok = np.degrees(pokluda_angle(res["t_tau"]))
            late = res["t_tau"] >= 1.0
            radius = res["gyr0"][-1] / res["gyration_single"], res["gyr2"][-1] / res["gyration_single"]
            print(f"{label}: {res['particles']} particles, {res['steps']} steps, wall {res['wall_s']:.0f} s; angle at "
                  f"t = 1, 3, 10 τ: {np.interp([1, 3, 10], res['t_tau'], res['angle_neck']).round(1)} (Pokluda "
                  f"{np.degrees(pokluda_angle(np.array([1.0, 3.0, 10.0]))).round(1)}); max |angle - Pokluda| for "
                  f"t >= 1 τ {np.abs(res['angle_neck'] - pok)[late].max():.1f}°; final volume ratio "
                  f"{res['volume_ratio'][-1]:.4f}; final gyration radii / single {radius[0]:.3f}-{radius[1]:.3f} "
                  f"(one sphere: 2^(1/3) = 1.260)", flush=True)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.linspace(0.0, args.tau, 400)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    a.plot(t, np.degrees(pokluda_angle(t)), "k-", lw=2, label="Pokluda et al. 1997 (modified Frenkel)")
    early = t <= 1.0
    a.plot(t[early], np.degrees(angle_from_neck(frenkel_neck(t[early]))), "k--", label="Frenkel 1945 (early)")
    for label, res in results.items():
        a.plot(res["t_tau"], res["angle_neck"], label=label)
        b.plot(res["t_tau"], res["neck"], label=label)
    b.plot(t[early], frenkel_neck(t[early]), "k--", label="Frenkel x/a0 = sqrt(3t/2τ)")
    from spherofuse.analysis.sintering import cap_radius

    th = pokluda_angle(t)
    b.plot(t, cap_radius(th) * np.sin(th), "k-", lw=2, label="Pokluda a(θ) sin θ")
    a.set_xlabel("t / τ")
    a.set_ylabel("sintering angle θ (deg)")
    b.set_xlabel("t / τ")
    b.set_ylabel("neck radius x / a0")
    a.legend(fontsize=7)
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(HERE / "sintering.png", dpi=120)


if __name__ == "__main__":
    main()
