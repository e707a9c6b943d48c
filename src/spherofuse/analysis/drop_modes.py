"""Shape modes of a free, highly viscous drop: the exact decay rate of a spherical-harmonic deformation.

A drop of radius R, viscosity η and surface tension γ, deformed to r = R (1 + δ P_l(cos θ)), relaxes in Stokes
flow (no inertia) as δ ∝ exp(-t / τ_l).  The flow is Lamb's general interior solution for the degree-l harmonics
(Lamb, *Hydrodynamics* §336, with η = 1):

    v = ∇Φ + (l + 3) / (2 (l + 1) (2 l + 3)) r² ∇p - l / ((l + 1) (2 l + 3)) x p,
    Φ = A r^l P_l,  p = B r^l P_l,

which is divergence-free with η ∇²v = ∇p.  At r = R the tangential stress vanishes and the normal stress balances
the curvature perturbation, σ_rr = -γ (l - 1)(l + 2) δ P_l / R (δ dimensionless); the kinematic condition
dδ/dt P_l R = v_r then gives τ_l, in closed form τ_l = 2 (2l² + 4l + 3) / (l (l + 2)(2l + 1)) η R / γ.
This module solves those two conditions numerically (the stresses by nested central differences of the
polynomial field: relative error ~1e-8 at l = 2, ~2e-6 at l = 5) so that the validation's reference is
computed, not quoted:
τ_2 = 19 η R / (20 γ) = 0.95 η R / γ, the viscosity-ratio → ∞ limit of Taylor's (1932) and Rallison's (1984)
small-deformation drop, (2λ + 3)(19λ + 16) / (40 (λ + 1)) η_m R / γ with λ η_m = η.  (The often-quoted
(2l² + 4l + 3) / ((l - 1)(2l + 1)) η R / γ = 3.8 η R / γ for l = 2 is four times too long: it breaks the
minimum-dissipation bound τ_2 <= 5 η R / (4 γ) of the affine flow v = (-x/2, -y/2, z) with the same surface
velocity, see :func:`affine_bound`; its factor (2l² + 4l + 3) is that of Lamb's self-gravitating viscous sphere.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import legendre


def _solid_harmonic(l: int, x: np.ndarray) -> np.ndarray:
    """r^l P_l(z / r) at the points ``x`` (..., 3)."""
    r = np.linalg.norm(x, axis=-1)
    c = np.where(r > 0, x[..., 2] / np.where(r > 0, r, 1.0), 1.0)
    return r**l * legendre.legval(c, [0] * l + [1])


def _velocity(l: int, a: float, b: float, x: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """Lamb's interior Stokes flow of degree l (module docstring) at ``x`` (..., 3), η = 1."""
    def grad(f, pts):
        out = np.empty(pts.shape)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            out[..., k] = (f(pts + e) - f(pts - e)) / (2 * h)
        return out

    phi = grad(lambda p: _solid_harmonic(l, p), x)
    p = _solid_harmonic(l, x)
    r2 = np.sum(x * x, axis=-1)
    c1 = (l + 3) / (2.0 * (l + 1) * (2 * l + 3))
    c2 = l / ((l + 1) * (2.0 * l + 3))
    return a * phi + b * (c1 * r2[..., None] * phi - c2 * x * p[..., None])


def _surface_terms(l: int, a: float, b: float, theta: float, h: float = 1e-4):
    """(σ_rθ, σ_rr + p-part, v_r) of the flow (A, B) at the unit sphere's point at polar angle ``theta``."""
    n = np.array([math.sin(theta), 0.0, math.cos(theta)])
    t = np.array([math.cos(theta), 0.0, -math.sin(theta)])
    grad_v = np.empty((3, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        grad_v[:, k] = (_velocity(l, a, b, n + e) - _velocity(l, a, b, n - e)) / (2 * h)
    pressure = b * _solid_harmonic(l, n)
    sigma = -pressure * np.eye(3) + grad_v + grad_v.T
    return t @ sigma @ n, n @ sigma @ n, n @ _velocity(l, a, b, n)


def decay_time(l: int) -> float:
    """τ_l γ / (η R): the decay time of the degree-l shape mode of a free viscous drop in Stokes flow."""
    if l < 2:
        raise ValueError("decay_time: l >= 2 (l = 0 and 1 are volume and translation)")
    theta = 0.7  # any angle where P_l and its derivative do not vanish
    p_l = legendre.legval(math.cos(theta), [0] * l + [1])
    # the conditions are linear in (A, B): columns for (1, 0) and (0, 1); δ = 1, γ = 1, R = 1
    cols = [_surface_terms(l, 1.0, 0.0, theta), _surface_terms(l, 0.0, 1.0, theta)]
    m = np.array([[cols[0][0], cols[1][0]], [cols[0][1], cols[1][1]]])
    rhs = np.array([0.0, -(l - 1) * (l + 2) * p_l])
    a, b = np.linalg.solve(m, rhs)
    v_r = _surface_terms(l, a, b, theta)[2]
    return -p_l / v_r  # dδ/dt = v_r / P_l = -δ / τ


def affine_bound() -> float:
    """Upper bound on τ_2 γ / (η R) from the affine flow with the mode's surface velocity: surface energy
    γ ΔA = (8π/5) γ R² δ², dissipation of v = δ' (-x/2, -y/2, z): 2 η (3/2) (4π/3) R³ δ'², so τ <= 5/4."""
    return 1.25


__all__ = ["decay_time", "affine_bound"]
