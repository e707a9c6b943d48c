"""Diagnostic: the tissue model's surface force and viscosity along the affine l = 2 mode of a settled drop.

The decay rate of a drop's l = 2 mode is its surface stiffness over its viscous resistance. This measures both
discrete operators statically on a drop settled ``--settle`` τ (jitter 0.15, as ``laplace_and_relaxation.py``):

1. the generalised surface force Σ_i F_s,i · ∂x_i/∂ε of the continuum surface force on the drop stretched
   affinely to the volume-preserving spheroid (1 + ε, (1 + ε)^-1/2, (1 + ε)^-1/2), against the continuum's
   -γ dA/dε of that spheroid (γ = 1 in simulation units);
2. the viscous dissipation of the linear l = 2 flow v = (x, -y/2, -z/2) on the settled sphere,
   -Σ_i v_i · F_v,i, against the continuum's 2 η V D:D (D:D = 3/2).

Ratios of 1 mean the operators are right along this mode; results.md section 5 records what they are and what
that implies for the measured decay.

Usage: ``.venv/bin/python validation/tissue/mode_operators.py [--particles 1000] [--settle 2]``
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from laplace_and_relaxation import drop

from spherofuse.neighbors import VerletList


def spheroid_area(a: float, c: float) -> float:
    """Area of the prolate spheroid with equatorial semi-axis ``a`` < polar semi-axis ``c``."""
    e = math.sqrt(1.0 - a * a / (c * c))
    return 2.0 * math.pi * a * a * (1.0 + c / (a * e) * math.asin(e))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--settle", type=float, default=2.0)
    args = ap.parse_args()
    sim = drop(args.particles, args.settle, 4)
    for _ in range(4):
        sim.advance_frame()
    model = sim.term("tissue").model
    x0 = sim.x - sim.x.mean(axis=0)
    rel_rho = model.rel_rho.copy()
    volume = model.volume
    radius = (3.0 * volume.sum() / (4.0 * math.pi)) ** (1.0 / 3.0)

    def forces(x, v):
        model.rel_rho[:] = rel_rho
        model.pairs = VerletList(model.big_h, 0.15 * model.big_h, np.zeros(model.n, np.int64), cross_only=False)
        model.compute(x, v)
        return model.force - model.surface_force, model.surface_force.copy()

    print(f"{args.particles} particles settled {args.settle:g} τ, R = {radius:.4f}")
    for eps in (0.05, 0.1, 0.15):
        stretch = np.array([1.0 + eps, (1.0 + eps) ** -0.5, (1.0 + eps) ** -0.5])
        dstretch = np.array([1.0, -0.5 * (1.0 + eps) ** -1.5, -0.5 * (1.0 + eps) ** -1.5])
        _, surface = forces(x0 * stretch, np.zeros_like(x0))
        generalised = float(np.sum(surface * (x0 * dstretch)))
        h = 1e-4
        d_area = (spheroid_area(radius / math.sqrt(1 + eps + h), radius * (1 + eps + h))
                  - spheroid_area(radius / math.sqrt(1 + eps - h), radius * (1 + eps - h))) / (2 * h)
        print(f"  ε = {eps:g}: generalised surface force {generalised:.4f}, continuum -γ dA/dε {-d_area:.4f}, "
              f"ratio {generalised / -d_area:.3f}")
    v = x0 * np.array([1.0, -0.5, -0.5])
    moving, _ = forces(x0, v)
    resting, _ = forces(x0, np.zeros_like(v))  # the pressure part, which does not depend on v
    dissipation = -float(np.sum((moving - resting) * v))
    ratio = dissipation / (2.0 * volume.sum() * 1.5)
    print(f"  viscous dissipation of the linear l = 2 flow / (2 η V D:D): {ratio:.3f}")


if __name__ == "__main__":
    main()
