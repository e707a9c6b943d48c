"""The tissue model: spheroids as one incompressible, very viscous liquid with a surface tension (tissue liquidity).

Every particle of a material with ``model = "tissue"`` belongs to one continuum, whatever its spheroid: the
neighbourhoods run over all tissue particles, so touching spheroids fuse like two drops, driven by the surface
tension γ against the viscosity η on the visco-capillary time τ = η a0 / γ.  See ``docs/tissue.md`` for the
derivations and the validation.

Numerics (weakly compressible SPH, all in simulation units; γ and η are scaled to 1 for the reference material):

- Kernel: Wendland C2 with one support radius H = ``SUPPORT_SPACINGS`` x the particle-volume spacing V^(1/3).
- Density by the continuity equation, dρ_i/dt = ρ_i Σ_j V_j (v_i - v_j)·∇_i W_ij (V_j = m_j / ρ_j), so a free
  surface needs no correction; equation of state p_i = K (ρ_i/ρ_n - 1), K chosen so that the Laplace pressure
  changes the density by 1 %.
- Pressure force F_i = -Σ_j V_i V_j (p_i + p_j) ∇_i W_ij (pairwise antisymmetric; zero pressure outside).
- Viscosity (Monaghan & Gingold 1983, Cleary 1998; Monaghan 2005 §6), a central pair force that conserves linear
  and angular momentum and converges to η [∇²v + 2∇(∇·v)] (η ∇²v in incompressible flow):
  F_i = Σ_j 2(d+2) η_ij V_i V_j (v_ij·r_ij) / (r_ij² + 0.01 H²) ∇_i W_ij,  η_ij = 2 η_i η_j / (η_i + η_j).
- Surface tension as a continuum surface force (Brackbill, Kothe & Zemach 1992; Morris 2000) on a free
  surface: F_i = 2 γ κ_i V_i ∇c_i with the colour gradient ∇c_i = Σ_j V_j ∇_i W_ij and the curvature
  κ_i = ∇·n (:func:`surface_tension_forces`); its net force and net torque are removed
  (:func:`remove_net_force_and_torque`) so that linear and angular momentum are conserved.
- Creeping flow with rescaled inertia: the particles carry a numerical density ρ_n = η² / (Oh² γ a) for a
  numerical Ohnesorge number Oh (Reynolds number 1/Oh²); ``validation/tissue`` measures how much the sintering
  curve changes when the inertia is halved or doubled.  The step is the smaller of the viscous limit
  0.0625 h² ρ_n / η and the acoustic one 0.25 h / c (h = H/2, c² = K / ρ_n), chosen automatically.
- Optionally an elastic-viscoplastic extra stress (a Maxwell element, a yield stress: Saramito 2007) per particle,
  :mod:`.tissue_stress`; the pairwise viscosity then carries the Newtonian part η - G λ.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..errors import SimulationUnstable
from ..neighbors import VerletList
from ..schema import Key
from ..tissue_units import reference_tissue
from .base import Term
from .tissue_stress import (
    PAIR_FASTMATH,
    WENDLAND_NORM,
    deviatoric_norm,
    stress_forces,
    update_stress,
    velocity_gradients,
)

#: support radius of the tissue kernels in particle-volume spacings V^(1/3) ((4/3) π 2.5³ = 65 particle volumes,
#: a0/H ~ 3 at 2,000 particles)
SUPPORT_SPACINGS = 2.5
#: |∇c| H above which a particle has a normal and feels the surface force (a sharp flat surface: 1.5 at its
#: edge; the interior: of order 0.01-0.1 from disorder)
NORMAL_GRADIENT = 0.1
#: the largest |κ| H (the first contact of two spheroids is a cusp)
MAX_CURVATURE_SUPPORTS = 3.0
#: viscous and acoustic stability limits (Courant numbers, h = H/2): Morris et al. 1997 give 0.125 for the
#: viscous one. The engine's solver.dt = "auto" takes DT_SAFETY = 0.5 of the smallest limit: a resting drop with
#: this viscosity form and kernel went unstable at the full 0.125 and is stable at 0.0625
VISCOUS_COURANT = 0.125
ACOUSTIC_COURANT = 0.5
#: the numerical shear modulus of a tissue with a yield stress and no shear_modulus, over the bulk modulus K:
#: it keeps the longitudinal wave speed within sqrt(4/3) of the acoustic one and the elastic strain at yield
#: τ_y / G within (density_tolerance x 4) x τ_y a0 / (2γ): 2 % at the Bingham number τ_y a0 / γ = 1
UNYIELDED_MODULUS = 0.25

TISSUE_KEYS = {
    "duration": Key("float", 10.0, "τ", "Tissue runs: simulated time in visco-capillary times τ = η a0 / γ of the "
                    "first tissue spheroid (a0 its radius); the solver.frames frames are spread evenly over it and "
                    "the step is chosen automatically (solver.dt and solver.steps_per_frame are not used).",
                    lo=0.0, lo_open=True),
    "ohnesorge": Key("float", 3.0, "1", "Numerical Ohnesorge number Oh = η / sqrt(ρ γ a0) that sets the rescaled "
                     "inertia (real tissue: ~1e6); Reynolds number 1/Oh² (0.11 at 3). The step, and so the cost, "
                     "scales as 1/Oh² (docs/tissue.md: how much the inertia changes the results).", lo=1.0),
    "density_tolerance": Key("float", 0.01, "1", "Relative density change of the equation of state under the "
                             "Laplace pressure 2γ/a0 (sets the bulk modulus K = 2γ/(a0 x this)).", lo=1e-4, hi=0.1),
}


# ---- kernels ------------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def wendland(r, big_h):
    """Wendland C2 kernel in 3D, support ``big_h``: 21/(2π H³) (1-q)⁴ (1+4q)."""
    q = r / big_h
    if q >= 1.0:
        return 0.0
    a = 1.0 - q
    return WENDLAND_NORM / big_h**3 * a * a * a * a * (1.0 + 4.0 * q)


@njit(cache=True, inline="always")
def wendland_grad(r, big_h):
    """dW/dr of the Wendland C2 kernel: -21/(2π H⁴) 20 q (1-q)³ (the gradient is this times r_hat)."""
    q = r / big_h
    if q >= 1.0:
        return 0.0
    a = 1.0 - q
    return -20.0 * WENDLAND_NORM / big_h**4 * q * a * a * a


@njit(parallel=True, cache=True)
def tissue_state(vol0, rel_rho, bulk, volume, pressure):
    """Current volumes V0 / (ρ/ρ_n) and pressures K (ρ/ρ_n - 1) of the tissue particles."""
    for i in prange(vol0.shape[0]):
        volume[i] = vol0[i] / rel_rho[i]
        pressure[i] = bulk * (rel_rho[i] - 1.0)


@njit(parallel=True, cache=True, fastmath=PAIR_FASTMATH)
def tissue_forces(x, v, rel_rho, volume, pressure, eta, start, index, big_h, force, drho, grad_c, colour,
                  virial, near, weight, count, uniform_eta=False):
    """Pressure and viscous forces, the continuity equation and the colour gradient (gather, no atomics); also the
    pairs within the support for the step's later kernels (what :func:`.tissue_stress.near_pairs` writes).

    Parameters
    ----------
    x, v : (n, 3) positions and velocities of the tissue particles
    rel_rho : (n,) density over the numerical rest density
    volume, pressure : (n,) from :func:`tissue_state`; eta : (n,) viscosities
    start, index : neighbour list within at least ``big_h``; big_h : kernel support
    force : (n, 3) output, the physical pressure + viscous force on each particle
    drho : (n,) output, d(ρ/ρ_n)/dt by the continuity equation
    grad_c : (n, 3) output, ∇c_i = Σ_j V_j ∇_i W_ij, the gradient of the colour (Shepard) field, pointing inward
    colour : (n,) output, c_i = Σ_j V_j W_ij (self included): 1 inside, 1/2 at a sharp flat surface
    virial : (n,) output, the local pressure (1/(6 V_i)) Σ_j r_ij·F_ij of the pressure forces
    near, weight, count : outputs, the pairs closer than ``big_h`` and their V_j W'(r)/r
        (:func:`.tissue_stress.near_pairs`)
    uniform_eta : every particle has the viscosity ``eta[0]`` (the pairs' harmonic mean is skipped: it is that)
    """
    n = x.shape[0]
    if near.shape[0] < index.shape[0] or weight.shape[0] < index.shape[0] or count.shape[0] < n:
        raise ValueError("tissue_forces: near and weight need len(index) entries, count one a particle")
    eps = 0.01 * big_h * big_h
    h2 = big_h * big_h
    inv_h = 1.0 / big_h
    grad_w = -20.0 * WENDLAND_NORM * inv_h**5  # dW/dr / r = grad_w (1-q)^3
    w_norm = WENDLAND_NORM * inv_h**3
    for i in prange(n):
        vi = volume[i]
        pi = pressure[i]
        ei = eta[i]
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        wi0, wi1, wi2 = v[i, 0], v[i, 1], v[i, 2]
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        div = 0.0
        vir = 0.0
        col = 0.0
        m = start[i]
        # V_i and the kernels' constants are applied to the sums after the loop, not per pair
        for k in range(start[i], start[i + 1]):
            j = index[k]
            d0 = xi0 - x[j, 0]
            d1 = xi1 - x[j, 1]
            d2 = xi2 - x[j, 2]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 >= h2:
                continue
            q = math.sqrt(r2) * inv_h
            a = 1.0 - q
            a3 = a * a * a
            vj = volume[j]
            w = vj * (grad_w * a3)  # V_j ∇_i W_ij = w r_ij
            near[m] = j
            weight[m] = w
            m += 1
            col += vj * (a3 * a) * (1.0 + 4.0 * q)
            ur = (wi0 - v[j, 0]) * d0 + (wi1 - v[j, 1]) * d1 + (wi2 - v[j, 2]) * d2
            div += ur * w
            g0 += w * d0
            g1 += w * d1
            g2 += w * d2
            # (p_i + p_j) and the viscous term, both times V_j ∇_i W_ij; V_i after the loop
            conservative = -(pi + pressure[j]) * w
            eta_ij = ei if uniform_eta else 2.0 * ei * eta[j] / (ei + eta[j])
            scale = conservative + 10.0 * eta_ij * ur / (r2 + eps) * w
            f0 += scale * d0
            f1 += scale * d1
            f2 += scale * d2
            vir += conservative * r2
        force[i, 0] = vi * f0
        force[i, 1] = vi * f1
        force[i, 2] = vi * f2
        grad_c[i, 0] = g0
        grad_c[i, 1] = g1
        grad_c[i, 2] = g2
        colour[i] = w_norm * (vi + col)
        drho[i] = rel_rho[i] * div
        virial[i] = vir / 6.0  # (1 / (6 V_i)) Σ r_ij·F_ij of the pressure forces, F_ij ∝ V_i
        count[i] = m - start[i]


@njit(parallel=True, cache=True)
def surface_normals(grad_c, threshold, normal):
    """Outward unit normals n_j = -∇c_j / |∇c_j| into ``normal`` (n, 3), zeros where |∇c_j| < ``threshold`` (no
    surface there); one root and division per particle, not per pair of :func:`surface_tension_forces`."""
    for j in prange(grad_c.shape[0]):
        g = math.sqrt(grad_c[j, 0] ** 2 + grad_c[j, 1] ** 2 + grad_c[j, 2] ** 2)
        if g < threshold:
            normal[j, 0] = 0.0
            normal[j, 1] = 0.0
            normal[j, 2] = 0.0
        else:
            normal[j, 0] = -grad_c[j, 0] / g
            normal[j, 1] = -grad_c[j, 1] / g
            normal[j, 2] = -grad_c[j, 2] / g


@njit(parallel=True, cache=True, fastmath=PAIR_FASTMATH)
def surface_tension_forces(x, volume, gamma, grad_c, normal, colour, colour_bulk, depth_c, depth_d, start, near,
                           weight, count, big_h, force, curvature):
    """Continuum surface force F_i = 2 γ_i κ_i V_i ∇c_i (Brackbill, Kothe & Zemach 1992) near the free surface.

    The outward normal is n_i = -∇c_i / |∇c_i|; the curvature κ_i = ∇_s·n is the surface divergence of the
    normals over the neighbours that have one (|∇c_j| H >= ``NORMAL_GRADIENT``; ``normal`` from
    :func:`surface_normals`, zero rows for the others): the SPH divergence with the
    separations projected on i's tangent plane, normalised by the same neighbours' tangential moment, so that a
    truncated neighbourhood still gives the divergence of a linear field (the renormalisation of Morris 2000).
    The factor 2: the particles sample only the inner half of the colour field's transition
    (∫ |∇c| dz over the inside of a sharp surface is c(inside) - c(surface) = 1/2).  A particle at depth d
    (from its colour c_i / ``colour_bulk`` through the flat profile ``depth_c`` -> ``depth_d``; ``colour_bulk`` is
    the colour inside the sampled tissue, 1 up to the lattice's discretisation) measures the curvature of its own
    level set; the force uses the surface's, κ_s = κ / (1 + κ d/2).  No area factor: at rest the pressure jump
    across the smeared surface is the line integral of the force density along the normal, ∇p = f, so
    Δp = γ κ_s ∫|∇c| dn = γ κ_s whatever the depth; and particle by particle, a uniform pressure p exerts
    -2 p V_i ∇c_i through the symmetric pressure force, which the force 2 γ κ_s V_i ∇c_i balances at p = γ κ_s.
    (An area element (1 - κ_s d/2)² of the surface, tried before, lowered the Laplace pressure to 0.85 of 2γ/R
    in the EOS pressure at 1,000 particles.)  ``start, near, weight, count``: the pairs within the support ``big_h``
    and their V_j W'(r)/r (:func:`.tissue_stress.near_pairs`).
    """
    n = x.shape[0]
    inv_h = 1.0 / big_h
    kmax = MAX_CURVATURE_SUPPORTS * inv_h
    for i in prange(n):
        curvature[i] = 0.0
        force[i, 0] = 0.0
        force[i, 1] = 0.0
        force[i, 2] = 0.0
        n0, n1, n2 = normal[i, 0], normal[i, 1], normal[i, 2]
        if n0 == 0.0 and n1 == 0.0 and n2 == 0.0:
            continue
        num = 0.0
        den = 0.0
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        for k in range(start[i], start[i] + count[i]):
            j = near[k]
            nj0, nj1, nj2 = normal[j, 0], normal[j, 1], normal[j, 2]
            if nj0 == 0.0 and nj1 == 0.0 and nj2 == 0.0:  # no normal: |∇c_j| below the threshold
                continue
            d0 = xi0 - x[j, 0]
            d1 = xi1 - x[j, 1]
            d2 = xi2 - x[j, 2]
            dw = weight[k]
            dn = d0 * n0 + d1 * n1 + d2 * n2  # r_ij projected on the tangent plane of i
            t0, t1, t2 = d0 - dn * n0, d1 - dn * n1, d2 - dn * n2
            m0 = nj0 - n0
            m1 = nj1 - n1
            m2 = nj2 - n2
            num += dw * (m0 * t0 + m1 * t1 + m2 * t2)
            den += dw * (t0 * t0 + t1 * t1 + t2 * t2)
        if den == 0.0:
            continue
        # surface divergence: Σ w (n_j - n_i)·t_ij ≈ -(∇_s·n / 2) Σ w |t_ij|² for a linear n (isotropic in the plane)
        kappa = min(max(-2.0 * num / den, -kmax), kmax)
        # the particle lies a depth d below the surface (from its colour value, flat profile): the surface's
        # curvature is κ_s = κ / (1 + κ d / 2), the curvature that sets the pressure jump γ κ_s
        d = np.interp(colour[i] / colour_bulk, depth_c, depth_d)
        kappa_s = kappa / (1.0 + 0.5 * kappa * d)
        curvature[i] = kappa_s
        scale = 2.0 * gamma[i] * kappa_s * volume[i]
        force[i, 0] = scale * grad_c[i, 0]
        force[i, 1] = scale * grad_c[i, 1]
        force[i, 2] = scale * grad_c[i, 2]


def remove_net_force_and_torque(x: np.ndarray, volume: np.ndarray, force: np.ndarray) -> np.ndarray:
    """``force`` less a uniform force and a rigid-rotation force field, both in proportion to the particle
    volumes, that carry its net force and its net torque about the volume centroid: the continuum surface force
    is not pairwise, so on a disordered surface its discrete sum has a small net force and torque, and the torque,
    never removed, spun a jittered 500-particle doublet up into a tumbling, centrifugally stretched body within
    2 τ. The correction is ΔF_i = -V_i (F_net / ΣV + (J⁻¹ T_net) × (x_i - c)), J = Σ V_i (|r_i|² 1 - r_i r_iᵀ):
    its own net force is F_net (Σ V_i r_i = 0) and its net torque T_net.  One correction over all tissue
    particles: for spheroids not yet touching it conserves the total momenta, not each body's.
    """
    total, c, net, torque, inertia = _net_force_and_torque(x, volume, force)
    omega = np.linalg.solve(inertia, torque)
    out = np.empty_like(force)
    _subtract_rigid(x, volume, force, net / total, omega, c, out)
    return out


@njit(cache=True)
def _net_force_and_torque(x, volume, force):
    """ΣV, the volume centroid c, the net force, the net torque about c and J (:func:`remove_net_force_and_torque`)
    in two serial passes (the sums' order, and so their bits, do not depend on the thread count)."""
    total = 0.0
    c0 = c1 = c2 = 0.0
    f0 = f1 = f2 = 0.0
    for i in range(x.shape[0]):
        vi = volume[i]
        total += vi
        c0 += vi * x[i, 0]
        c1 += vi * x[i, 1]
        c2 += vi * x[i, 2]
        f0 += force[i, 0]
        f1 += force[i, 1]
        f2 += force[i, 2]
    c0 /= total
    c1 /= total
    c2 /= total
    t0 = t1 = t2 = 0.0
    j00 = j01 = j02 = j11 = j12 = j22 = 0.0
    for i in range(x.shape[0]):
        vi = volume[i]
        r0, r1, r2 = x[i, 0] - c0, x[i, 1] - c1, x[i, 2] - c2
        t0 += r1 * force[i, 2] - r2 * force[i, 1]
        t1 += r2 * force[i, 0] - r0 * force[i, 2]
        t2 += r0 * force[i, 1] - r1 * force[i, 0]
        rr = r0 * r0 + r1 * r1 + r2 * r2
        j00 += vi * (rr - r0 * r0)
        j11 += vi * (rr - r1 * r1)
        j22 += vi * (rr - r2 * r2)
        j01 -= vi * r0 * r1
        j02 -= vi * r0 * r2
        j12 -= vi * r1 * r2
    inertia = np.array([[j00, j01, j02], [j01, j11, j12], [j02, j12, j22]])
    return total, np.array([c0, c1, c2]), np.array([f0, f1, f2]), np.array([t0, t1, t2]), inertia


@njit(parallel=True, cache=True)
def _subtract_rigid(x, volume, force, accel, omega, c, out):
    """out_i = F_i - V_i (a + ω × (x_i - c))."""
    for i in prange(x.shape[0]):
        vi = volume[i]
        r0, r1, r2 = x[i, 0] - c[0], x[i, 1] - c[1], x[i, 2] - c[2]
        out[i, 0] = force[i, 0] - vi * (accel[0] + omega[1] * r2 - omega[2] * r1)
        out[i, 1] = force[i, 1] - vi * (accel[1] + omega[2] * r0 - omega[0] * r2)
        out[i, 2] = force[i, 2] - vi * (accel[2] + omega[0] * r1 - omega[1] * r0)


@njit(parallel=True, cache=True)
def _add_scaled(force, idx, f, scale):
    """force[idx[i]] += scale[i] f[i] (``idx`` distinct; NumPy's fancy-index add took 100 ns a particle)."""
    for i in prange(idx.shape[0]):
        k = idx[i]
        for c in range(3):
            force[k, c] += scale[i] * f[i, c]


def flat_colour_profile(big_h: float, n: int = 2001) -> tuple[np.ndarray, np.ndarray]:
    """The colour value c(d) = 1/2 + ∫_0^d W_1D(z) dz at depth d inside a sharp flat surface (Wendland C2),
    as increasing arrays (c, d) for interpolation; W_1D(z) = 2π ∫_|z|^H W(r) r dr."""
    r = np.linspace(0.0, big_h, 4001)
    w = WENDLAND_NORM / big_h**3 * (1 - r / big_h) ** 4 * (1 + 4 * r / big_h)
    tail = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] * r[1:] + w[:-1] * r[:-1]) * np.diff(r))])
    w1d = 2 * np.pi * (tail[-1] - tail)  # W_1D at z = r
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (w1d[1:] + w1d[:-1]) * np.diff(r))])
    d = np.linspace(0.0, big_h, n)
    return np.ascontiguousarray(0.5 + np.interp(d, r, cdf)), np.ascontiguousarray(d)


class TissueModel:
    """Arrays and per-step work of the tissue particles ``idx`` (one continuum over all their spheroids)."""

    def __init__(self, idx, x0, vol, spacing, gamma, eta, radius_min, ohnesorge, density_tolerance,
                 modulus=None, relaxation_time=None, yield_stress=None):
        """``eta``: each particle's long-time viscosity; ``modulus``, ``relaxation_time`` and ``yield_stress``
        (None: none) its elastic-viscoplastic element (:mod:`.tissue_stress`): G, λ and τ_y, simulation units.
        The element's viscosity G λ is part of ``eta``: the pairwise Newtonian viscosity carries η - G λ.  A
        particle with a yield stress and G = 0 gets the numerical modulus K / 4 (``UNYIELDED_MODULUS`` of the bulk
        modulus): below yield it is a solid whose strain τ_y / G stays small, as its density change stays within
        ``density_tolerance``."""
        self.idx = np.ascontiguousarray(idx, np.int64)
        self.n = len(self.idx)
        self.all = self.n == len(x0) and bool(np.all(self.idx == np.arange(len(x0))))
        self.vol0 = np.ascontiguousarray(vol[self.idx], np.float64)
        self.big_h = SUPPORT_SPACINGS * spacing
        self.eta = np.ascontiguousarray(eta, np.float64)
        self.gamma = np.ascontiguousarray(gamma, np.float64)
        # one numerical density for the continuum: every spheroid's Oh at least `ohnesorge`
        self.rho = float(np.min(self.eta**2) / (ohnesorge**2 * float(np.max(self.gamma)) * radius_min))
        # bulk modulus: the Laplace pressure of the smallest spheroid changes the density by the tolerance
        self.bulk = 2.0 * float(np.max(self.gamma)) / radius_min / density_tolerance
        zeros = np.zeros(self.n)
        self.yield_stress = np.ascontiguousarray(zeros if yield_stress is None else yield_stress, np.float64)
        modulus = np.array(zeros if modulus is None else modulus, np.float64)
        modulus[(modulus == 0.0) & (self.yield_stress > 0.0)] = UNYIELDED_MODULUS * self.bulk
        self.modulus = modulus
        lam = np.asarray(zeros if relaxation_time is None else relaxation_time, np.float64)
        with np.errstate(divide="ignore"):  # λ = 0: the element relaxes at once (perfectly plastic at yield)
            self.relax_rate = np.where(lam > 0.0, 1.0 / np.where(lam > 0.0, lam, 1.0), math.inf)
        # the Newtonian part of the viscosity: the Maxwell element carries G λ of the long-time viscosity
        self.eta_newtonian = np.ascontiguousarray(self.eta - modulus * lam, np.float64)
        if np.any(self.eta_newtonian <= 0.0):
            raise ValueError("tissue: shear_modulus x relaxation_time must be below the viscosity")
        self.uniform_eta = bool(np.all(self.eta_newtonian == self.eta_newtonian[0])) if self.n else True
        self.elastic = bool(np.any(modulus > 0.0))
        # longitudinal waves: the bulk modulus and 4/3 of the shear modulus
        self.sound_speed = math.sqrt((self.bulk + 4.0 / 3.0 * float(modulus.max(initial=0.0))) / self.rho)
        h = 0.5 * self.big_h
        self.dt_viscous = VISCOUS_COURANT * h * h * self.rho / float(np.max(self.eta))
        self.dt_acoustic = ACOUSTIC_COURANT * h / self.sound_speed
        # the explicit coupling of v and the element's stress: stable for dt G / η_s <= 1 (tissue_stress)
        elastic = modulus > 0.0
        self.dt_elastic = (float(np.min(self.eta_newtonian[elastic] / modulus[elastic])) if elastic.any()
                           else math.inf)
        self.dt_stable = min(self.dt_viscous, self.dt_acoustic, self.dt_elastic)
        self.rel_rho = np.ones(self.n)
        self.drho = np.zeros(self.n)
        self.force = np.zeros((self.n, 3))
        self.surface_force = np.zeros((self.n, 3))
        self.grad_c = np.zeros((self.n, 3))
        self.normal = np.zeros((self.n, 3))
        self.curvature = np.zeros(self.n)
        self.colour = np.zeros(self.n)
        self.depth_c, self.depth_d = flat_colour_profile(self.big_h)
        self.colour_bulk = None
        self.virial = np.zeros(self.n)
        self._volume = np.zeros(self.n)
        self._pressure = np.zeros(self.n)
        self.pairs = VerletList(self.big_h, 0.15 * self.big_h, np.zeros(self.n, np.int64), cross_only=False)
        # the step's pairs within the support (tissue_forces writes them for the later kernels), rows as the list's
        self.near = np.zeros(0, np.int64)
        self.near_weight = np.zeros(0)
        self.near_count = np.zeros(self.n, np.int64)
        rows = self.n if self.elastic else 0  # the element's arrays only where one is used
        self.stress = np.zeros((rows, 6))
        self.grad_v = np.zeros((rows, 9))
        self.correction = np.zeros((rows, 6))
        self.stress_force = np.zeros((rows, 3))

    def _local(self, a):
        return a if self.all else np.ascontiguousarray(a[self.idx])

    def compute(self, x_all, v_all):
        """Forces (physical, simulation units) at the given state into ``self.force``; also d(rel_rho)/dt."""
        x = self._local(x_all)
        v = self._local(v_all)
        self.pairs.update(x)
        start = self.pairs.start
        if len(self.near) < len(self.pairs.index):  # the list grew at a rebuild
            self.near = np.zeros(len(self.pairs.index), np.int64)
            self.near_weight = np.zeros(len(self.pairs.index))
        near, weight, count = self.near, self.near_weight, self.near_count
        tissue_state(self.vol0, self.rel_rho, self.bulk, self._volume, self._pressure)
        tissue_forces(x, v, self.rel_rho, self._volume, self._pressure, self.eta_newtonian, start, self.pairs.index,
                      self.big_h, self.force, self.drho, self.grad_c, self.colour, self.virial, near, weight, count,
                      self.uniform_eta)
        if self.colour_bulk is None:  # the sampled interior's colour value (the first call: the rest state)
            inside = np.sqrt(np.sum(self.grad_c**2, axis=1)) * self.big_h < NORMAL_GRADIENT
            self.colour_bulk = float(np.median(self.colour[inside])) if inside.any() else 1.0
        surface_normals(self.grad_c, NORMAL_GRADIENT * (1.0 / self.big_h), self.normal)
        surface_tension_forces(x, self._volume, self.gamma, self.grad_c, self.normal, self.colour, self.colour_bulk,
                               self.depth_c, self.depth_d, start, near, weight, count, self.big_h,
                               self.surface_force, self.curvature)
        self.force += remove_net_force_and_torque(x, self._volume, self.surface_force)
        if self.elastic:
            velocity_gradients(x, v, start, near, weight, count, self.grad_v, self.correction)
            stress_forces(x, self._volume, self.stress, self.correction, start, near, weight, count,
                          self.stress_force)
            self.force += self.stress_force
        return self.force

    def advance_density(self, dt):
        """The step's density change, and the extra stress by the velocity gradients of :meth:`compute`."""
        self.rel_rho += dt * self.drho
        if self.elastic:
            update_stress(self.stress, self.grad_v, dt, self.modulus, self.relax_rate, self.yield_stress)

    def stress_norm(self) -> np.ndarray:
        """(n,) |τ_d| of the extra stresses (zeros without an elastic element)."""
        return deviatoric_norm(self.stress) if self.elastic else np.zeros(self.n)

    @property
    def volume(self) -> np.ndarray:
        """(n,) current particle volumes V0 / (ρ / ρ_n)."""
        return self.vol0 / self.rel_rho

    def mechanical_pressure(self, x_all, v_all) -> np.ndarray:
        """(n,) local virial pressure of the pressure forces at the given state (measurement only)."""
        self.compute(x_all, v_all)
        return self.virial.copy()


class TissueTerm(Term):
    """The tissue model on the particles of every material with ``model = "tissue"``: one incompressible viscous
    continuum with surface tension over all tissue spheroids (see ``docs/tissue.md``); the table sets how long a
    tissue run lasts and its numerics."""

    name = "tissue"
    table = "tissue"
    title = "[tissue] (tissue runs only: duration and numerics of model = \"tissue\")"
    keys = TISSUE_KEYS
    order = 25
    #: |τ_d| of the elastic-viscoplastic element (simulation stress units, x [units] stress_pa for Pa; 0 without
    #: one and for the particles of other models): where it equals the yield stress the tissue flows
    field_names = ("tissue_stress",)
    stable_dt_reason = ("viscous limit 0.125 (H/2)^2 rho_n / eta and acoustic limit 0.5 (H/2) / c of the tissue's "
                        "rescaled inertia; with an elastic element also eta_newtonian / shear modulus")

    @classmethod
    def setup(cls, scenario, state):
        idx = state.particles_of_model("tissue")
        if len(idx) == 0:
            return None
        return cls(scenario, state, idx)

    def __init__(self, scenario, state, idx):
        opts = self.options(scenario)
        ref = reference_tissue(scenario.data)
        ref_mat, ref_radius = ref
        gamma_ref, eta_ref = ref_mat["surface_tension"], ref_mat["viscosity"]
        gamma = state.per_particle(scenario, lambda m: m["surface_tension"] / gamma_ref if m["model"] == "tissue"
                                   else 0.0)[idx]
        eta = state.per_particle(scenario, lambda m: m["viscosity"] / eta_ref if m["model"] == "tissue"
                                 else 0.0)[idx]
        radii = np.asarray(state.spheroid_table["radius"])[np.unique(state.spheroid[idx])]
        # the spacing of the particle volumes, V^(1/3) (median): H then holds (4/3) π 2.5³ = 65 particle volumes
        # whatever the sampling's disorder (the median nearest distance of a jittered lattice is ~10 % shorter)
        spacing = float(np.median(np.cbrt(state.vol[idx])))
        # the elastic-viscoplastic element in simulation units: stresses over γ_ref / L, times over η_ref L / γ_ref
        units = scenario.data["units"]
        stress_unit, hours = units["stress_pa"], units["time_h"]
        modulus = state.per_particle(scenario, lambda m: m["shear_modulus"] / stress_unit if m["model"] == "tissue"
                                     else 0.0)[idx]
        relaxation = state.per_particle(scenario, lambda m: m["relaxation_time"] / hours if m["model"] == "tissue"
                                        else 0.0)[idx]
        yield_stress = state.per_particle(scenario, lambda m: m["yield_stress"] / stress_unit
                                          if m["model"] == "tissue" else 0.0)[idx]
        self.model = TissueModel(idx, state.x0, state.vol, spacing, gamma, eta, float(radii.min()),
                                 opts["ohnesorge"], opts["density_tolerance"], modulus, relaxation, yield_stress)
        self.tau = float(ref_radius)  # τ = η a0 / γ with γ = η = 1 for the reference material
        self.duration = opts["duration"] * self.tau
        state.frame_time = self.duration / scenario.solver["frames"]
        # the engine's force is F_eng with a = F_eng / m, m = rest_density x V0; the tissue's inertia is ρ_n V0
        self.force_scale = state.rho0[idx] / self.model.rho
        # the tissue's dissipation is its viscosity: the medium's velocity damping leaves its spheroids alone
        state.damped[np.unique(state.spheroid[idx])] = False
        state.fields["volume_ratio"][idx] = 1.0

    def stable_dt(self, state):
        return self.model.dt_stable

    def add_forces(self, state, force):
        model = self.model
        _add_scaled(force, model.idx, model.compute(state.x, state.v), self.force_scale)

    def commit(self, state):
        model = self.model
        model.advance_density(state.dt)
        state.fields["volume_ratio"][model.idx] = 1.0 / model.rel_rho

    def check(self, state, frame):
        if self.model.elastic and not np.isfinite(self.model.stress).all():
            raise SimulationUnstable(f"frame {frame}: the tissue's extra stress (shear_modulus, yield_stress) is not "
                                     "finite: the step is too long for the elastic element")
        ratio = self.model.rel_rho
        if not np.isfinite(ratio).all() or ratio.min() < 0.8 or ratio.max() > 1.2:
            raise SimulationUnstable(f"frame {frame}: tissue density left [0.8, 1.2] of its rest value "
                                     f"({ratio.min():.3g}-{ratio.max():.3g}); tissue.density_tolerance is too large "
                                     "or the step too long")

    def fields(self, state):
        out = np.zeros(state.n)
        out[self.model.idx] = self.model.stress_norm()
        return {"tissue_stress": out}

    def describe(self):
        m = self.model
        element = ""
        if m.elastic:
            lam = np.where(np.isfinite(m.relax_rate), 1.0 / m.relax_rate, 0.0)
            element = (f", elastic-viscoplastic element G {m.modulus.max():.4g}, relaxation time {lam.max():.4g}, "
                       f"yield stress {m.yield_stress.max():.4g}")
        return (f"tissue: {m.n} particles, support {m.big_h:.4g}, numerical density {m.rho:.4g}, bulk modulus "
                f"{m.bulk:.4g}{element}, step {m.dt_stable:.4g} (viscous {m.dt_viscous:.4g}, acoustic "
                f"{m.dt_acoustic:.4g}" + (f", elastic {m.dt_elastic:.4g}" if m.elastic else "") + "), "
                f"tau {self.tau:.4g}, duration {self.duration:.4g}")


__all__ = ["TissueTerm", "TissueModel", "tissue_state", "tissue_forces", "surface_tension_forces",
           "surface_normals", "remove_net_force_and_torque",
           "flat_colour_profile", "wendland",
           "wendland_grad",
           "TISSUE_KEYS"]
