"""The tissue's elastic-viscoplastic stress: a Maxwell element with an optional yield stress (Saramito 2007).

A tissue material may carry, beside its Newtonian viscosity, an extra stress τ that obeys the elastic-viscoplastic
law of Saramito (2007) with the upper-convected derivative ∇τ = dτ/dt - L τ - τ Lᵀ (L = ∇v):

    (1/G) ∇τ + max(0, (|τ_d| - τ_y) / (η_p |τ_d|)) τ = 2 D_dev,        |τ_d| = sqrt(τ_d : τ_d / 2),

with the shear modulus G, the element's viscosity η_p = G λ (λ the relaxation time), the yield stress τ_y and
D_dev the deviatoric rate of strain (the volume is the equation of state's).  τ_y = 0 is the upper-convected
Maxwell element, with the Newtonian viscosity η_s beside it the Oldroyd-B fluid; η_p = 0 an elastic solid below
the yield stress and a perfectly plastic one at it, which beside η_s is, up to the normal stresses that enter
|τ_d|, the Bingham fluid σ = 2 η_s D + τ_y D/|D| above yield (arrested coalescence).  The
total stress of the tissue is -p I + 2 η_s D + τ (the pairwise viscosity of :mod:`.tissue` carries 2 η_s D).

Discretisation (all kernels Wendland C2, support H; ∇_i W_ij = W'(r) r_ij / r; the pairs closer than H and their
V_j W'(r)/r from :func:`near_pairs`, or from :func:`.tissue.tissue_forces`, which writes the same):

- the corrected velocity gradient L_i = Σ_j V_j (v_j - v_i) ⊗ B_i ∇_i W_ij with B_i = C_i⁻¹,
  C_i = Σ_j V_j (x_j - x_i) ⊗ ∇_i W_ij (symmetric): exact for every affine velocity field, free surface included
  (Bonet & Lok 1999), so a rigid rotation has L_i = Ω exactly;
- the force that is minus the derivative of the stress power Σ_i V_i τ_i : L_i with respect to the velocities,
  F_i = Σ_j V_i V_j (τ_i B_i + τ_j B_j) ∇_i W_ij: pairwise antisymmetric (linear momentum), and since the stress
  power of a rigid motion is exactly zero (L_i = Ω, τ symmetric), without net torque (angular momentum);
- the stress update of one step (:func:`update_stress`), S = L τ + τ Lᵀ + 2 G D_dev at the step's start:
  without a yield stress the exponential integrator τ = e^{-dt/λ} τ + λ (1 - e^{-dt/λ}) S (the element keeps
  its viscosity G λ at any dt / λ); with one the upper-convected elastic predictor τ* = τ + dt S, then the
  relaxation term solved exactly for the step: it scales τ* by s(dt), ds/dt = -(G/η_p)(s - τ_y/|τ*_d|) from
  s = 1 while |τ*_d| > τ_y, so s = s_y + (1 - s_y) exp(-dt G/η_p), s_y = τ_y/|τ*_d| (the radial return
  s = s_y for η_p = 0);
- the step: the explicit coupling of v and τ (forces from τ_n, τ_{n+1} from L(v_n)) is a shear-wave
  oscillator damped only by the Newtonian η_s, unstable for dt G / η_s > 1 (von Neumann); the term's stable
  step includes dt <= η_s / G (:class:`.tissue.TissueModel`).
"""

from __future__ import annotations

import math

from numba import njit, prange

#: 21 / (2π): the Wendland C2 kernel in 3D is WENDLAND_NORM / H³ (1-q)⁴ (1+4q) (shared with :mod:`.tissue`)
WENDLAND_NORM = 21.0 / (2.0 * math.pi)
#: C_i counts as singular (a particle with too few or coplanar neighbours) below this determinant relative to
#: (tr C_i / 3)³ (0.05: an eigenvalue ratio of about 1/20 at worst); B_i is then the isotropic 3 / tr C_i for the
#: force and the particle measures no velocity gradient (L_i = 0: its stress neither grows nor turns, it relaxes)
SINGULAR_CORRECTION = 0.05
#: floating-point licence of the pair loops (here and in :mod:`.tissue`): fused multiply-adds only.  Full
#: ``fastmath`` lets LLVM reassociate the neighbour sums into SIMD loops of gather instructions, which ran 1.4-1.9x
#: slower than the scalar loop on the development machine (benchmarks/bench_tissue.py; a 3-load gather loop: 9.6
#: against 3.9 ns per pair); the scalar loop also keeps each sum in neighbour order
PAIR_FASTMATH = {"contract"}


@njit(parallel=True, cache=True, fastmath=PAIR_FASTMATH)
def near_pairs(x, volume, start, index, big_h, near, weight, count):
    """The pairs of a neighbour list that lie within the kernel support, with their kernel-gradient weights.

    For particle i, ``near[start[i] : start[i] + count[i]]`` are the j of ``index[start[i] : start[i + 1]]`` with
    r_ij < H, in the list's order, and ``weight`` beside them V_j W'(r_ij) / r_ij, so that V_j ∇_i W_ij = weight r_ij
    (Wendland C2: W'(r)/r = -20 (21/2π) H⁻⁵ (1 - r/H)³).  A Verlet list holds the pairs within H plus a skin; the
    kernels that run after the first pass of a step read these instead, without the distance test and the root.
    :func:`.tissue.tissue_forces` writes the same arrays in its own pass (the weights to rounding: the two
    kernels' fused multiply-adds may differ).

    Parameters
    ----------
    x : (n, 3) positions; volume : (n,) particle volumes
    start, index : neighbour list (CSR) within at least ``big_h``; big_h : kernel support H
    near : (len(index),) int64 output; weight : (len(index),) output; count : (n,) int64 output
    """
    if near.shape[0] < index.shape[0] or weight.shape[0] < index.shape[0] or count.shape[0] < x.shape[0]:
        raise ValueError("near_pairs: near and weight need len(index) entries, count one a particle")
    h2 = big_h * big_h
    inv_h = 1.0 / big_h
    grad_w = -20.0 * WENDLAND_NORM * inv_h**5  # W'(r)/r = grad_w (1-q)^3
    for i in prange(x.shape[0]):
        m = start[i]
        for k in range(start[i], start[i + 1]):
            j = index[k]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            if r2 >= h2:
                continue
            a = 1.0 - math.sqrt(r2) * inv_h
            near[m] = j
            weight[m] = volume[j] * (grad_w * a * a * a)
            m += 1
        count[i] = m - start[i]


@njit(parallel=True, cache=True, fastmath=PAIR_FASTMATH)
def velocity_gradients(x, v, start, near, weight, count, grad_v, correction):
    """Corrected velocity gradients L_i = Σ_j V_j (v_j - v_i) ⊗ B_i ∇_i W_ij and the corrections B_i = C_i⁻¹.

    Parameters
    ----------
    x, v : (n, 3) positions and velocities
    start, near, weight, count : the pairs within the support and their V_j W'(r)/r (:func:`near_pairs`)
    grad_v : (n, 9) output, L_i row by row (L[a, b] = ∂v_a/∂x_b)
    correction : (n, 6) output, the symmetric B_i as (xx, yy, zz, xy, xz, yz)
    """
    n = x.shape[0]
    for i in prange(n):
        c00 = c11 = c22 = c01 = c02 = c12 = 0.0
        l00 = l01 = l02 = l10 = l11 = l12 = l20 = l21 = l22 = 0.0
        for k in range(start[i], start[i] + count[i]):
            j = near[k]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            w = weight[k]  # V_j ∇_i W_ij = w r_ij
            g0, g1, g2 = w * d0, w * d1, w * d2
            # (x_j - x_i) ⊗ V_j ∇_i W_ij = -r_ij ⊗ w r_ij
            c00 -= d0 * g0
            c11 -= d1 * g1
            c22 -= d2 * g2
            c01 -= d0 * g1
            c02 -= d0 * g2
            c12 -= d1 * g2
            u0 = v[j, 0] - v[i, 0]
            u1 = v[j, 1] - v[i, 1]
            u2 = v[j, 2] - v[i, 2]
            l00 += u0 * g0
            l01 += u0 * g1
            l02 += u0 * g2
            l10 += u1 * g0
            l11 += u1 * g1
            l12 += u1 * g2
            l20 += u2 * g0
            l21 += u2 * g1
            l22 += u2 * g2
        # B = C^-1 by cofactors (C symmetric)
        k00 = c11 * c22 - c12 * c12
        k01 = c02 * c12 - c01 * c22
        k02 = c01 * c12 - c02 * c11
        det = c00 * k00 + c01 * k01 + c02 * k02
        trace = c00 + c11 + c22
        if trace > 0.0 and det > SINGULAR_CORRECTION * (trace / 3.0) ** 3:
            inv = 1.0 / det
            b00 = k00 * inv
            b01 = k01 * inv
            b02 = k02 * inv
            b11 = (c00 * c22 - c02 * c02) * inv
            b12 = (c01 * c02 - c00 * c12) * inv
            b22 = (c00 * c11 - c01 * c01) * inv
        else:
            b00 = b11 = b22 = 3.0 / trace if trace > 0.0 else 0.0
            b01 = b02 = b12 = 0.0
            l00 = l01 = l02 = l10 = l11 = l12 = l20 = l21 = l22 = 0.0  # no gradient measured (see the constant)
        correction[i, 0] = b00
        correction[i, 1] = b11
        correction[i, 2] = b22
        correction[i, 3] = b01
        correction[i, 4] = b02
        correction[i, 5] = b12
        # L = L~ B (B symmetric)
        grad_v[i, 0] = l00 * b00 + l01 * b01 + l02 * b02
        grad_v[i, 1] = l00 * b01 + l01 * b11 + l02 * b12
        grad_v[i, 2] = l00 * b02 + l01 * b12 + l02 * b22
        grad_v[i, 3] = l10 * b00 + l11 * b01 + l12 * b02
        grad_v[i, 4] = l10 * b01 + l11 * b11 + l12 * b12
        grad_v[i, 5] = l10 * b02 + l11 * b12 + l12 * b22
        grad_v[i, 6] = l20 * b00 + l21 * b01 + l22 * b02
        grad_v[i, 7] = l20 * b01 + l21 * b11 + l22 * b12
        grad_v[i, 8] = l20 * b02 + l21 * b12 + l22 * b22


@njit(parallel=True, cache=True)
def update_stress(stress, grad_v, dt, modulus, relax_rate, yield_stress):
    """One step of Saramito's law for the extra stresses ``stress`` (n, 6: xx, yy, zz, xy, xz, yz), in place.

    With S = L τ + τ Lᵀ + 2 G D_dev at the step's start: without a yield stress (the Oldroyd-B element) the
    exponential integrator τ = e^{-k dt} τ + (1 - e^{-k dt}) S / k, exact for a constant S, so that the element
    keeps its viscosity G λ whatever dt / λ (an explicit predictor followed by the decay would keep only
    x / (e^x - 1) of it, x = dt / λ: 58 % at x = 1).  With a yield stress: the predictor τ* = τ + dt S, then the
    relaxation term solved exactly over the step, τ = s τ* with s = s_y + (1 - s_y) exp(-dt k),
    s_y = τ_y / |τ*_d| while |τ*_d| > τ_y (s = 1 below yield), k = G / η_p (``relax_rate``; math.inf: the
    radial return s = s_y); its viscous part above yield is resolved for dt << λ.

    Parameters
    ----------
    stress : (n, 6) the extra stress τ of each particle, updated in place
    grad_v : (n, 9) velocity gradients L row by row (from :func:`velocity_gradients`)
    dt : step; modulus, relax_rate, yield_stress : (n,) G, G / η_p and τ_y of each particle
    """
    for i in prange(stress.shape[0]):
        g = modulus[i]
        if g == 0.0:
            continue
        t00, t11, t22, t01, t02, t12 = (stress[i, 0], stress[i, 1], stress[i, 2], stress[i, 3], stress[i, 4],
                                        stress[i, 5])
        l00, l01, l02 = grad_v[i, 0], grad_v[i, 1], grad_v[i, 2]
        l10, l11, l12 = grad_v[i, 3], grad_v[i, 4], grad_v[i, 5]
        l20, l21, l22 = grad_v[i, 6], grad_v[i, 7], grad_v[i, 8]
        # (L τ)_ab; L τ + τ Lᵀ = (L τ) + (L τ)ᵀ
        a00 = l00 * t00 + l01 * t01 + l02 * t02
        a11 = l10 * t01 + l11 * t11 + l12 * t12
        a22 = l20 * t02 + l21 * t12 + l22 * t22
        a01 = l00 * t01 + l01 * t11 + l02 * t12
        a10 = l10 * t00 + l11 * t01 + l12 * t02
        a02 = l00 * t02 + l01 * t12 + l02 * t22
        a20 = l20 * t00 + l21 * t01 + l22 * t02
        a12 = l10 * t02 + l11 * t12 + l12 * t22
        a21 = l20 * t01 + l21 * t11 + l22 * t12
        div = (l00 + l11 + l22) / 3.0
        k = relax_rate[i]
        ty = yield_stress[i]
        # the rates S of the six components, and the weights of the step: τ <- keep τ + span S
        s00 = 2.0 * a00 + 2.0 * g * (l00 - div)
        s11 = 2.0 * a11 + 2.0 * g * (l11 - div)
        s22 = 2.0 * a22 + 2.0 * g * (l22 - div)
        s01 = a01 + a10 + g * (l01 + l10)
        s02 = a02 + a20 + g * (l02 + l20)
        s12 = a12 + a21 + g * (l12 + l21)
        keep = 1.0
        span = dt
        if ty == 0.0 and k > 0.0:  # Oldroyd-B: the exponential integrator (k = inf: no stress is kept)
            keep = math.exp(-k * dt)
            span = -math.expm1(-k * dt) / k if not math.isinf(k) else 0.0
        t00 = keep * t00 + span * s00
        t11 = keep * t11 + span * s11
        t22 = keep * t22 + span * s22
        t01 = keep * t01 + span * s01
        t02 = keep * t02 + span * s02
        t12 = keep * t12 + span * s12
        if ty == 0.0:
            stress[i, 0] = t00
            stress[i, 1] = t11
            stress[i, 2] = t22
            stress[i, 3] = t01
            stress[i, 4] = t02
            stress[i, 5] = t12
            continue
        mean = (t00 + t11 + t22) / 3.0
        e00, e11, e22 = t00 - mean, t11 - mean, t22 - mean
        norm = math.sqrt(0.5 * (e00 * e00 + e11 * e11 + e22 * e22) + t01 * t01 + t02 * t02 + t12 * t12)
        s = 1.0
        if norm > ty:
            s_y = ty / norm
            s = s_y if math.isinf(k) else s_y + (1.0 - s_y) * math.exp(-dt * k)
        stress[i, 0] = s * t00
        stress[i, 1] = s * t11
        stress[i, 2] = s * t22
        stress[i, 3] = s * t01
        stress[i, 4] = s * t02
        stress[i, 5] = s * t12


@njit(parallel=True, cache=True, fastmath=PAIR_FASTMATH)
def stress_forces(x, volume, stress, correction, start, near, weight, count, force):
    """Forces of the extra stresses, F_i = Σ_j V_i V_j (τ_i B_i + τ_j B_j) ∇_i W_ij (gather, no atomics).

    Parameters
    ----------
    x : (n, 3) positions; volume : (n,) particle volumes
    stress : (n, 6) extra stresses; correction : (n, 6) the B_i of :func:`velocity_gradients` (same order)
    start, near, weight, count : the pairs within the support and their V_j W'(r)/r (:func:`near_pairs`)
    force : (n, 3) output
    """
    n = x.shape[0]
    for i in prange(n):
        # M_i = τ_i B_i (not symmetric), row by row
        s00, s11, s22, s01, s02, s12 = stress[i, 0], stress[i, 1], stress[i, 2], stress[i, 3], stress[i, 4], \
            stress[i, 5]
        b00, b11, b22, b01, b02, b12 = correction[i, 0], correction[i, 1], correction[i, 2], correction[i, 3], \
            correction[i, 4], correction[i, 5]
        m00 = s00 * b00 + s01 * b01 + s02 * b02
        m01 = s00 * b01 + s01 * b11 + s02 * b12
        m02 = s00 * b02 + s01 * b12 + s02 * b22
        m10 = s01 * b00 + s11 * b01 + s12 * b02
        m11 = s01 * b01 + s11 * b11 + s12 * b12
        m12 = s01 * b02 + s11 * b12 + s12 * b22
        m20 = s02 * b00 + s12 * b01 + s22 * b02
        m21 = s02 * b01 + s12 * b11 + s22 * b12
        m22 = s02 * b02 + s12 * b12 + s22 * b22
        vi = volume[i]
        f0 = f1 = f2 = 0.0
        for k in range(start[i], start[i] + count[i]):
            j = near[k]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            w = vi * weight[k]
            t00, t11, t22, t01, t02, t12 = stress[j, 0], stress[j, 1], stress[j, 2], stress[j, 3], stress[j, 4], \
                stress[j, 5]
            c00, c11, c22, c01, c02, c12 = correction[j, 0], correction[j, 1], correction[j, 2], correction[j, 3], \
                correction[j, 4], correction[j, 5]
            # (τ_j B_j) r_ij = τ_j (B_j r_ij)
            q0 = c00 * d0 + c01 * d1 + c02 * d2
            q1 = c01 * d0 + c11 * d1 + c12 * d2
            q2 = c02 * d0 + c12 * d1 + c22 * d2
            f0 += w * (m00 * d0 + m01 * d1 + m02 * d2 + t00 * q0 + t01 * q1 + t02 * q2)
            f1 += w * (m10 * d0 + m11 * d1 + m12 * d2 + t01 * q0 + t11 * q1 + t12 * q2)
            f2 += w * (m20 * d0 + m21 * d1 + m22 * d2 + t02 * q0 + t12 * q1 + t22 * q2)
        force[i, 0] = f0
        force[i, 1] = f1
        force[i, 2] = f2


def deviatoric_norm(stress):
    """|τ_d| = sqrt(τ_d : τ_d / 2) of (n, 6) stresses (the shear stress of a simple shear)."""
    mean = stress[:, :3].sum(axis=1) / 3.0
    dev = stress[:, :3] - mean[:, None]
    return (0.5 * (dev**2).sum(axis=1) + (stress[:, 3:] ** 2).sum(axis=1)) ** 0.5


__all__ = ["SINGULAR_CORRECTION", "WENDLAND_NORM", "PAIR_FASTMATH", "deviatoric_norm", "near_pairs", "stress_forces",
           "update_stress", "velocity_gradients"]
