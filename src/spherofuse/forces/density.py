"""SPH density (paper eq. 11): rho_i = sum_j m_j W_poly6(|x_j - x_i|, h_i), the particle itself included."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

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


@njit(cache=True, inline="always")
def _in_kernel(x, h, i, j):
    d0 = x[j, 0] - x[i, 0]
    d1 = x[j, 1] - x[i, 1]
    d2 = x[j, 2] - x[i, 2]
    return d0 * d0 + d1 * d1 + d2 * d2 < h[i] * h[i]


@njit(cache=True)
def _kernel_contacts(x, h, group, start, index):
    """(i, spheroid of j) for every j of another spheroid within h_i of i (two passes: count, then fill)."""
    n = x.shape[0]
    count = 0
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            j = index[p]
            if group[j] != group[i] and _in_kernel(x, h, i, j):
                count += 1
    rows = np.empty(count, np.int64)
    other = np.empty(count, np.int64)
    k = 0
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            j = index[p]
            if group[j] != group[i] and _in_kernel(x, h, i, j):
                rows[k] = i
                other[k] = group[j]
                k += 1
    return rows, other


def beyond_contact_planes(x, m, h, group, first, last, start, index, tolerance):
    """Particles that lie on another spheroid's side of their contact plane with it (mixed particle sets).

    Two spheroids that touch without passing into each other are separated by their contact surface, which
    for two convex bodies pressed together is close to a plane normal to the line of their centres.  For each
    pair (A, B) with particles in each other's kernels this takes the plane normal to n = (c_B - c_A)/|c_B - c_A|
    (c the centres of mass) at the offset that puts the fewest particles more than ``tolerance`` on the wrong
    side, and marks the particles i of A with (x_i - c_A).n beyond it by more than ``tolerance`` (of B: before
    it) that have a particle of the other spheroid within their support h_i.  Particles of a clean contact are
    never marked, however large it is (its particle sets are separated by a plane); particle sets that
    interleave one by one or in fingers, or one spheroid inside another, are marked in large part (about
    half of them when the centres coincide).  The kernel-fill test of the overlap measure
    (:func:`other_spheroid_colour` > 1/2) does not see particles mixed one by one: each keeps its own
    spheroid's particles on one side, so its kernel is never half filled by the other.

    Parameters
    ----------
    x, m, h, group : positions, masses, support radii and spheroid index of each particle
    first, last : each spheroid's contiguous particle range
    start, index : CSR neighbour list holding every pair closer than max(h)
    tolerance : distance beyond the plane that counts (half the rest spacing: a lattice tilted against the
        plane or a slightly curved contact is not counted)

    Returns
    -------
    (N,) bool: the marked particles.
    """
    n = x.shape[0]
    n_groups = len(first)
    marked = np.zeros(n, np.bool_)
    if n_groups < 2 or n == 0:
        return marked
    rows, gj = _kernel_contacts(x, h, group, start, index)
    if rows.size == 0:
        return marked
    gi = group[rows]
    # the kernel contacts grouped by spheroid pair: one sort, then a segment per touching pair
    code = np.minimum(gi, gj).astype(np.int64) * n_groups + np.maximum(gi, gj)
    order = np.argsort(code, kind="stable")
    pairs, seg = np.unique(code[order], return_index=True)
    seg = np.append(seg, order.size)
    mass = np.bincount(group, m, n_groups)
    centre = np.stack([np.bincount(group, m * x[:, k], n_groups) for k in range(3)], axis=1) / mass[:, None]
    for p, pair in enumerate(pairs):
        a, b = divmod(int(pair), n_groups)
        normal = centre[b] - centre[a]
        length = float(np.linalg.norm(normal))
        # coinciding centres: every plane cuts the two sets alike, any normal will do
        normal = normal / length if length > 1e-12 else np.array([1.0, 0.0, 0.0])
        sa = (x[first[a]:last[a]] - centre[a]) @ normal
        sb = (x[first[b]:last[b]] - centre[a]) @ normal
        sorted_a, sorted_b = np.sort(sa), np.sort(sb)
        # wrong(u) = #{A beyond u} + #{B before u - 2 tol}, u = t + tol: A's count drops at each s_A, B's only
        # grows with u, so the least lies at some u = s_A (or u = -inf: every A particle counted).  The
        # same floats u and u - 2 tol are used to mark, so the marks are exactly the least count.
        u = np.append(sorted_a, -np.inf)
        u_b = u - 2.0 * tolerance
        wrong = sa.size - np.searchsorted(sorted_a, u, side="right") + np.searchsorted(sorted_b, u_b, side="left")
        best = int(np.argmin(wrong))
        near = np.unique(rows[order[seg[p]:seg[p + 1]]])  # particles of A or B with the other in their kernel
        in_a = group[near] == a
        near_a, near_b = near[in_a], near[~in_a]
        marked[near_a[sa[near_a - first[a]] > u[best]]] = True
        marked[near_b[sb[near_b - first[b]] < u_b[best]]] = True
    return marked
