"""Pull of each particle toward the centre of mass of every other spheroid (paper §1 assumption vi).

The paper's pull (and the authors' code) is distance independent, switches off at a fixed distance and acts on
one side only; here it is a softened inverse-square attraction between particle i (mass m_i) of spheroid A and
the total mass M_B of spheroid B placed at B's centre of mass c_B:

    f_i = G m_i M_B (c_B - x_i) / (|c_B - x_i|^2 + s^2)^(3/2),

and the reaction -sum_{i in A} f_i acts on B, shared among B's particles in proportion to their mass, so the
total momentum is conserved exactly and the pull is smooth everywhere (s is the softening length).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def centres_of_mass(x, m, group, n_groups):
    """Centre of mass (S, 3) and total mass (S,) of each group."""
    c = np.zeros((n_groups, 3))
    mass = np.zeros(n_groups)
    for i in range(x.shape[0]):
        g = group[i]
        mass[g] += m[i]
        c[g, 0] += m[i] * x[i, 0]
        c[g, 1] += m[i] * x[i, 1]
        c[g, 2] += m[i] * x[i, 2]
    for g in range(n_groups):
        if mass[g] > 0:
            c[g] /= mass[g]
    return c, mass


@njit(cache=True)
def pull_forces(x, m, group, n_groups, strength, softening, force):
    """Add the softened centre-of-mass pull and its reaction (see module docstring); returns the energy."""
    if strength == 0.0 or n_groups < 2:
        return 0.0
    c, mass = centres_of_mass(x, m, group, n_groups)
    s2 = softening * softening
    total = np.zeros((n_groups, 3))  # force on group b exerted by particles of other groups
    energy = 0.0
    for i in range(x.shape[0]):
        a = group[i]
        for b in range(n_groups):
            if b == a:
                continue
            d0 = c[b, 0] - x[i, 0]
            d1 = c[b, 1] - x[i, 1]
            d2 = c[b, 2] - x[i, 2]
            q = d0 * d0 + d1 * d1 + d2 * d2 + s2
            k = strength * m[i] * mass[b] / (q * np.sqrt(q))
            force[i, 0] += k * d0
            force[i, 1] += k * d1
            force[i, 2] += k * d2
            total[b, 0] -= k * d0
            total[b, 1] -= k * d1
            total[b, 2] -= k * d2
            energy -= strength * m[i] * mass[b] / np.sqrt(q)
    for i in range(x.shape[0]):
        g = group[i]
        share = m[i] / mass[g]
        force[i, 0] += share * total[g, 0]
        force[i, 1] += share * total[g, 1]
        force[i, 2] += share * total[g, 2]
    return energy
