"""Time integration: semi-implicit (symplectic) Euler with velocity damping (paper §2.3, algorithm 1).

    v <- (1 - d) (v + dt F / m),     [elastic collisions act on v here],     x <- x + dt v

with a = F/m (the authors' code divides by the density instead; see the errata) and d the per-step damping.
"""

from __future__ import annotations

from numba import njit, prange


@njit(parallel=True, cache=True)
def update_velocities(v, force, m, dt, keep):
    """v <- keep (v + dt F / m) in place; ``keep`` = 1 - damping."""
    for i in prange(v.shape[0]):
        inv = dt / m[i]
        for c in range(3):
            v[i, c] = keep * (v[i, c] + inv * force[i, c])


@njit(parallel=True, cache=True)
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
