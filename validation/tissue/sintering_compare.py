"""Compare recorded sintering-doublet runs (``sintering_<label>.csv`` beside this file): resolutions, numerical
inertia, and the references integrated from the same initial angle.

Angle definition (the same throughout, ``--angle neck``, the default): Pokluda's own, the angle θ whose
volume-conserving two-cap doublet has the measured neck radius, a(θ) sin θ = x (``angle_from_neck``), x the
particle cross-section radius at the mid-plane between the two halves' centres of mass (``doublet_geometry``: the
outermost particle within 0.75 spacing of the plane, plus half a spacing). A maximum over a few particles: it
reads 27.5-29.5° for the 20° pressed doublet at rest (the cusp of the sharp neck within 0.75 spacing), and single
particles sticking out of a disordered surface move it. The shape measure beside it (``--angle gyration``): the
angle whose two-cap doublet has the measured axial gyration radius sqrt(5 λ_max) of all particles
(``angle_from_gyration``; the pressed samplings at rest read 19.1-21.0° for 20°): it follows the shrinkage of
the whole body, which in the simulations lags the neck (the neck fills in before the body shortens), so the two
angles differ when the shape is not two caps. References: Pokluda et al. 1997
integrated from θ0 at t = 0, Frenkel's x² = x0² + (3/2) a0² t/τ with x0 = a(θ0) sin θ0 (the early law shifted to
the same initial neck).

Usage::

    .venv/bin/python validation/tissue/sintering_compare.py --theta0 20 \\
        --resolution n500_oh3_th20 n1000_oh3_th20 n2000_oh3_th20 \\
        --inertia n500_oh3_th20 n500_oh2.12_th20 n500_oh4.24_th20
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from spherofuse.analysis.sintering import (
    angle_from_gyration,
    angle_from_neck,
    cap_radius,
    frenkel_neck,
    pokluda_angle,
)

HERE = Path(__file__).parent


ANGLE = "angle_neck"


def load(label: str) -> dict[str, np.ndarray]:
    data = np.genfromtxt(HERE / f"sintering_{label}.csv", delimiter=",", names=True)
    out = {k: np.asarray(data[k]) for k in data.dtype.names}
    out["angle_gyration"] = np.degrees(angle_from_gyration(out["gyr2"]))
    return out


def max_difference(runs: dict[str, dict], key: str, t_min: float, relative: bool = False) -> tuple[float, float]:
    """Largest difference of ``key`` between any two runs over their common times t >= ``t_min`` (interpolated
    on the first run's frames); returns (difference, time)."""
    labels = list(runs)
    t_end = min(r["t_tau"][-1] for r in runs.values())
    t = runs[labels[0]]["t_tau"]
    t = t[(t >= t_min) & (t <= t_end + 1e-9)]
    curves = np.array([np.interp(t, runs[k]["t_tau"], runs[k][key]) for k in labels])
    spread = curves.max(axis=0) - curves.min(axis=0)
    if relative:
        spread = spread / curves.mean(axis=0)
    k = int(np.argmax(spread))
    return float(spread[k]), float(t[k])


def plot_curves(runs: dict[str, dict], theta0_deg: float, path: Path, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    theta0 = math.radians(theta0_deg)
    t_end = max(r["t_tau"][-1] for r in runs.values())
    t = np.linspace(0.0, t_end, 400)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    pok = pokluda_angle(t, theta0=theta0)
    x0 = float(cap_radius(theta0) * math.sin(theta0))
    early = t <= 1.0
    a.plot(t, np.degrees(pok), "k-", lw=2, label=f"Pokluda et al. 1997 from {theta0_deg:g}°")
    a.plot(t[early], np.degrees(angle_from_neck(frenkel_neck(t[early], x0=x0))), "k--",
           label="Frenkel 1945, same initial neck")
    for label, res in runs.items():
        a.plot(res["t_tau"], res[ANGLE], label=label)
        a.plot(res["t_tau"], res["angle_gyration" if ANGLE == "angle_neck" else "angle_neck"], ":",
               color=a.lines[-1].get_color(), lw=0.8)
        b.plot(res["t_tau"], res["gyr2"], label=f"{label} largest")
        b.plot(res["t_tau"], res["gyr0"], ":", color=b.lines[-1].get_color(), label=f"{label} smallest")
    b.axhline(2 ** (1 / 3), color="k", ls="--", label="one sphere 2^(1/3) a0")
    a.set_xlabel("t / τ")
    other = "gyration" if ANGLE == "angle_neck" else "neck"
    a.set_ylabel(f"θ (deg): from the {ANGLE[6:]} (solid), the {other} (dotted)")
    b.set_xlabel("t / τ")
    b.set_ylabel("gyration radii sqrt(5λ) / a0")
    a.legend(fontsize=7)
    b.legend(fontsize=6)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def summary(runs: dict[str, dict], theta0_deg: float, times=(0.25, 0.5, 1, 2, 3, 5, 10, 16)) -> str:
    theta0 = math.radians(theta0_deg)
    lines = ["| t/τ | " + " | ".join(f"{k}: θ {ANGLE[6:]} (other)" for k in runs) + " | Pokluda |",
             "|---" * (len(runs) + 2) + "|"]
    for t in times:
        if t > max(r["t_tau"][-1] for r in runs.values()) + 1e-9:
            continue
        other = "angle_gyration" if ANGLE == "angle_neck" else "angle_neck"
        cells = [f"{np.interp(t, r['t_tau'], r[ANGLE]):.1f} ({np.interp(t, r['t_tau'], r[other]):.1f})"
                 if t <= r["t_tau"][-1] + 1e-9 else "-" for r in runs.values()]
        pok = math.degrees(pokluda_angle(np.array([t]), theta0=theta0)[0])
        lines.append(f"| {t:g} | " + " | ".join(cells) + f" | {pok:.1f} |")
    for label, r in runs.items():
        pok = np.degrees(pokluda_angle(r["t_tau"], theta0=theta0))
        dev = r[ANGLE] - pok
        lines.append(f"- {label}: to {r['t_tau'][-1]:g} τ; angle − Pokluda from {dev.min():+.1f}° to "
                     f"{dev.max():+.1f}°; "
                     f"volume ratio {r['volume_ratio'].min():.4f}-{r['volume_ratio'].max():.4f}; final gyration "
                     f"radii {r['gyr0'][-1]:.3f}, {r['gyr1'][-1]:.3f}, {r['gyr2'][-1]:.3f} a0 (sphere 1.260)")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--theta0", type=float, default=20.0)
    ap.add_argument("--resolution", nargs="*", default=[])
    ap.add_argument("--inertia", nargs="*", default=[], help="the reference run first, then the others")
    ap.add_argument("--t-min", type=float, default=0.25, help="compare curves from this t/τ on")
    ap.add_argument("--angle", choices=["neck", "gyration"], default="neck")
    args = ap.parse_args()
    global ANGLE
    ANGLE = f"angle_{args.angle}"
    if args.resolution:
        runs = {k: load(k) for k in args.resolution}
        print(summary(runs, args.theta0))
        d, t = max_difference(runs, ANGLE, args.t_min)
        print(f"resolution: largest angle spread {d:.2f}° at {t:g} τ (t >= {args.t_min:g} τ)")
        plot_curves(runs, args.theta0, HERE / "sintering.png", "resolution")
    if args.inertia:
        runs = {k: load(k) for k in args.inertia}
        print(summary(runs, args.theta0))
        ref = args.inertia[0]
        for k in args.inertia[1:]:
            pair = {ref: runs[ref], k: runs[k]}
            d, t = max_difference(pair, ANGLE, args.t_min)
            r, tr = max_difference(pair, ANGLE, args.t_min, relative=True)
            n, tn = max_difference(pair, "neck", args.t_min, relative=True)
            print(f"inertia {k} vs {ref}: max |Δθ| {d:.2f}° at {t:g} τ, relative {100 * r:.2f} % at {tr:g} τ, "
                  f"neck relative {100 * n:.2f} % at {tn:g} τ")
        plot_curves(runs, args.theta0, HERE / "sintering_inertia.png", "numerical inertia")


if __name__ == "__main__":
    main()
