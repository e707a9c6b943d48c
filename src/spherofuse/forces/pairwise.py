"""Pair interactions between particles of different spheroids (over a Verlet list from :mod:`neighbors`).

Lennard-Jones (paper eq. 9, corrected by errata 1): sigma is the zero crossing,

    V(r) = 4 eps [(sigma/r)^12 - (sigma/r)^6] - V(r_c),     F(r) = -dV/dr = (24 eps / r) [2 (sigma/r)^12 - (sigma/r)^6]

(positive = repulsive), minimum V = -eps at r = 2^(1/6) sigma, cut off at r_c with the potential shifted to
zero there.  Elastic collisions (eq. 12, corrected by errata 2) for approaching pairs closer than a contact
distance:

    v_i' = v_i - 2 m_j/(m_i+m_j) <v_i - v_j, x_i - x_j>/|x_i - x_j|^2 (x_i - x_j)     (and symmetrically),

which conserves momentum and kinetic energy exactly.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..jit import parallel_kernel
from ..schema import Key
from .base import Term
from .contact import MAX_CONTACTS


@njit(cache=True, inline="always")
def lj_force_scalar(r: float, epsilon: float, sigma: float) -> float:
    """F(r) = -dV/dr = 24 eps / r [2 (sigma/r)^12 - (sigma/r)^6] (errata 1)."""
    s6 = (sigma / r) ** 6
    return 24.0 * epsilon / r * (2.0 * s6 * s6 - s6)


@njit(cache=True, inline="always")
def lj_potential_scalar(r: float, epsilon: float, sigma: float) -> float:
    """V(r) = 4 eps [(sigma/r)^12 - (sigma/r)^6] (eq. 9, unshifted)."""
    s6 = (sigma / r) ** 6
    return 4.0 * epsilon * (s6 * s6 - s6)


@parallel_kernel
def lennard_jones_forces(x, start, index, epsilon, sigma, r_cut, force):
    """Add the Lennard-Jones force on every particle from its list neighbours closer than ``r_cut``.

    Returns the potential energy (shifted to zero at the cutoff), each pair counted once.
    """
    n = x.shape[0]
    rc2 = r_cut * r_cut
    shift = lj_potential_scalar(r_cut, epsilon, sigma)
    energy = np.zeros(n)
    for i in prange(n):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        e = 0.0
        for p in range(start[i], start[i + 1]):
            j = index[p]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 >= rc2 or r2 == 0.0:
                continue
            r = math.sqrt(r2)
            s = lj_force_scalar(r, epsilon, sigma) / r
            f0 += s * d0
            f1 += s * d1
            f2 += s * d2
            e += 0.5 * (lj_potential_scalar(r, epsilon, sigma) - shift)
        force[i, 0] += f0
        force[i, 1] += f1
        force[i, 2] += f2
        energy[i] = e
    return energy.sum()


@njit(cache=True)
def elastic_collisions(x, v, m, start, index, contact, dt=0.0, force=None):
    """Apply eq. (12) to approaching pairs (i < j) in list order; returns the count.

    Without ``force``, the paper's rule on the velocities ``v`` as they are.  With ``force`` (the step's total
    force, already applied to ``v`` as v = v_prev + dt F / m), the collision acts at the synchronous time of
    the positions: the test and the reflection use v - dt/2 F / m, the velocity at x (the velocity-Verlet
    split of the kick), and the change is added to ``v``.  Reflecting the half-step velocity instead changes the
    integrator's conserved energy by about dt |u_n| F_n per collision, always of one sign where the spheroids
    press together: the first-order energy injection of the paper's scheme.  Sequential on purpose: each
    update conserves momentum and kinetic energy exactly, and the order is deterministic.  Contacts are few
    (only where spheroids touch), so this loop is cheap.
    """
    n = x.shape[0]
    c2 = contact * contact
    hits = 0
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            j = index[p]
            if j <= i:
                continue
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 == 0.0:
                continue
            u0 = v[i, 0] - v[j, 0]
            u1 = v[i, 1] - v[j, 1]
            u2 = v[i, 2] - v[j, 2]
            if r2 >= c2:
                continue
            if force is not None:  # the velocity at the positions' time
                hi = 0.5 * dt / m[i]
                hj = 0.5 * dt / m[j]
                u0 -= hi * force[i, 0] - hj * force[j, 0]
                u1 -= hi * force[i, 1] - hj * force[j, 1]
                u2 -= hi * force[i, 2] - hj * force[j, 2]
            dv = u0 * d0 + u1 * d1 + u2 * d2
            if dv >= 0.0:  # separating or resting: no collision (errata 2)
                continue
            k = dv / r2
            mi = m[i]
            mj = m[j]
            ci = 2.0 * mj / (mi + mj) * k
            cj = 2.0 * mi / (mi + mj) * k
            v[i, 0] -= ci * d0
            v[i, 1] -= ci * d1
            v[i, 2] -= ci * d2
            v[j, 0] += cj * d0
            v[j, 1] += cj * d1
            v[j, 2] += cj * d2
            hits += 1
    return hits


def lj_force(r, epsilon: float, sigma: float):
    """Vectorised Lennard-Jones force magnitude F(r) = -dV/dr (positive = repulsive)."""
    r = np.asarray(r, dtype=np.float64)
    s6 = (sigma / r) ** 6
    return 24.0 * epsilon / r * (2.0 * s6 * s6 - s6)


def lj_potential(r, epsilon: float, sigma: float):
    """Vectorised Lennard-Jones potential V(r) of eq. (9) (unshifted)."""
    r = np.asarray(r, dtype=np.float64)
    s6 = (sigma / r) ** 6
    return 4.0 * epsilon * (s6 * s6 - s6)


LJ_KEYS = {
    "enabled": Key("bool", True, "", "Lennard-Jones forces between particles of different spheroids (eq. 9)."),
    "epsilon": Key("float", 0.01, "energy/length^2", "Adhesion energy per unit area: the well depth of one pair "
                    "is epsilon x spacing^2 (a pair stands for the area spacing^2 of the contact), so the work of "
                    "adhesion of a contact is the same at every resolution (0.01 gives the paper-era 0.001 per "
                    "pair at 100 particles of radius 1).", lo=0.0),
    "sigma": Key("float_or_auto", "auto", "length", "Zero crossing sigma, V(sigma) = 0 (errata 1; the minimum is "
                 "at 2^(1/6) sigma); auto = median rest nearest-neighbour spacing / 2^(1/6).",
                 lo=0.0, lo_open=True),
    "cutoff": Key("float", 2.5, "sigma", "Cutoff radius in units of sigma; the potential is shifted to zero "
                  "there.", lo=1.0, lo_open=True, hi=5.0),
}

COLLISION_KEYS = {
    "enabled": Key("bool", False, "", "Elastic collisions between approaching particles of different spheroids "
                   "(eq. 12, corrected: errata 2)."),
    "scheme": Key("str", "synchronous", "", "How a collision enters the step: 'synchronous' = on the velocity at "
                  "the positions' time (v - dt/2 F/m, the velocity-Verlet split), energy-consistent; 'paper' = on "
                  "the half-step velocity after the kick (algorithm 1), which injects energy at first order in dt "
                  "wherever the spheroids press together.", choices=("synchronous", "paper")),
    "distance": Key("float_or_auto", "auto", "length", "Contact distance; auto = the particle radius the paper "
                    "names (§2.3: particles collide closer than the radius of one of them): (3 v / 4 pi)^(1/3) of "
                    "the median rest volume v.", lo=0.0, lo_open=True),
}


class LennardJonesTerm(Term):
    """Lennard-Jones forces between particles of different spheroids (eq. 9, errata 1), over the shared
    cross-spheroid pair list."""

    name = "lennard_jones"
    table = "interactions.lennard_jones"
    keys = LJ_KEYS
    order = 40
    stable_dt_reason = "Lennard-Jones core stiffness at sigma"

    @classmethod
    def setup(cls, scenario, state):
        lj = cls.options(scenario)
        if not (lj["enabled"] and lj["epsilon"] > 0 and state.n_spheroids > 1):
            return None
        return cls(lj, state.spacing, state)

    def __init__(self, lj, spacing, state=None):
        self.epsilon_area = lj["epsilon"]
        self.epsilon = lj["epsilon"] * spacing**2
        self.sigma = spacing / 2 ** (1 / 6) if lj["sigma"] == "auto" else float(lj["sigma"])
        self.cutoff = lj["cutoff"] * self.sigma

    def add_forces(self, state, force):
        pairs = state.pairs
        lennard_jones_forces(state.x, pairs.start, pairs.index, self.epsilon, self.sigma, self.cutoff, force)

    def stable_dt(self, state):
        """2 / omega with omega^2 = 2 MAX_CONTACTS V''(sigma) / m_min, V''(sigma) = 456 eps / sigma^2."""
        k = 456.0 * self.epsilon / self.sigma**2
        return 2.0 / math.sqrt(2.0 * MAX_CONTACTS * k / float(state.m.min())) if k > 0 else math.inf

    def describe(self):
        return (f"lennard_jones: epsilon {self.epsilon_area:.5g} per area = {self.epsilon:.5g} per pair, "
                f"sigma {self.sigma:.5g}, cutoff {self.cutoff:.5g}")


class CollisionsTerm(Term):
    """Elastic collisions of approaching particles of different spheroids (eq. 12, errata 2), on the velocities."""

    name = "collisions"
    table = "interactions.collisions"
    keys = COLLISION_KEYS
    order = 90  # after the hydrogel drag: the collisions act on the final velocities of the step
    metric_defaults = {"collisions": 0}

    @classmethod
    def setup(cls, scenario, state):
        col = cls.options(scenario)
        if not (col["enabled"] and state.n_spheroids > 1):
            return None
        radius = (3.0 * float(np.median(state.vol)) / (4.0 * math.pi)) ** (1.0 / 3.0)
        return cls(radius if col["distance"] == "auto" else float(col["distance"]), col["scheme"])

    def __init__(self, contact, scheme="synchronous"):
        self.contact = contact
        self.scheme = scheme
        self.count = 0
        self.cutoff = contact

    def correct_velocities(self, state, dt):
        pairs = state.pairs
        # (the list, built at these positions for the forces, holds every pair within cutoff + skin / 2, and no
        # pair moves in by more than the skin in one step, so every pair that can cross in is in it)
        force = state.force if self.scheme == "synchronous" else None
        self.count += elastic_collisions(state.x, state.v, state.m, pairs.start, pairs.index, self.contact, dt,
                                         force)

    def metrics(self, state):
        return {"collisions": self.count}

    def describe(self):
        return f"collisions: contact distance {self.contact:.5g}, scheme {self.scheme}"


__all__ = ["lennard_jones_forces", "elastic_collisions", "lj_force", "lj_potential", "LennardJonesTerm",
           "CollisionsTerm"]
