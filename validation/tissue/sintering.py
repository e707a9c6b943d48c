"""Validation: two equal tissue spheroids sintering, against Frenkel (1945) and Pokluda et al. (1997).

Runs the doublet of :mod:`cases` (a0 = 118 µm, γ = 5 mN/m, η = 1e5 Pa·s) for each requested resolution and
numerical Ohnesorge number, and records per frame t/τ, the neck x/a0, the sintering angle from the neck (through
the volume-conserving two-cap geometry) and from the end-to-end length, the volume ratio and the gyration radii.
The references are integrated by :mod:`spherofuse.analysis.sintering` (Pokluda's ODE by an adaptive Runge-Kutta
solve from its small-angle solution; Frenkel's x² = (3/2) a0² t/τ).  Writes ``sintering_<label>.csv`` and
``sintering.png`` beside this file and prints the comparison figures (``sintering_compare.py`` compares the
recorded CSV files: resolutions, numerical inertia, the references).

Usage::

    .venv/bin/python validation/tissue/sintering.py --particles 500 1000 2000 --ohnesorge 3
    .venv/bin/python validation/tissue/sintering.py --particles 500 --theta0 20 --tau 16   # pressed to 20°
    .venv/bin/python validation/tissue/sintering.py --particles 500 --ohnesorge 2.12 3 4.24   # inertia x2, /2
    .venv/bin/python validation/tissue/sintering.py --particles 1000 --theta0 20 --tau 2 --frames 8 --settled --seed 2
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from cases import doublet_scenario, run_doublet

from spherofuse.analysis.sintering import pokluda_angle

HERE = Path(__file__).parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, nargs="+", default=[500, 1000, 2000])
    ap.add_argument("--ohnesorge", type=float, nargs="+", default=[3.0])
    ap.add_argument("--tau", type=float, default=10.0)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--theta0", type=float, default=None,
                    help="start pressed into contact at this sintering angle (deg; default: two touching balls)")
    ap.add_argument("--seed", type=int, default=1, help="the jittered sampling's seed (labels gain _s<seed> if not 1)")
    ap.add_argument("--out", type=Path, default=HERE, help="folder for the outputs (default: beside this file)")
    ap.add_argument("--settled", action="store_true",
                    help="with --theta0: cut each half from a settled liquid drop (labels gain _settled)")
    ap.add_argument("--positions", default=None, help="folder for the per-frame particle positions (npz)")
    args = ap.parse_args()
    if args.settled and args.theta0 is None:
        ap.error("--settled needs --theta0 (it replaces the pressed start's sampling)")
    results = {}
    for n in args.particles:
        for oh in args.ohnesorge:
            label = (f"n{n}_oh{oh:g}" + ("" if args.theta0 is None else f"_th{args.theta0:g}")
                     + ("_settled" if args.settled else "") + ("" if args.seed == 1 else f"_s{args.seed}"))
            res = run_doublet(doublet_scenario(particles=n, duration=args.tau, frames=args.frames, ohnesorge=oh,
                                               seed=args.seed),
                              theta0_deg=args.theta0, keep_positions=args.positions is not None,
                              settled=args.settled)
            if args.positions is not None:
                Path(args.positions).mkdir(parents=True, exist_ok=True)
                np.savez_compressed(Path(args.positions) / f"{label}.npz", positions=res["positions"],
                                    label=res["label"], spacing=res["spacing"], t_tau=res["t_tau"])
            results[label] = res
            cols = ["t_tau", "time_h", "neck", "length", "angle_neck", "angle_length", "volume_ratio", "gyr0",
                    "gyr1", "gyr2"]
            args.out.mkdir(parents=True, exist_ok=True)
            np.savetxt(args.out / f"sintering_{label}.csv", np.column_stack([res[c] for c in cols]), delimiter=",",
                       header=",".join(cols), comments="")
            theta0 = 0.0 if args.theta0 is None else math.radians(args.theta0)
            pok = np.degrees(pokluda_angle(res["t_tau"], theta0=theta0))
            late = res["t_tau"] >= 1.0
            radius = res["gyr0"][-1] / res["gyration_single"], res["gyr2"][-1] / res["gyration_single"]
            print(f"{label}: {res['particles']} particles, {res['steps']} steps, wall {res['wall_s']:.0f} s, CPU "
                  f"{res['cpu_s']:.0f} s; angle at "
                  f"t = 1, 3, 10 τ: {np.interp([1, 3, 10], res['t_tau'], res['angle_neck']).round(1)} (Pokluda "
                  f"{np.degrees(pokluda_angle(np.array([1.0, 3.0, 10.0]), theta0=theta0)).round(1)}); "
                  f"max |angle - Pokluda| for "
                  f"t >= 1 τ {np.abs(res['angle_neck'] - pok)[late].max():.1f}°; final volume ratio "
                  f"{res['volume_ratio'][-1]:.4f}; final gyration radii / single {radius[0]:.3f}-{radius[1]:.3f} "
                  f"(one sphere: 2^(1/3) = 1.260)", flush=True)

    from sintering_compare import plot_curves

    from spherofuse.analysis.sintering import angle_from_gyration

    for res in results.values():
        res["angle_gyration"] = np.degrees(angle_from_gyration(res["gyr2"]))
    plot_curves(results, args.theta0 or 0.0, args.out / "sintering.png")


if __name__ == "__main__":
    main()
