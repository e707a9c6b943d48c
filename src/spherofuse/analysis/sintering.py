"""Viscous sintering of two equal drops: the reference models and the neck of a particle doublet.

References (integrated here, by our own code):

- Frenkel (1945), J. Phys. USSR 9:385, with Eshelby's correction: early neck growth (x / a0)² = (3/2) t / τ,
  τ = η a0 / γ.
- Pokluda, Bellehumeur & Vlachopoulos (1997), AIChE J. 43:3253, the modified Frenkel model over the whole
  process, for the sintering angle θ (sin θ = x / a, a the radius of the two spherical caps):

      dθ/dt = (γ / (a0 η)) 2^(-5/3) cos θ sin θ (2 - cos θ)^(1/3) / ((1 - cos θ)(1 + cos θ)^(1/3)),
      a = a0 (4 / ((1 + cos θ)² (2 - cos θ)))^(1/3)                (volume conservation of the two caps),

  whose small-θ limit is θ² = t / τ: two thirds of Frenkel's (3/2) t / τ (the energy balance of the modified
  model assumes a different flow field; a constant discrepancy we state rather than hide).

The doublet geometry is two spherical caps of radius a whose centres are 2 a cos θ apart: neck radius a sin θ,
end-to-end length 2 a (1 + cos θ).  It goes from two touching spheres (θ = 0) to one sphere of radius
2^(1/3) a0 (θ = 90°).
"""

from __future__ import annotations

import math

import numpy as np


def cap_radius(theta: np.ndarray | float, a0: float = 1.0):
    """Radius a(θ) of the two caps of a doublet of two spheres of radius a0 (volume conserved)."""
    c = np.cos(theta)
    return a0 * (4.0 / ((1.0 + c) ** 2 * (2.0 - c))) ** (1.0 / 3.0)


def pokluda_rate(theta: float, tau: float = 1.0) -> float:
    """dθ/dt of the modified Frenkel model (Pokluda et al. 1997) at angle ``theta`` (rad)."""
    c, s = math.cos(theta), math.sin(theta)
    return (2.0 ** (-5.0 / 3.0) * c * s * (2.0 - c) ** (1.0 / 3.0)
            / ((1.0 - c) * (1.0 + c) ** (1.0 / 3.0))) / tau


def pokluda_angle(t: np.ndarray, tau: float = 1.0, theta0: float = 0.0) -> np.ndarray:
    """θ(t) (rad) of the modified Frenkel model, by an adaptive Runge-Kutta solve.

    From two touching spheres (``theta0`` = 0) the start is singular (dθ/dt ~ 1 / (2 θ τ)): the solve begins on the
    small-angle solution θ² = t / τ at t = 1e-8 τ.  With ``theta0`` > 0 (rad) it starts from a doublet pressed to
    that angle at t = 0 (the same ODE, the same volume-conserving caps).
    """
    from scipy.integrate import solve_ivp

    t = np.asarray(t, dtype=float)
    t_start, y0 = (0.0, float(theta0)) if theta0 > 0 else (1e-8 * tau, math.sqrt(1e-8))
    out = np.zeros_like(t)
    later = t > t_start
    out[~later] = np.sqrt(np.maximum(t[~later], 0.0) / tau) if theta0 <= 0 else theta0
    if later.any():
        sol = solve_ivp(lambda _t, y: [pokluda_rate(y[0], tau)], (t_start, float(t[later].max())),
                        [y0], t_eval=np.sort(t[later]), rtol=1e-10, atol=1e-12, method="DOP853")
        out[later] = np.interp(t[later], sol.t, sol.y[0])
    return out


def frenkel_neck(t: np.ndarray, tau: float = 1.0, x0: float = 0.0) -> np.ndarray:
    """Frenkel-Eshelby early-time neck radius x / a0 = sqrt(x0² + 3 t / (2 τ)).

    ``x0`` (over a0) shifts the law to a doublet that starts from a neck x0: the time origin moves to
    t0 = (2/3) x0² τ, the time the law takes from a point contact to x0.
    """
    return np.sqrt(x0 * x0 + 1.5 * np.asarray(t, float) / tau)


def angle_from_neck(x_over_a0: np.ndarray | float) -> np.ndarray:
    """Sintering angle θ (rad) whose neck a(θ) sin θ / a0 equals ``x_over_a0`` (volume-conserving caps)."""
    grid = np.linspace(0.0, 0.5 * math.pi, 20001)
    neck = cap_radius(grid) * np.sin(grid)
    return np.interp(np.asarray(x_over_a0, float), neck, grid)


def angle_from_length(length_over_a0: np.ndarray | float) -> np.ndarray:
    """Sintering angle θ (rad) whose end-to-end length 2 a(θ)(1 + cos θ) / a0 equals ``length_over_a0``."""
    grid = np.linspace(0.0, 0.5 * math.pi, 20001)
    length = 2.0 * cap_radius(grid) * (1.0 + np.cos(grid))
    return np.interp(-np.asarray(length_over_a0, float), -length, grid)


def axial_gyration(theta: np.ndarray | float, a0: float = 1.0, n: int = 400) -> np.ndarray:
    """Axial gyration radius sqrt(5 ∫x² dV / V) of the two-cap doublet at sintering angle ``theta`` (rad).

    The caps have radius a(θ) and centres at ±a cos θ (cross-section r(x)² = a² - (|x| - a cos θ)²); the measure
    is sqrt(6) a0 for two touching spheres and 2^(1/3) a0 for the final sphere (a ball of radius R gives R).
    """
    out = []
    for th in np.atleast_1d(np.asarray(theta, float)):
        a = float(cap_radius(th, a0))
        c = a * math.cos(th)
        x = np.linspace(0.0, c + a, n + 1)
        area = np.maximum(a * a - (x - c) ** 2, 0.0)
        volume = np.trapezoid(area, x)
        out.append(math.sqrt(5.0 * np.trapezoid(area * x * x, x) / volume))
    out = np.asarray(out)
    return out if np.ndim(theta) else float(out[0])


def angle_from_gyration(g_over_a0: np.ndarray | float) -> np.ndarray:
    """Sintering angle θ (rad) whose two-cap doublet has the axial gyration radius ``g_over_a0``
    (:func:`axial_gyration`; from sqrt(6) at 0 down to 2^(1/3) at 90°)."""
    grid = np.linspace(0.0, 0.5 * math.pi, 721)
    g = axial_gyration(grid)
    return np.interp(-np.asarray(g_over_a0, float), -g, grid)


def doublet_geometry(x: np.ndarray, label: np.ndarray, spacing: float) -> dict[str, float]:
    """Neck radius, end-to-end length and principal radii of a two-spheroid particle doublet.

    Parameters
    ----------
    x : (N, 3) positions; label : (N,) 0 or 1, the spheroid of each particle
    spacing : rest particle spacing (the outer particle layer lies half a spacing inside the surface)

    Returns
    -------
    dict with ``neck`` (radius of the particle cross-section at the mid-plane between the two centres of mass:
    the particles within 0.75 spacing of it, plus half a spacing), ``length`` (extent along the axis plus one
    spacing), ``gyration_radii`` (the three radii sqrt(5 λ) of the gyration tensor's eigenvalues λ: a ball of
    radius R has three equal to R).
    """
    c0 = x[label == 0].mean(axis=0)
    c1 = x[label == 1].mean(axis=0)
    axis = c1 - c0
    dist = float(np.linalg.norm(axis))
    axis = axis / dist if dist > 0 else np.array([1.0, 0.0, 0.0])
    mid = 0.5 * (c0 + c1)
    rel = x - mid
    along = rel @ axis
    radial = np.linalg.norm(rel - np.outer(along, axis), axis=1)
    slab = np.abs(along) < 0.75 * spacing  # at least one particle layer on either side of the mid-plane
    neck = float(radial[slab].max()) + 0.5 * spacing if slab.any() else 0.0
    length = float(along.max() - along.min()) + spacing
    centred = x - x.mean(axis=0)
    lam = np.linalg.eigvalsh(centred.T @ centred / len(x))
    return {"neck": neck, "length": length, "gyration_radii": np.sqrt(5.0 * lam)}


__all__ = ["cap_radius", "pokluda_rate", "pokluda_angle", "frenkel_neck", "angle_from_neck", "angle_from_length",
           "axial_gyration", "angle_from_gyration", "doublet_geometry"]
