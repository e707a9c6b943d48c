"""Highest linearised frequency of a free solid sphere against the solid's step limit (hourglass control on/off).

Usage::

    .venv/bin/python validation/breathing/highest_frequency.py [COUNT ...] [--betas 0 2]

The default material made elastic, one sphere at rest; omega_max^2 is the largest eigenvalue of M^-1 K, K applied
as the central difference of the solid term's forces about the rest state (step 1e-6, linear to round-off), by
ARPACK (scipy eigsh).  Leapfrog is stable for omega_max dt < 2: the printed omega_max x stable_dt of the solid term
is the margin of its Courant limit (SOLID_COURANT, HOURGLASS_WAVE in spherofuse.forces.elastic).
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import scipy.sparse.linalg as sla

from spherofuse import Scenario, Simulation


def sphere(count: int, beta: float) -> Simulation:
    raw = Scenario.default().data
    raw = {**raw, "spheroids": [{**raw["spheroids"][0], "centre": [0.0, 0.0, 0.0], "particles": count}]}
    raw["materials"] = {"cells": {**raw["materials"]["cells"], "elastic_limit": 1e6, "plastic_limit": 0.0,
                                  "hourglass": beta}}
    raw["medium"] = {**raw["medium"], "damping": 0.0}
    return Simulation(Scenario.from_dict(raw))


def highest_frequency(sim: Simulation, step: float = 1e-6) -> float:
    """sqrt of the largest eigenvalue of M^-1 K of the solid term at rest (K by central differences)."""
    st, solid = sim.state, sim.term("solid")
    n = st.n

    def apply(v):
        v = v.reshape(n, 3)
        out = []
        for sign in (1.0, -1.0):
            st.x[:] = st.x0 + sign * step * v
            f = np.zeros((n, 3))
            solid.add_forces(st, f)
            out.append(f)
        st.x[:] = st.x0
        return (-(out[0] - out[1]) / (2 * step) / st.m[:, None]).ravel()

    op = sla.LinearOperator((3 * n, 3 * n), matvec=apply, dtype=float)
    return math.sqrt(sla.eigsh(op, k=1, which="LA", return_eigenvectors=False, tol=1e-4)[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("counts", type=int, nargs="*", default=[400, 1600])
    ap.add_argument("--betas", type=float, nargs="+", default=[0.0, 2.0])
    args = ap.parse_args(argv)
    for count in args.counts:
        base = None
        for beta in args.betas:
            sim = sphere(count, beta)
            w = highest_frequency(sim)
            base = w if base is None else base
            limit = sim.term("solid").stable_dt(sim.state)
            print(f"{count:5d} particles, hourglass {beta:g}: omega_max {w:.3f} (squared x {(w / base) ** 2:.3f}), "
                  f"solid stable_dt {limit:.4f}, omega_max x stable_dt {w * limit:.3f}, auto dt {sim.state.dt:.4f}, "
                  f"omega_max x dt {w * sim.state.dt:.3f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
