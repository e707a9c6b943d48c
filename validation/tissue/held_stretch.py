"""Diagnostic: a tissue drop held stretched by an extensional body force, then released (l = 2 relaxation).

Where ``laplace_and_relaxation.py`` stretches a settled drop affinely (which also deforms its particle
arrangement), here the drop is stretched by flow: a body force with the acceleration k (x, -y/2, -z/2) about the
drop's centre (no net force or torque) acts for ``--hold`` τ from the resting sphere, then is switched off and the
deformation D = (a_x - a_perp)/(a_x + a_perp) of the gyration tensor is recorded as it relaxes.  For a Newtonian
drop the release decays as exp(-t/τ_2), τ_2 = 0.95 η R/γ (the Stokes solution,
:func:`spherofuse.analysis.drop_modes.decay_time`; Oh 3 is overdamped), whatever the held shape; results.md
section 5 records what the tissue model does.

Usage: ``.venv/bin/python validation/tissue/held_stretch.py [--particles 1000] [--k 12] [--hold 2] [--out DIR]``;
writes ``held_stretch_n<particles>_k<k>.csv`` (t/τ, D, held 1/0) and prints local decay times per window.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from laplace_and_relaxation import STOKES_L2, deformation, drop

HERE = Path(__file__).parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--k", type=float, default=12.0, help="strain acceleration of the held phase (sim. units)")
    ap.add_argument("--hold", type=float, default=2.0, help="held phase in τ")
    ap.add_argument("--release", type=float, default=6.0, help="released phase in τ")
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--replot", type=Path, default=None, help="only draw the figure of a recorded CSV")
    args = ap.parse_args()
    if args.replot is not None:
        plot(np.loadtxt(args.replot, delimiter=",", skiprows=1), args.replot.with_suffix(".png"))
        return
    sim = drop(args.particles, args.hold + args.release, 10)
    model = sim.term("tissue").model
    st = sim.state
    free = sim.compute_forces
    centre = st.x.mean(axis=0)
    shape = np.array([1.0, -0.5, -0.5])

    def held():
        f = free()
        f += st.m[:, None] * args.k * (st.x - centre) * shape  # engine force: a = F / m
        return f

    sim.compute_forces = held
    per = max(1, int(round(0.05 / st.dt)))
    rows = []
    while st.time < args.hold:
        sim.step(per)
        rows.append((st.time, deformation(st.x), 1))
    sim.compute_forces = free
    released = st.time
    while st.time < released + args.release:
        sim.step(per)
        rows.append((st.time, deformation(st.x), 0))
    r = np.asarray(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    np.savetxt(args.out / f"held_stretch_n{args.particles}_k{args.k:g}.csv", r, delimiter=",",
               header="t_tau,deformation,held", comments="")
    plot(r, args.out / f"held_stretch_n{args.particles}_k{args.k:g}.png")
    radius = (3.0 * model.volume.sum() / (4.0 * math.pi)) ** (1.0 / 3.0)
    held_d = r[r[:, 2] == 1, 1]
    t, d = r[r[:, 2] == 0, 0] - released, r[r[:, 2] == 0, 1]
    print(f"{args.particles} particles, k {args.k:g}: D at release {held_d[-1]:.4f} (at half the hold "
          f"{held_d[len(held_d) // 2]:.4f}); Stokes τ_2 = {STOKES_L2:.3f} η R/γ")
    for a, b in [(0, 0.5), (0.5, 1), (1, 2), (2, 3), (3, 4), (4, args.release)]:
        w = (t >= a) & (t <= b) & (d > 0)
        if w.sum() > 2:
            rate = -np.polyfit(t[w], np.log(d[w]), 1)[0]
            print(f"  {a:g}-{b:g} τ after release: local decay time {1.0 / rate / radius:.2f} η R/γ "
                  f"({1.0 / rate / radius / STOKES_L2:.3f} of Stokes), D/D0 at the end {d[w][-1] / held_d[-1]:.3f}")


def plot(rows: np.ndarray, path: Path) -> None:
    """D against t (held, then released) and the release's D/D0 against the Stokes decay (R = 1)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    held = rows[:, 2] == 1
    released = rows[held, 0][-1]
    d0 = rows[held, 1][-1]
    t = rows[~held, 0] - released
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(rows[:, 0], rows[:, 1])
    a.axvline(released, color="0.5", ls=":", label="force off")
    a.set_xlabel("t / τ")
    a.set_ylabel("deformation D")
    a.legend()
    b.semilogy(t, np.clip(rows[~held, 1], 1e-4, None) / d0, label="simulation")
    b.semilogy(t, np.exp(-t / STOKES_L2), "k--", label=f"Stokes: τ_2 = {STOKES_L2:.2f} ηR/γ")
    b.set_ylim(1e-3, 1.5)
    b.set_xlabel("t / τ after release")
    b.set_ylabel("D / D0")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
