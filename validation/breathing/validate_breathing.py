"""Breathing of a free elastic sphere against the analytic frequency, at several resolutions.

Usage::

    .venv/bin/python validation/breathing/validate_breathing.py [--counts 100 400 1600] [--law neo_hookean]
        [--poisson 0.45] [--volume-constant 1.4]

One spheroid of the default material (radius 1, E = 1, nu = 0.45, k_v = 1.4, rest density 1) made elastic
(plastic flow off: elastic_limit large), no damping, no other term, given the radial velocity of the
fundamental mode, v = 0.01 j1(k r)/j1(k R) r_hat
and stepped with solver.dt = "auto".  The mean particle distance from the centre oscillates; its frequency is the
best least-squares fit of a + b sin(w t) + c cos(w t).  The analytic fundamental radial mode of a free sphere with
displacement u = j1(k r), k = omega / c_L, c_L^2 = (lambda' + 2 mu) / rho, lambda' = lambda + k_v (the
linearisation of either law), has zero radial traction at r = R:

    (lambda' + 2 mu) x j0(x) - 4 mu j1(x) = 0,   x = k R,   omega = x c_L / R.

Writes ``breathing.csv`` (the radius curves), ``breathing.png`` and prints the relative frequency errors.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from spherofuse import Scenario, Simulation
from spherofuse.forces.elastic import lame

HERE = Path(__file__).resolve().parent


def analytic_omega(youngs, poisson, kv, rho, radius) -> float:
    lam, mu = lame(youngs, poisson)
    lam += kv
    m = lam + 2 * mu

    def g(x):
        j0 = math.sin(x) / x
        j1 = math.sin(x) / x**2 - math.cos(x) / x
        return m * x * j0 - 4 * mu * j1

    lo, hi = 0.5, 0.5
    while g(lo) * g(hi + 0.01) > 0:  # bracket the first root
        hi += 0.01
    hi += 0.01
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if g(lo) * g(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi) * math.sqrt(m / rho) / radius


def breathe(count: int, law: str, periods: float, omega: float, c_long: float, **material):
    """Run one sphere of ``count`` particles; ``material``: keys of the default material to override
    (``poisson_ratio``, ``volume_constant``: ``omega`` and ``c_long`` must be those of the overridden material)."""
    raw = Scenario.default().data
    raw = {**raw, "spheroids": [{**raw["spheroids"][0], "centre": [0.0, 0.0, 0.0], "particles": count}]}
    raw["materials"] = {"cells": {**raw["materials"]["cells"], "law": law, "elastic_limit": 1e6,
                                  "plastic_limit": 0.0, **material}}
    raw["medium"] = {**raw["medium"], "damping": 0.0}
    raw["solver"] = {**raw["solver"], "steps_per_frame": 1}
    sim = Simulation(Scenario.from_dict(raw))
    centre = sim.x.mean(0)
    # the fundamental mode's shape u = j1(k r) r_hat (k = omega / c_L), so that the overtones stay small
    rel = sim.x - centre
    r = np.linalg.norm(rel, axis=1)
    k = omega / c_long
    kr = np.maximum(k * r, 1e-12)
    j1 = np.sin(kr) / kr**2 - np.cos(kr) / kr
    sim.v[:] = 0.01 * (j1 / (np.sin(k) / k**2 - np.cos(k) / k))[:, None] * rel / np.maximum(r, 1e-12)[:, None]
    t_end = periods * 2 * math.pi / omega
    times, radius = [0.0], [float(np.linalg.norm(sim.x - centre, axis=1).mean())]
    while sim.time < t_end:
        sim.advance_frame()
        times.append(sim.time)
        radius.append(float(np.linalg.norm(sim.x - sim.x.mean(0), axis=1).mean()))
    t, r = np.array(times), np.array(radius)
    # least-squares fit of r = a + b sin(w t) + c cos(w t) over a fine scan of w: the best w
    best, w_best = math.inf, omega
    for w in np.linspace(0.5 * omega, 1.5 * omega, 2001):
        basis = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
        res = np.linalg.lstsq(basis, r, rcond=None)[1]
        err = float(res[0]) if len(res) else math.inf
        if err < best:
            best, w_best = err, float(w)
    return t, r, w_best, sim.steps_done, sim.state.dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[100, 400, 1600])
    ap.add_argument("--law", default="neo_hookean", choices=("neo_hookean", "st_venant_kirchhoff"))
    ap.add_argument("--periods", type=float, default=6.0)
    ap.add_argument("--poisson", type=float, default=None, help="Poisson ratio (default: the default material's)")
    ap.add_argument("--volume-constant", type=float, default=None, help="k_v (default: the default material's)")
    ap.add_argument("--out", default=str(HERE))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    overrides = {k: v for k, v in (("poisson_ratio", args.poisson), ("volume_constant", args.volume_constant))
                 if v is not None}
    mat = {**Scenario.default().materials["cells"], **overrides}
    omega = analytic_omega(mat["youngs_modulus"], mat["poisson_ratio"], mat["volume_constant"],
                           mat["rest_density"], 1.0)
    lam, mu = lame(mat["youngs_modulus"], mat["poisson_ratio"])
    c_long = math.sqrt((lam + mat["volume_constant"] + 2 * mu) / mat["rest_density"])
    print(f"analytic omega {omega:.5g} (period {2 * math.pi / omega:.5g})")
    curves = {}
    for c in args.counts:
        t, r, w, steps, dt = breathe(c, args.law, args.periods, omega, c_long, **overrides)
        curves[c] = (t, r)
        print(f"{c:5d} particles: omega {w:.5g}, error {100 * (w / omega - 1):+.2f} % ({steps} steps, dt {dt:.4g})")
    with (out / "breathing.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["particles", "time", "mean_radius"])
        for c, (t, r) in curves.items():
            for a, b in zip(t, r, strict=True):
                w.writerow([c, f"{a:.6g}", f"{b:.8g}"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for c, (t, r) in curves.items():
        ax.plot(t, (r - r.mean()) / r.mean(), label=f"{c} particles")
    ta = np.linspace(0, curves[args.counts[-1]][0][-1], 400)
    ax.plot(ta, 0.01 / omega * np.sin(omega * ta) * 0.75, "k:", label="analytic frequency (amplitude scaled)")
    ax.set_xlabel("time")
    ax.set_ylabel("mean radius, relative change")
    ax.set_title(f"Free sphere breathing ({args.law})")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "breathing.png", dpi=120)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
