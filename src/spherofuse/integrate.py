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


@njit(cache=True)
def rigid_motions(x, v, m, first, last):
    """Per group (contiguous ranges ``first[g]:last[g]``): centre of mass c (G, 3), its velocity V (G, 3) and
    the angular velocity w (G, 3) of the best rigid fit, w = I^-1 L about c (zero for a degenerate I)."""
    g_n = first.shape[0]
    c = np.zeros((g_n, 3))
    vel = np.zeros((g_n, 3))
    w = np.zeros((g_n, 3))
    for g in range(g_n):
        mass = 0.0
        for i in range(first[g], last[g]):
            mass += m[i]
            for k in range(3):
                c[g, k] += m[i] * x[i, k]
                vel[g, k] += m[i] * v[i, k]
        if mass == 0.0:
            continue
        for k in range(3):
            c[g, k] /= mass
            vel[g, k] /= mass
        inertia = np.zeros((3, 3))
        ang = np.zeros(3)
        for i in range(first[g], last[g]):
            r0 = x[i, 0] - c[g, 0]
            r1 = x[i, 1] - c[g, 1]
            r2 = x[i, 2] - c[g, 2]
            u0 = v[i, 0] - vel[g, 0]
            u1 = v[i, 1] - vel[g, 1]
            u2 = v[i, 2] - vel[g, 2]
            ang[0] += m[i] * (r1 * u2 - r2 * u1)
            ang[1] += m[i] * (r2 * u0 - r0 * u2)
            ang[2] += m[i] * (r0 * u1 - r1 * u0)
            rr = r0 * r0 + r1 * r1 + r2 * r2
            inertia[0, 0] += m[i] * (rr - r0 * r0)
            inertia[1, 1] += m[i] * (rr - r1 * r1)
            inertia[2, 2] += m[i] * (rr - r2 * r2)
            inertia[0, 1] -= m[i] * r0 * r1
            inertia[0, 2] -= m[i] * r0 * r2
            inertia[1, 2] -= m[i] * r1 * r2
        inertia[1, 0] = inertia[0, 1]
        inertia[2, 0] = inertia[0, 2]
        inertia[2, 1] = inertia[1, 2]
        if np.isfinite(ang).all() and abs(np.linalg.det(inertia)) > 0.0:  # (the step's NaN guard reports NaN)
            w[g] = np.linalg.solve(inertia, ang)
    return c, vel, w


@parallel_kernel
def damp_relative_motion(x, v, m, first, last, keep):
    """v <- v_rigid + keep (v - v_rigid), v_rigid = V + w x (x - c) of each particle's group (in place).

    The damped part carries no momentum and no angular momentum about c, so each group's linear and angular
    momentum are unchanged: only deformation is damped, rigid translation and rotation are left alone.
    """
    c, vel, w = rigid_motions(x, v, m, first, last)
    for g in range(first.shape[0]):
        for i in prange(first[g], last[g]):
            r0 = x[i, 0] - c[g, 0]
            r1 = x[i, 1] - c[g, 1]
            r2 = x[i, 2] - c[g, 2]
            q0 = vel[g, 0] + w[g, 1] * r2 - w[g, 2] * r1
            q1 = vel[g, 1] + w[g, 2] * r0 - w[g, 0] * r2
            q2 = vel[g, 2] + w[g, 0] * r1 - w[g, 1] * r0
            v[i, 0] = q0 + keep * (v[i, 0] - q0)
            v[i, 1] = q1 + keep * (v[i, 1] - q1)
            v[i, 2] = q2 + keep * (v[i, 2] - q2)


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
    for g in range(first.shape[0]):
        for i in prange(first[g], last[g]):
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
