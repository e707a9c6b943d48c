"""SPH density (paper eq. 11): rho_i = sum_j m_j W_poly6(|x_j - x_i|, h_i), the particle itself included."""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ..jit import parallel_kernel
from ..kernels import poly6


@parallel_kernel
def sph_density(x, m, h, start, index):
    """Density of every particle from a CSR neighbour list that holds all particles within h_i."""
    n = x.shape[0]
    rho = np.empty(n)
    for i in prange(n):
        hi = h[i]
        acc = m[i] * poly6(0.0, hi)
        for p in range(start[i], start[i + 1]):
            j = index[p]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            acc += m[j] * poly6(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), hi)
        rho[i] = acc
    return rho


@parallel_kernel
def other_spheroid_colour(x, vol, h, group, start, index):
    """c_i = sum_{j of another spheroid} v_j W_poly6(|x_j - x_i|, h_i): how much of i's kernel the other spheroids
    fill (about 1 deep inside another spheroid, 1/2 on its surface, below 1/2 outside: the overlap test)."""
    n = x.shape[0]
    c = np.zeros(n)
    for i in prange(n):
        hi = h[i]
        acc = 0.0
        for p in range(start[i], start[i + 1]):
            j = index[p]
            if group[j] == group[i]:
                continue
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            acc += vol[j] * poly6(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), hi)
        c[i] = acc
    return c
