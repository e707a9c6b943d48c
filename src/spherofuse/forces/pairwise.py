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


@njit(parallel=True, cache=True)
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
def elastic_collisions(x, v, m, start, index, contact):
    """Apply eq. (12) to approaching pairs (i < j) closer than ``contact``, in list order; returns the count.

    Sequential on purpose: each update conserves momentum and kinetic energy exactly, and the order is
    deterministic.  Contacts are few (only where spheroids touch), so this loop is cheap.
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
            if r2 >= c2 or r2 == 0.0:
                continue
            dv = (v[i, 0] - v[j, 0]) * d0 + (v[i, 1] - v[j, 1]) * d1 + (v[i, 2] - v[j, 2]) * d2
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


__all__ = ["lennard_jones_forces", "elastic_collisions", "lj_force", "lj_potential"]
