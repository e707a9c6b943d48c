"""Time integration: semi-implicit (symplectic) Euler with velocity damping (paper §2.3, algorithm 1).

    v <- (1 - d) (v + dt F / m),     [elastic collisions act on v here],     x <- x + dt v

with a = F/m (the authors' code divides by the density instead; see the errata) and d the per-step damping:
on the velocity itself (the paper's absolute damping), or, by default, on the velocity relative to each
spheroid's rigid motion (:func:`damp_relative_motion`), which leaves translation and rotation alone.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .jit import parallel_kernel


@njit(cache=True)
def all_finite(a):
    """True when every entry of ``a`` (N, 3) is finite (the NaN guard of the step)."""
    for i in range(a.shape[0]):
        for c in range(a.shape[1]):
            if not np.isfinite(a[i, c]):
                return False
    return True


#: particles per work item of the per-group reductions (:func:`group_chunks`): the same split on any thread count,
#: so the sums (and the step) do not depend on it
GROUP_CHUNK = 4096


@njit(cache=True)
def group_chunks(first, last, size=GROUP_CHUNK):
    """Work items covering each group's contiguous range ``first[g]:last[g]`` in pieces of at most ``size``
    particles: (group, lo, hi) as three arrays, so that per-group sums run in parallel over the items whatever the
    number and the sizes of the groups."""
    count = 0
    for g in range(first.shape[0]):
        count += (last[g] - first[g] + size - 1) // size
    item_group = np.empty(count, np.int64)
    lo = np.empty(count, np.int64)
    hi = np.empty(count, np.int64)
    k = 0
    for g in range(first.shape[0]):
        for s in range(first[g], last[g], size):
            item_group[k] = g
            lo[k] = s
            hi[k] = min(s + size, last[g])
            k += 1
    return item_group, lo, hi


@parallel_kernel
def group_first_moments(a, m, item_group, lo, hi, n_groups):
    """Per group: the total mass M_g (G,) and the mass-weighted mean sum_i m_i a_i / M_g (G, 3) of ``a`` (N, 3)
    over the work items of :func:`group_chunks` (zero for a group without mass)."""
    n_items = item_group.shape[0]
    part = np.zeros((n_items, 4))
    for k in prange(n_items):
        s0 = s1 = s2 = sm = 0.0
        for i in range(lo[k], hi[k]):
            mi = m[i]
            sm += mi
            s0 += mi * a[i, 0]
            s1 += mi * a[i, 1]
            s2 += mi * a[i, 2]
        part[k, 0] = sm
        part[k, 1] = s0
        part[k, 2] = s1
        part[k, 3] = s2
    mass = np.zeros(n_groups)
    mean = np.zeros((n_groups, 3))
    for k in range(n_items):  # in item order: the same sums on any thread count
        g = item_group[k]
        mass[g] += part[k, 0]
        for c in range(3):
            mean[g, c] += part[k, c + 1]
    for g in range(n_groups):
        if mass[g] > 0.0:
            for c in range(3):
                mean[g, c] /= mass[g]
    return mass, mean


@parallel_kernel
def _angular_sums(x, v, m, item_group, lo, hi, c, vel, n_groups):
    """Per group: angular momentum L (G, 3) about c and inertia tensor I (G, 3, 3) about c (velocities relative to
    the group's mean ``vel``), summed over the work items."""
    n_items = item_group.shape[0]
    part = np.zeros((n_items, 9))
    for k in prange(n_items):
        g = item_group[k]
        c0, c1, c2 = c[g, 0], c[g, 1], c[g, 2]
        v0, v1, v2 = vel[g, 0], vel[g, 1], vel[g, 2]
        l0 = l1 = l2 = i00 = i11 = i22 = i01 = i02 = i12 = 0.0
        for i in range(lo[k], hi[k]):
            mi = m[i]
            r0 = x[i, 0] - c0
            r1 = x[i, 1] - c1
            r2 = x[i, 2] - c2
            u0 = v[i, 0] - v0
            u1 = v[i, 1] - v1
            u2 = v[i, 2] - v2
            l0 += mi * (r1 * u2 - r2 * u1)
            l1 += mi * (r2 * u0 - r0 * u2)
            l2 += mi * (r0 * u1 - r1 * u0)
            rr = r0 * r0 + r1 * r1 + r2 * r2
            i00 += mi * (rr - r0 * r0)
            i11 += mi * (rr - r1 * r1)
            i22 += mi * (rr - r2 * r2)
            i01 -= mi * r0 * r1
            i02 -= mi * r0 * r2
            i12 -= mi * r1 * r2
        part[k, 0] = l0
        part[k, 1] = l1
        part[k, 2] = l2
        part[k, 3] = i00
        part[k, 4] = i11
        part[k, 5] = i22
        part[k, 6] = i01
        part[k, 7] = i02
        part[k, 8] = i12
    ang = np.zeros((n_groups, 3))
    inertia = np.zeros((n_groups, 3, 3))
    for k in range(n_items):  # in item order: the same sums on any thread count
        g = item_group[k]
        for a in range(3):
            ang[g, a] += part[k, a]
            inertia[g, a, a] += part[k, 3 + a]
        inertia[g, 0, 1] += part[k, 6]
        inertia[g, 0, 2] += part[k, 7]
        inertia[g, 1, 2] += part[k, 8]
    for g in range(n_groups):
        inertia[g, 1, 0] = inertia[g, 0, 1]
        inertia[g, 2, 0] = inertia[g, 0, 2]
        inertia[g, 2, 1] = inertia[g, 1, 2]
    return ang, inertia


@njit(cache=True)
def _angular_velocities(ang, inertia):
    """w = I^-1 L per group (zero for a degenerate I, or a non-finite L: the step's NaN guard reports NaN)."""
    w = np.zeros_like(ang)
    for g in range(ang.shape[0]):
        if np.isfinite(ang[g]).all() and abs(np.linalg.det(inertia[g])) > 0.0:
            w[g] = np.linalg.solve(inertia[g], ang[g])
    return w


def rigid_motions(x, v, m, first, last, chunks=None):
    """Per group (contiguous ranges ``first[g]:last[g]``): centre of mass c (G, 3), its velocity V (G, 3) and
    the angular velocity w (G, 3) of the best rigid fit, w = I^-1 L about c (zero for a degenerate I).

    ``chunks``: the work items of :func:`group_chunks` for these groups (computed if omitted)."""
    item_group, lo, hi = group_chunks(first, last) if chunks is None else chunks
    n_groups = len(first)
    _, c = group_first_moments(x, m, item_group, lo, hi, n_groups)
    _, vel = group_first_moments(v, m, item_group, lo, hi, n_groups)
    ang, inertia = _angular_sums(x, v, m, item_group, lo, hi, c, vel, n_groups)
    return c, vel, _angular_velocities(ang, inertia)


@parallel_kernel
def _damp_towards(x, v, item_group, lo, hi, c, vel, w, keep):
    for k in prange(item_group.shape[0]):
        g = item_group[k]
        for i in range(lo[k], hi[k]):
            r0 = x[i, 0] - c[g, 0]
            r1 = x[i, 1] - c[g, 1]
            r2 = x[i, 2] - c[g, 2]
            q0 = vel[g, 0] + w[g, 1] * r2 - w[g, 2] * r1
            q1 = vel[g, 1] + w[g, 2] * r0 - w[g, 0] * r2
            q2 = vel[g, 2] + w[g, 0] * r1 - w[g, 1] * r0
            v[i, 0] = q0 + keep * (v[i, 0] - q0)
            v[i, 1] = q1 + keep * (v[i, 1] - q1)
            v[i, 2] = q2 + keep * (v[i, 2] - q2)


def damp_relative_motion(x, v, m, first, last, keep, chunks=None):
    """v <- v_rigid + keep (v - v_rigid), v_rigid = V + w x (x - c) of each particle's group (in place).

    The damped part carries no momentum and no angular momentum about c, so each group's linear and angular
    momentum are unchanged: only deformation is damped, rigid translation and rotation are left alone.
    ``chunks``: as for :func:`rigid_motions`.
    """
    if len(first) == 0:  # no damped group (tissue runs: their dissipation is the viscosity): four parallel
        return           # launches a step for nothing
    chunks = group_chunks(first, last) if chunks is None else chunks
    c, vel, w = rigid_motions(x, v, m, first, last, chunks)
    _damp_towards(x, v, *chunks, c, vel, w, keep)


@parallel_kernel
def update_velocities(v, force, m, dt, keep):
    """v <- keep (v + dt F / m) in place; ``keep`` = 1 - damping."""
    for i in prange(v.shape[0]):
        inv = dt / m[i]
        for c in range(3):
            v[i, c] = keep * (v[i, c] + inv * force[i, c])


@parallel_kernel
def scale_group_velocities(v, first, last, keep):
    """v <- keep v in place for the particles of the groups [first[g], last[g]) (the paper's absolute damping)."""
    _, lo, hi = group_chunks(first, last, GROUP_CHUNK)
    for k in prange(lo.shape[0]):
        for i in range(lo[k], hi[k]):
            for c in range(3):
                v[i, c] *= keep


@parallel_kernel
def update_positions(x, v, dt):
    """x <- x + dt v in place."""
    for i in prange(x.shape[0]):
        for c in range(3):
            x[i, c] += dt * v[i, c]


@njit(cache=True)
def kinetic_energy(v, m):
    """Sum_i m_i |v_i|^2 / 2."""
    e = 0.0
    for i in range(v.shape[0]):
        e += 0.5 * m[i] * (v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2)
    return e
