"""Validation: the Laplace pressure 2γ/R of a resting tissue drop, and the Stokes decay of its l = 2 shape mode.

1. Laplace: one spheroid at rest; the pressure of the equation of state, K (ρ/ρ_n - 1), of the particles within
   R/2 of the centre, averaged over the second half of the run, against 2γ/R (R from the particle volumes).
   Tolerance 5 %.  Also recorded: the local virial pressure (1/(6 V_i)) Σ_j r_ij·F_ij of the pressure forces,
   which reads the same field times the discrete kernel sum -(1/3) Σ_j V_j r_ij dW/dr (3/3 in the continuum;
   1.08 on the 1,000-particle rest lattice), so it is not the measure of the field itself.
2. Relaxation: the same spheroid stretched along x into a volume-preserving ellipsoid (1 + ε, 1/sqrt(1 + ε)),
   ε = 0.15, after the Laplace run's equilibration; the deformation D = (a_x - a_perp)/(a_x + a_perp) of the
   gyration tensor decays as exp(-t/τ_2), τ_2 = 19 η R / (20 γ) = 0.95 η R/γ for l = 2
   (:func:`spherofuse.analysis.drop_modes.decay_time`: Lamb's interior Stokes solution with the free-surface
   conditions; the (2l²+4l+3)/((l-1)(2l+1)) η R/γ = 3.8 η R/γ quoted before is four times too long).
   Fit over D from 0.8 to 0.2 of its start; tolerance 10 %.  The affine stretch also deforms the particle
   arrangement (results.md section 5: `held_stretch.py` stretches by flow instead).

Usage: ``.venv/bin/python validation/tissue/laplace_and_relaxation.py [--particles 1000] [--settle 4]``;
writes ``laplace_<tag>.csv``, ``relaxation_<tag>.csv``, ``laplace_relaxation_<tag>.png`` and a summary
``laplace_relaxation_<tag>.txt`` beside this file (tag: particles and jitter).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from cases import JITTER

from spherofuse import Scenario, Simulation
from spherofuse.analysis.drop_modes import decay_time

HERE = Path(__file__).parent
STOKES_L2 = decay_time(2)  # 19/20


def drop(particles: int, duration: float, frames: int, jitter: float = JITTER) -> Simulation:
    """One resting tissue drop of radius 1, sampled with ``jitter`` (cases.JITTER: a disordered start)."""
    return Simulation(Scenario.from_dict({
        "name": "tissue_drop",
        "materials": {"tissue": {"model": "tissue", "surface_tension": 5.0, "viscosity": 1e5}},
        "spheroids": [{"centre": [0.0, 0.0, 0.0], "radius": 1.0, "particles": particles, "material": "tissue"}],
        "units": {"length_um": 100.0},
        "tissue": {"duration": duration},
        "solver": {"frames": frames, "threads": 1},
        "sampling": {"jitter": jitter},
    }))


def deformation(x: np.ndarray) -> float:
    c = x - x.mean(axis=0)
    g = c.T @ c / len(x)
    ax = math.sqrt(g[0, 0])
    ap = math.sqrt(0.5 * (g[1, 1] + g[2, 2]))
    return (ax - ap) / (ax + ap)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--settle", type=float, default=4.0, help="equilibration time in τ")
    ap.add_argument("--relax", type=float, default=5.0, help="relaxation run time in τ")
    ap.add_argument("--jitter", type=float, default=JITTER, help="sampling jitter (fraction of the spacing)")
    ap.add_argument("--out", type=Path, default=HERE, help="folder for the outputs (default: beside this file)")
    ap.add_argument("--replot", default=None, help="only redraw the figure of a recorded tag (e.g. n1000_j0.15)")
    args = ap.parse_args()
    if args.replot:
        replot(args.replot)
        return
    frames = int(10 * args.settle)
    sim = drop(args.particles, args.settle, frames, args.jitter)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    model = sim.term("tissue").model
    rows = []
    for _ in range(frames):
        sim.advance_frame()
        x = sim.x
        r = np.linalg.norm(x - x.mean(axis=0), axis=1)
        radius = (3.0 * model.volume.sum() / (4.0 * math.pi)) ** (1.0 / 3.0)
        virial = model.mechanical_pressure(sim.x, sim.v)
        eos = model.bulk * (model.rel_rho - 1.0)
        inner = r < 0.5 * radius
        rows.append((sim.time, eos[inner].mean() * radius / 2.0, virial[inner].mean() * radius / 2.0,
                     model.volume.sum() / model.vol0.sum()))
    lap = np.asarray(rows)
    late = lap[:, 0] > 0.5 * args.settle
    ratio = float(lap[late, 1].mean())
    tag = f"n{args.particles}_j{args.jitter:g}"
    np.savetxt(out / f"laplace_{tag}.csv", lap, delimiter=",",
               header="t_tau,eos_pressure_over_2gamma_R,virial_pressure_over_2gamma_R,volume_ratio", comments="")
    print(f"Laplace: p R / (2 γ) = {ratio:.4f} +- {lap[late, 1].std():.4f} (EOS pressure, mean over t > "
          f"{0.5 * args.settle:g} τ; virial {lap[late, 2].mean():.4f}), volume ratio {lap[-1, 3]:.4f}")

    # stretch the settled drop (volume preserving) and watch the l = 2 mode decay
    eps = 0.15
    c = sim.x.mean(axis=0)
    stretch = np.array([1.0 + eps, 1.0 / math.sqrt(1.0 + eps), 1.0 / math.sqrt(1.0 + eps)])
    sim.state.x[:] = c + (sim.x - c) * stretch
    sim.state.v[:] = 0.0
    per = max(1, int(round(0.05 / sim.state.dt)))
    rel = [(0.0, deformation(sim.x))]
    while rel[-1][0] < args.relax:
        sim.step(per)
        rel.append((rel[-1][0] + per * sim.state.dt, deformation(sim.x)))
    rel = np.asarray(rel)
    radius = (3.0 * model.volume.sum() / (4.0 * math.pi)) ** (1.0 / 3.0)
    tau2 = fit_tau2(rel, radius)
    np.savetxt(out / f"relaxation_{tag}.csv", rel, delimiter=",", header="t_tau,deformation", comments="")
    print(f"Relaxation: τ_2 = {tau2:.3f} η R / γ (Stokes {STOKES_L2:.3f}; ratio {tau2 / STOKES_L2:.3f})")
    with open(out / f"laplace_relaxation_{tag}.txt", "w") as fh:
        fh.write(f"particles {args.particles}\njitter {args.jitter:g}\n")
        fh.write(f"laplace_eos {ratio:.4f}\nlaplace_virial {lap[late, 2].mean():.4f}\n"
                 f"volume_ratio {lap[-1, 3]:.4f}\ntau2_over_stokes {tau2 / STOKES_L2:.4f}\n")

    plot(lap, rel, tau2, radius, out / f"laplace_relaxation_{tag}.png")


def fit_tau2(rel: np.ndarray, radius: float) -> float:
    """Decay time of D over ηR/γ: a straight line through log D between 0.8 and 0.2 of its start."""
    d0 = rel[0, 1]
    window = (rel[:, 1] < 0.8 * d0) & (rel[:, 1] > 0.2 * d0)
    return -1.0 / np.polyfit(rel[window, 0], np.log(rel[window, 1]), 1)[0] / radius


def plot(lap: np.ndarray, rel: np.ndarray, tau2: float, radius: float, path: Path) -> None:
    d0 = rel[0, 1]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(lap[:, 0], lap[:, 1], label="simulation: EOS pressure within R/2")
    a.plot(lap[:, 0], lap[:, 2], ":", label="virial pressure within R/2 (x kernel sum)")
    a.axhline(1.0, color="k", ls="--", label="Laplace 2γ/R")
    a.axhspan(0.95, 1.05, color="0.9")
    a.set_xlabel("t / τ")
    a.set_ylabel("p R / (2 γ)")
    a.legend()
    b.semilogy(rel[:, 0], rel[:, 1] / d0, label=f"simulation (τ_2 = {tau2:.2f} ηR/γ)")
    b.semilogy(rel[:, 0], np.exp(-rel[:, 0] / (STOKES_L2 * radius)), "k--", label="Stokes: τ_2 = 0.95 ηR/γ")
    b.set_xlabel("t / τ")
    b.set_ylabel("D / D(0)")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)




def replot(tag: str) -> None:
    """The figure again from the recorded ``laplace_<tag>.csv`` and ``relaxation_<tag>.csv`` (R from the
    last recorded volume ratio, R = ratio^(1/3) for the unit ball)."""
    lap = np.loadtxt(HERE / f"laplace_{tag}.csv", delimiter=",", skiprows=1)
    rel = np.loadtxt(HERE / f"relaxation_{tag}.csv", delimiter=",", skiprows=1)
    radius = float(lap[-1, 3]) ** (1.0 / 3.0)
    plot(lap, rel, fit_tau2(rel, radius), radius, HERE / f"laplace_relaxation_{tag}.png")


if __name__ == "__main__":
    main()
