"""Elastic-plastic MLS solid (paper §2.1, eq. 1-6 and algorithm 2 lines 24-30; Müller et al. 2004), corrected.

For particle i with rest neighbours j (fixed at rest), rest offsets x_ij = x0_j - x0_i and weights
w_ij = W_poly6(|x_ij|, h_i):

    A_i  = sum_j x_ij x_ij^T w_ij                      (moment matrix)
    d_ij = A_i^-1 x_ij w_ij                             (constant: the reference shape is fixed)
    F_i  = I + sum_j (u_j - u_i) d_ij^T                 (MLS deformation gradient, "J" in the paper; exact
                                                         for affine displacement fields)
    E    = 1/2 (F^T F - I)                              (Green-Saint-Venant strain; errata 3 fixes eq. 1)
    E_e  = E - E_p                                      (elastic strain)
    S    = lambda tr(E_e) I + 2 mu E_e                  (Hooke, Lamé constants of errata 5)
    P    = F S + k_v (det F - 1) cof F                  (first Piola stress plus the volume term of eq. 4-5,
                                                         d det F / d F = cof F; no extra lambda)
    f_j  = -v_i P d_ij,   f_i = -sum_j f_j              (errata 3-4: the exact gradient of
                                                         U_i = v_i [Psi(E_e) + k_v/2 (det F - 1)^2])

Plastic flow (errata 6, algorithm 2): the deviatoric elastic strain dev(E_e) is compared with the elastic
limit gamma1; above it, E_p += alpha (|dev| - gamma1)/|dev| dev, then E_p is scaled back to norm gamma2 if
larger (alpha = 1 is the full return of algorithm 2 line 28; alpha < 1 a creep).

The forces are the exact negative gradient of a discrete energy, so they sum to zero (momentum conserved)
and vanish under rigid motions.

Hourglass (non-affine) control (material key ``hourglass`` = beta; Ganzenmüller 2015, "An hourglass control
algorithm for Lagrangian Smooth Particle Hydrodynamics", CMAME 286, 87-106).  F_i is the weighted least-squares
affine fit of the current pair vectors x'_ij = x_j - x_i to the rest ones, so motions that are not locally affine
(the zero-energy "hourglass" modes, and the near-isochoric motion of the surface layer that its one-sided fit
cannot represent: validation/breathing) cost nothing in U_i above.  The elastic part of the fit's residual along
each current pair direction is penalised:

    s_ij = (x'_ij - F_i x_ij) . x'_ij / |x'_ij|          (non-affine stretch of pair ij)
    e_ij = s_ij / |x_ij|                                 (relative to the rest length: a strain)
    U_hg = sum_i beta M_i v_i sum_j w_ij |x_ij|^2 (e_ij - q_ij)^2 / (2 sum_j w_ij |x_ij|^2),
    M_i = lambda_i + k_v,i + 2 mu_i

(M the P-wave modulus of the linearised law, so beta is dimensionless; w_ij the poly6 weights of the fit).  q_ij is
the pair's plastic residual, the non-affine counterpart of E_p: zero at rest and updated once per step, before the
forces, in a step where its owner particle i yields (its return mapping acts), by the particles' plastic law (creep
fraction alpha, plastic limit gamma2) applied to the scalar e_ij - q_ij, whose conjugate stress is
beta M_i (e_ij - q_ij).  The gate makes a plastic material below yield the elastic one, bit for bit (the pair
criterion alone yielded 15 x below gamma1 for the default material: validation/breathing/results.md).
It yields where that stress reaches the particles'
deviatoric yield stress 2 mu_i gamma1_i, i.e. past the pair elastic limit gamma_hg,i = 2 mu_i gamma1_i /
(beta M_i) (beta, a numerical stiffness, then leaves the yield stress the material's):

    if |e_ij - q_ij| > gamma_hg,i:  q_ij += alpha (|e_ij - q_ij| - gamma_hg,i) sign(e_ij - q_ij),  then |q_ij| <= gamma2

and never where plastic flow is off (gamma2 = 0: q_ij stays 0 and U_hg penalises the whole residual).  With the
particles' strain limit gamma1 itself as gamma_hg the pair's yield stress would be beta M / (2 mu) times the
material's (12 for fig. 8a's material, nu = 0.45), and that fusion stayed medium (validation/breathing/results.md):
gamma_hg is a modelling choice made on that example, not derived.
Without q_ij the control would resist the non-affine part of plastic flow elastically, however plastic the solid.
The forces are the exact negative gradient of U_hg at fixed q_ij, with sigma_ij = s_ij - q_ij |x_ij| (the
elastic stretch), r_ij = x'_ij - F_i x_ij, L = |x'_ij|, c_ij = beta M_i v_i w_ij / sum_k w_ik |x_ik|^2 and
d s_ij / d F_i = -x'_ij x_ij^T / L:

    f_j = -g_ij,  f_i = +g_ij,  g_ij = c_ij sigma_ij (x'_ij (1 - s_ij / L) / L + r_ij / L)    (F_i held fixed)
    v_i P_i += -sum_j c_ij sigma_ij x'_ij x_ij^T / L                                        (through F_i)

the second gathered with the stress by :func:`mls_forces`.  Ganzenmüller keeps only the pair force along x'_ij with
F_i held fixed; that is not the gradient of any energy (its linearised stiffness is not symmetric) and measured
worse here: breathing +10.3 % / +2.2 % at 400 / 1,600 particles against +2.7 / +2.4 % with the exact gradient
(validation/breathing/results.md).  The exact gradient keeps the energy bounded under the symplectic integrator, and
momentum and angular momentum (U_hg is translation invariant and objective: s_ij is unchanged by a rotation of the
current configuration); s_ij = 0 for every affine motion (F_i is then exact), so affine and rigid motions feel no
hourglass force while q = 0.  :func:`stored_energy` includes U_hg (at the current q).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..errors import InputError, SimulationUnstable
from ..geometry import rest_neighbourhoods
from ..jit import parallel_kernel
from ..kernels import poly6
from .algebra import symmetric_cofactors, symmetric_eigen_extremes
from .base import Term, step_cause
from .plasticity import deviator, plastic_return

#: stress laws of the solid (``law`` of a material): the paper's, and neo-Hookean in ln J (the default)
ST_VENANT_KIRCHHOFF = 0
NEO_HOOKEAN = 1
LAWS = {"st_venant_kirchhoff": ST_VENANT_KIRCHHOFF, "neo_hookean": NEO_HOOKEAN}
#: Courant number of the solid's elastic wave on the rest spacing (measured stability limit over it: see
#: validation/breathing; the step is refused above this, "auto" takes DT_SAFETY of the smallest limit)
SOLID_COURANT = 0.5
#: the hourglass control raises the solid's highest linearised frequency: omega_max^2 grows by about this factor x
#: beta (validation/breathing/highest_frequency.py, free spheres of the default material, beta = 2: x 1.25 at 400
#: particles, x 1.22 at 1,600); the wave speed of the step limit carries sqrt(1 + HOURGLASS_WAVE beta).  A fit, not a
#: bound: at nu = 0 / 0.35 and beta = 2 the growth is x 1.31 / 1.27, at beta = 4 up to x 1.84 (referee check), and the
#: step stayed stable with a wide margin (omega_max x stable_dt <= 1.013 for nu 0-0.45, beta 0-4, 400-3,200
#: particles; leapfrog's limit is 2)
HOURGLASS_WAVE = 0.125


def lame(youngs_modulus: float, poisson_ratio: float) -> tuple[float, float]:
    """Lamé constants (errata 5): lambda = E nu / ((1+nu)(1-2nu)), mu = E / (2(1+nu))."""
    e, nu = float(youngs_modulus), float(poisson_ratio)
    return e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), e / (2.0 * (1.0 + nu))


@parallel_kernel
def _mls_weights(x0, h, start, index, d, wsum, min_rcond):
    """d_ij = A_i^-1 x_ij w_ij for every rest pair; returns the indices of ill-conditioned moment matrices.

    The moment matrix A_i = sum_j w_ij x_ij x_ij^T is symmetric: its six entries are accumulated as scalars and
    inverted by cofactors (no per-particle allocation or LAPACK call).
    """
    n = x0.shape[0]
    bad = np.zeros(n, np.bool_)
    for i in prange(n):
        hi = h[i]
        a00 = a01 = a02 = a11 = a12 = a22 = 0.0
        ws = 0.0
        for p in range(start[i], start[i + 1]):
            j = index[p]
            r0 = x0[j, 0] - x0[i, 0]
            r1 = x0[j, 1] - x0[i, 1]
            r2 = x0[j, 2] - x0[i, 2]
            w = poly6(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2), hi)
            ws += w
            a00 += r0 * r0 * w
            a01 += r0 * r1 * w
            a02 += r0 * r2 * w
            a11 += r1 * r1 * w
            a12 += r1 * r2 * w
            a22 += r2 * r2 * w
        wsum[i] = ws
        smallest, largest = symmetric_eigen_extremes(a00, a01, a02, a11, a12, a22)
        if largest <= 0.0 or smallest < min_rcond * largest:
            bad[i] = True
            continue
        c00, c01, c02, c11, c12, c22, det = symmetric_cofactors(a00, a01, a02, a11, a12, a22)
        inv_det = 1.0 / det
        i00, i01, i02 = c00 * inv_det, c01 * inv_det, c02 * inv_det
        i11, i12, i22 = c11 * inv_det, c12 * inv_det, c22 * inv_det
        for p in range(start[i], start[i + 1]):
            j = index[p]
            r0 = x0[j, 0] - x0[i, 0]
            r1 = x0[j, 1] - x0[i, 1]
            r2 = x0[j, 2] - x0[i, 2]
            w = poly6(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2), hi)
            d[p, 0] = (i00 * r0 + i01 * r1 + i02 * r2) * w
            d[p, 1] = (i01 * r0 + i11 * r1 + i12 * r2) * w
            d[p, 2] = (i02 * r0 + i12 * r1 + i22 * r2) * w
    return np.nonzero(bad)[0]


def mls_weights(x0: np.ndarray, h: np.ndarray, start: np.ndarray, index: np.ndarray, min_rcond: float = 1e-4):
    """MLS gradient weights d_ij (M, 3) and kernel weight sums; raises if a moment matrix is singular.

    Returns
    -------
    d : (M, 3) ndarray, bad : indices of particles whose moment matrix has eigenvalue ratio < ``min_rcond``
    """
    d = np.zeros((len(index), 3))
    wsum = np.zeros(len(x0))
    bad = _mls_weights(np.ascontiguousarray(x0, np.float64), np.ascontiguousarray(h, np.float64),
                       start, index, d, wsum, float(min_rcond))
    return d, bad


@njit(cache=True)
def _reverse(start, index, n):
    rev_start = np.zeros(n + 1, np.int64)
    for p in range(index.shape[0]):
        rev_start[index[p] + 1] += 1
    for k in range(n):
        rev_start[k + 1] += rev_start[k]
    fill = rev_start[:-1].copy()
    rev_pair = np.empty(index.shape[0], np.int64)
    rev_owner = np.empty(index.shape[0], np.int64)
    for i in range(n):  # counting sort by neighbour, stable: each reverse row in increasing pair slot
        for p in range(start[i], start[i + 1]):
            k = index[p]
            q = fill[k]
            rev_pair[q] = p
            rev_owner[q] = i
            fill[k] = q + 1
    return rev_start, rev_pair, rev_owner


def reverse_neighbourhoods(start: np.ndarray, index: np.ndarray, n: int):
    """For each particle k, the pair slots p (and their owners i) in which k appears as a neighbour.

    Returns CSR ``(rev_start, rev_pair, rev_owner)`` so the force on k can be gathered without atomics; each
    reverse row is in increasing pair slot (a stable counting sort, O(pairs)).
    """
    return _reverse(np.ascontiguousarray(start, np.int64), np.ascontiguousarray(index, np.int64), int(n))


@njit(cache=True, fastmath={"contract"})
def _hourglass_pair(e0, e1, e2, c0, c1, c2, rest, inv_rest, c, plastic, qp, flow, limit, cap, alpha):
    """One rest pair of the hourglass control (module docstring): residual r = (e0, e1, e2), current pair vector
    x' = (c0, c1, c2), rest length ``rest`` = |x_ij| and its reciprocal, stiffness c = c_ij, plastic residual qp
    (updated first if ``flow``, by the scalar return of the particles' law: past ``limit``, capped at ``cap``).

    Returns (dU/dx' (3 values), c sigma / L (the factor of dU/dF = -(c sigma / L) x' x^T), energy, qp).  One
    division, and one square root where plastic: the per-pair arithmetic, not the gathers, bounds this pass.
    """
    length2 = c0 * c0 + c1 * c1 + c2 * c2
    if length2 <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, qp
    inv_l2 = 1.0 / length2
    t = (e0 * c0 + e1 * c1 + e2 * c2) * inv_l2  # s_ij / L
    if plastic and (flow or qp != 0.0):
        # elastic part of the stretch, sigma = s - q |x_ij| (q the relative plastic residual); the plastic law
        # acts on the relative stretch e = s / |x_ij|, a strain like the particle's (a pair that neither flows
        # nor has flowed, q = 0, skips the root: sigma = s)
        length = math.sqrt(length2)
        if flow:
            el = t * length * inv_rest - qp
            mag = abs(el)
            if mag > limit:
                qp += math.copysign(alpha * (mag - limit), el)
                if abs(qp) > cap:
                    qp = math.copysign(cap, qp)
        ts = t - qp * rest * length * inv_l2  # sigma / L
    else:
        ts = t
    cs = c * ts
    # dU/dx' = c sigma ds/dx' = c sigma (x' (1 - s/L)/L + r/L) = a x' + cs r
    a = cs * (1.0 - t)
    return a * c0 + cs * e0, a * c1 + cs * e1, a * c2 + cs * e2, cs, 0.5 * cs * ts * length2, qp


_NO_ROWS = np.zeros((0, 3))


def _solid_pass(x, x0, start, index, d, vol, lam, mu, kv, gamma1, gamma2, alpha, plastic, pv, det_f, stress_norm,
                plastic_norm, law, grad_u, yielded, coef, rest_len, inv_rest, residual, limit, cap, rev_pos, grad_rev,
                energy, force, with_gradient, with_stress, with_hourglass):
    """The solid's passes over the owners, by stage: the displacement gradient G_i = F_i - I = sum_j (u_j - u_i)
    d_ij^T into ``grad_u`` (``with_gradient``), the stress at the G in ``grad_u`` (``with_stress``: the rest of
    :func:`mls_stress`) and the hourglass pairs at it (``with_hourglass``: :func:`hourglass_pairs`); the arrays of a
    stage that is off may be empty.  One function for the three, built twice (:data:`_contracted_pass`,
    :data:`_exact_pass`), with the code written out: Numba does not inline helpers that take arrays (measured 1.5 x
    slower per pair), and the owner's own rows are read once, before the pair loops (their stores could alias them).
    """
    n = x.shape[0]
    for i in prange(n):
        if with_gradient:
            ui0 = x[i, 0] - x0[i, 0]
            ui1 = x[i, 1] - x0[i, 1]
            ui2 = x[i, 2] - x0[i, 2]
            g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
            for p in range(start[i], start[i + 1]):
                j = index[p]
                u0 = x[j, 0] - x0[j, 0] - ui0
                u1 = x[j, 1] - x0[j, 1] - ui1
                u2 = x[j, 2] - x0[j, 2] - ui2
                d0, d1, d2 = d[p, 0], d[p, 1], d[p, 2]
                g00 += u0 * d0
                g01 += u0 * d1
                g02 += u0 * d2
                g10 += u1 * d0
                g11 += u1 * d1
                g12 += u1 * d2
                g20 += u2 * d0
                g21 += u2 * d1
                g22 += u2 * d2
            gu = grad_u[i]
            gu[0] = g00
            gu[1] = g01
            gu[2] = g02
            gu[3] = g10
            gu[4] = g11
            gu[5] = g12
            gu[6] = g20
            gu[7] = g21
            gu[8] = g22
        else:
            gu = grad_u[i]
            g00, g01, g02, g10, g11, g12, g20, g21, g22 = gu[0], gu[1], gu[2], gu[3], gu[4], gu[5], gu[6], gu[7], gu[8]
        if with_stress:
            f00, f01, f02 = 1.0 + g00, g01, g02
            f10, f11, f12 = g10, 1.0 + g11, g12
            f20, f21, f22 = g20, g21, 1.0 + g22
            # Green-Saint-Venant strain E = 1/2 (F^T F - I)  (errata 3)
            e00 = 0.5 * (f00 * f00 + f10 * f10 + f20 * f20 - 1.0)
            e11 = 0.5 * (f01 * f01 + f11 * f11 + f21 * f21 - 1.0)
            e22 = 0.5 * (f02 * f02 + f12 * f12 + f22 * f22 - 1.0)
            e01 = 0.5 * (f00 * f01 + f10 * f11 + f20 * f21)
            e02 = 0.5 * (f00 * f02 + f10 * f12 + f20 * f22)
            e12 = 0.5 * (f01 * f02 + f11 * f12 + f21 * f22)
            pl = plastic[i]
            # elastic strain, then plastic flow on its deviatoric part (algorithm 2 lines 24-30; errata 6)
            a00 = e00 - pl[0]
            a11 = e11 - pl[4]
            a22 = e22 - pl[8]
            a01 = e01 - pl[1]
            a02 = e02 - pl[2]
            a12 = e12 - pl[5]
            yielded[i] = 0
            if gamma2[i] > 0.0:
                v00, v11, v22, dn = deviator(a00, a11, a22, a01, a02, a12)
                if dn > gamma1[i]:
                    yielded[i] = 1
                    q00, q11, q22, q01, q02, q12 = plastic_return(pl[0], pl[4], pl[8], pl[1], pl[2], pl[5], v00, v11,
                                                                  v22, a01, a02, a12, dn, gamma1[i], gamma2[i],
                                                                  alpha[i])
                    pl[0] = q00
                    pl[4] = q11
                    pl[8] = q22
                    pl[1] = q01
                    pl[3] = q01
                    pl[2] = q02
                    pl[6] = q02
                    pl[5] = q12
                    pl[7] = q12
                    a00 = e00 - q00
                    a11 = e11 - q11
                    a22 = e22 - q22
                    a01 = e01 - q01
                    a02 = e02 - q02
                    a12 = e12 - q12
            plastic_norm[i] = math.sqrt(pl[0] ** 2 + pl[4] ** 2 + pl[8] ** 2 + 2.0 * (pl[1] ** 2 + pl[2] ** 2
                                                                                      + pl[5] ** 2))
            # cofactor matrix of F and det F (volume term, eq. 4-5)
            c00 = f11 * f22 - f12 * f21
            c01 = f12 * f20 - f10 * f22
            c02 = f10 * f21 - f11 * f20
            c10 = f02 * f21 - f01 * f22
            c11 = f00 * f22 - f02 * f20
            c12 = f01 * f20 - f00 * f21
            c20 = f01 * f12 - f02 * f11
            c21 = f02 * f10 - f00 * f12
            c22 = f00 * f11 - f01 * f10
            jac = f00 * c00 + f01 * c01 + f02 * c02
            det_f[i] = jac
            la = lam[i]
            m2 = 2.0 * mu[i]
            if law[i] == NEO_HOOKEAN and jac > 0.0:
                # P = mu F C_p^-1 + ((lambda + k_v) ln J - mu) F^-T, the gradient of the neo-Hookean energy
                # mu/2 (tr(C C_p^-1) - 3) - mu ln J + (lambda + k_v)/2 (ln J)^2 about the plastic metric C_p
                # (stress free at C = C_p); the ln J terms diverge as J -> 0 (a barrier against collapse, which
                # (J - 1)^2 lacks).  C_p^-1 = (I - E_p)(I + E_p)^-1 (the (1,1) Pade form of exp(-2 E_p)), scaled to
                # det C_p = 1 (plastic flow keeps the volume): symmetric positive definite for any plastic strain with
                # eigenvalues in (-1, 1) (|E_p| <= 0.9 is), and I - 2 E_p + O(E_p^2) like the paper's additive split.
                if plastic_norm[i] == 0.0:  # C_p = I (no plastic strain yet): the same values, without the root
                    q00 = q11 = q22 = 1.0
                    q01 = q02 = q12 = 0.0
                else:
                    b00 = 1.0 + pl[0]
                    b11 = 1.0 + pl[4]
                    b22 = 1.0 + pl[8]
                    b01 = pl[1]
                    b02 = pl[2]
                    b12 = pl[5]
                    i00 = b11 * b22 - b12 * b12
                    i01 = b02 * b12 - b01 * b22
                    i02 = b01 * b12 - b02 * b11
                    i11 = b00 * b22 - b02 * b02
                    i12 = b01 * b02 - b00 * b12
                    i22 = b00 * b11 - b01 * b01
                    det_b = b00 * i00 + b01 * i01 + b02 * i02
                    n00 = 1.0 - pl[0]
                    n11 = 1.0 - pl[4]
                    n22 = 1.0 - pl[8]
                    n01 = -pl[1]
                    n02 = -pl[2]
                    n12 = -pl[5]
                    det_n = (n00 * (n11 * n22 - n12 * n12) - n01 * (n01 * n22 - n12 * n02)
                             + n02 * (n01 * n12 - n11 * n02))
                    inv = (det_b / det_n) ** (1.0 / 3.0) / det_b
                    q00 = (n00 * i00 + n01 * i01 + n02 * i02) * inv
                    q01 = (n00 * i01 + n01 * i11 + n02 * i12) * inv
                    q02 = (n00 * i02 + n01 * i12 + n02 * i22) * inv
                    q11 = (n01 * i01 + n11 * i11 + n12 * i12) * inv
                    q12 = (n01 * i02 + n11 * i12 + n12 * i22) * inv
                    q22 = (n02 * i02 + n12 * i12 + n22 * i22) * inv
                mu_i = mu[i]
                kvol = ((la + kv[i]) * math.log(jac) - mu_i) / jac  # times cof F = J F^-T
                p00 = mu_i * (f00 * q00 + f01 * q01 + f02 * q02) + kvol * c00
                p01 = mu_i * (f00 * q01 + f01 * q11 + f02 * q12) + kvol * c01
                p02 = mu_i * (f00 * q02 + f01 * q12 + f02 * q22) + kvol * c02
                p10 = mu_i * (f10 * q00 + f11 * q01 + f12 * q02) + kvol * c10
                p11 = mu_i * (f10 * q01 + f11 * q11 + f12 * q12) + kvol * c11
                p12 = mu_i * (f10 * q02 + f11 * q12 + f12 * q22) + kvol * c12
                p20 = mu_i * (f20 * q00 + f21 * q01 + f22 * q02) + kvol * c20
                p21 = mu_i * (f20 * q01 + f21 * q11 + f22 * q12) + kvol * c21
                p22 = mu_i * (f20 * q02 + f21 * q12 + f22 * q22) + kvol * c22
            else:
                # second Piola-Kirchhoff stress S = lambda tr(E_e) I + 2 mu E_e, P = F S + k_v (J - 1) cof F
                tr = a00 + a11 + a22
                s00 = la * tr + m2 * a00
                s11 = la * tr + m2 * a11
                s22 = la * tr + m2 * a22
                s01 = m2 * a01
                s02 = m2 * a02
                s12 = m2 * a12
                kvol = kv[i] * (jac - 1.0)
                p00 = f00 * s00 + f01 * s01 + f02 * s02 + kvol * c00
                p01 = f00 * s01 + f01 * s11 + f02 * s12 + kvol * c01
                p02 = f00 * s02 + f01 * s12 + f02 * s22 + kvol * c02
                p10 = f10 * s00 + f11 * s01 + f12 * s02 + kvol * c10
                p11 = f10 * s01 + f11 * s11 + f12 * s12 + kvol * c11
                p12 = f10 * s02 + f11 * s12 + f12 * s22 + kvol * c12
                p20 = f20 * s00 + f21 * s01 + f22 * s02 + kvol * c20
                p21 = f20 * s01 + f21 * s11 + f22 * s12 + kvol * c21
                p22 = f20 * s02 + f21 * s12 + f22 * s22 + kvol * c22
            vi = vol[i]
            out = pv[i]
            out[0] = vi * p00
            out[1] = vi * p01
            out[2] = vi * p02
            out[3] = vi * p10
            out[4] = vi * p11
            out[5] = vi * p12
            out[6] = vi * p20
            out[7] = vi * p21
            out[8] = vi * p22
            # Cauchy stress sigma = P F^T / J, Frobenius norm
            inv_j = 1.0 / jac if jac != 0.0 else 0.0
            acc = 0.0
            for r in range(3):
                pr0 = p00 if r == 0 else (p10 if r == 1 else p20)
                pr1 = p01 if r == 0 else (p11 if r == 1 else p21)
                pr2 = p02 if r == 0 else (p12 if r == 1 else p22)
                t0 = pr0 * f00 + pr1 * f01 + pr2 * f02
                t1 = pr0 * f10 + pr1 * f11 + pr2 * f12
                t2 = pr0 * f20 + pr1 * f21 + pr2 * f22
                acc += t0 * t0 + t1 * t1 + t2 * t2
            stress_norm[i] = math.sqrt(acc) * abs(inv_j)
        if with_hourglass:
            # the owner's coordinates in locals: the pair loop's stores could alias the arrays, and loads of x[i]
            # and x0[i] inside it would then be repeated per pair
            xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
            ri0, ri1, ri2 = x0[i, 0], x0[i, 1], x0[i, 2]
            ui0 = xi0 - ri0
            ui1 = xi1 - ri1
            ui2 = xi2 - ri2
            vi = vol[i]
            pairs_plastic = cap[i] > 0.0
            flows = pairs_plastic and yielded[i] != 0  # the pairs flow where their owner flows (module docstring)
            lim = limit[i]
            cp = cap[i]
            a_i = alpha[i]
            fo0 = fo1 = fo2 = 0.0
            en = 0.0
            q00 = q01 = q02 = q10 = q11 = q12 = q20 = q21 = q22 = 0.0  # dU_hg,i / dF_i
            for p in range(start[i], start[i + 1]):
                j = index[p]
                r0 = x0[j, 0] - ri0
                r1 = x0[j, 1] - ri1
                r2 = x0[j, 2] - ri2
                e0 = x[j, 0] - x0[j, 0] - ui0 - (g00 * r0 + g01 * r1 + g02 * r2)
                e1 = x[j, 1] - x0[j, 1] - ui1 - (g10 * r0 + g11 * r1 + g12 * r2)
                e2 = x[j, 2] - x0[j, 2] - ui2 - (g20 * r0 + g21 * r1 + g22 * r2)
                c0 = x[j, 0] - xi0
                c1 = x[j, 1] - xi1
                c2 = x[j, 2] - xi2
                gr0, gr1, gr2, cs, ep, qp = _hourglass_pair(e0, e1, e2, c0, c1, c2, rest_len[p], inv_rest[p],
                                                            coef[p] * vi, pairs_plastic, residual[p], flows, lim, cp,
                                                            a_i)
                if flows:
                    residual[p] = qp
                q = rev_pos[p]
                grad_rev[q, 0] = gr0
                grad_rev[q, 1] = gr1
                grad_rev[q, 2] = gr2
                fo0 += gr0
                fo1 += gr1
                fo2 += gr2
                w0 = cs * c0
                w1 = cs * c1
                w2 = cs * c2
                q00 -= w0 * r0
                q01 -= w0 * r1
                q02 -= w0 * r2
                q10 -= w1 * r0
                q11 -= w1 * r1
                q12 -= w1 * r2
                q20 -= w2 * r0
                q21 -= w2 * r1
                q22 -= w2 * r2
                en += ep
            out = pv[i]
            out[0] += q00
            out[1] += q01
            out[2] += q02
            out[3] += q10
            out[4] += q11
            out[5] += q12
            out[6] += q20
            out[7] += q21
            out[8] += q22
            force[i, 0] += fo0
            force[i, 1] += fo1
            force[i, 2] += fo2
            energy[i] = en


#: the builds of :func:`_solid_pass`: FMA contraction for the gradient's and the hourglass pairs' sums, not for the
#: stress (contracted, its serial and parallel builds differ in the last bits, and a run's bits must not depend on its
#: thread count)
_contracted_pass = parallel_kernel(fastmath={"contract"})(_solid_pass)
_exact_pass = parallel_kernel(name="_solid_pass_exact")(_solid_pass)


def mls_stress(x, x0, start, index, d, vol, lam, mu, kv, gamma1, gamma2, alpha, plastic, pv, det_f,
               stress_norm, plastic_norm, law, grad_u, yielded):
    """Per particle: F, plastic update (in place on ``plastic`` (N, 9)), and v_i P_i into ``pv`` (N, 9).

    ``law[i]`` picks the stress: :data:`ST_VENANT_KIRCHHOFF` (the paper's) or :data:`NEO_HOOKEAN`.
    Also writes det F, the Frobenius norm of the Cauchy stress P F^T / det F, |E_p| and the displacement
    gradient G = F - I (row-major) into ``grad_u`` (N, 9) for :func:`hourglass_pairs`, and ``yielded[i]`` (N,)
    1 where particle i flowed plastically in this call, else 0 (the hourglass control's pairs flow only there).
    """
    none = np.zeros(0)
    for kernel, gradient in ((_contracted_pass, True), (_exact_pass, False)):  # G, then the stress at that G
        kernel(x, x0, start, index, d, vol, lam, mu, kv, gamma1, gamma2, alpha, plastic, pv, det_f, stress_norm,
               plastic_norm, law, grad_u, yielded, none, none, none, none, none, none, np.zeros(0, index.dtype),
               _NO_ROWS, none, _NO_ROWS, gradient, not gradient, False)


def hourglass_pairs(x, x0, start, index, grad_u, coef, rest_len, inv_rest, vol, pv, residual, limit, cap, alpha,
                    yielded, rev_pos, grad_rev, energy, force):
    """The hourglass control's pass over the owners (module docstring), after :func:`mls_stress`.

    Per owner i (G_i = F_i - I in ``grad_u``, row-major): first the pairs' plastic residuals ``residual`` (q_ij,
    dimensionless) flow where the owner's plastic flow is on (``cap[i] > 0``) and the owner yielded in the stress
    pass (``yielded[i]``; zeros hold every q fixed, as the stored energy needs): past ``limit[i]``,
    q_ij += alpha_i (|e_ij - q_ij| - limit_i) sign(e_ij - q_ij), then |q_ij| <= cap_i (:func:`_hourglass_pair`).
    Then, at fixed F_i and q: adds dU_hg,i/dF_i to ``pv[i]`` (N, 9), the owner's pair forces sum_j dU/dx'_ij to
    ``force[i]``, writes energy[i] = sum_j c_ij |x_ij|^2 (e_ij - q_ij)^2 / 2, and stores each pair's dU/dx'_ij at its
    reverse slot ``grad_rev[rev_pos[p]]`` (:func:`hourglass_constants`): the force on the neighbour is minus it,
    subtracted by :func:`mls_forces` in the stress's gather, which reads it in sequence.  ``coef``: c_ij / v_i
    (:func:`hourglass_coefficients`); ``rest_len``, ``inv_rest``: |x_ij| and 1/|x_ij| (fixed).

    The residual is formed from displacements, r_ij = (u_j - u_i) - (F_i - I) x_ij, so that it is round-off small
    (not of the order of |x_ij| eps) for affine motion.
    """
    none = np.zeros(0)
    _contracted_pass(x, x0, start, index, _NO_ROWS, vol, none, none, none, none, none, alpha,
                     np.zeros((0, 9)), pv, none, none, none, np.zeros(0, np.int64), grad_u, yielded, coef, rest_len,
                     inv_rest, residual, limit, cap, rev_pos, grad_rev, energy, force, False, False, True)


@parallel_kernel
def _weight_sums(start, d, rev_pair):
    n = start.shape[0] - 1
    d_rev = np.empty((rev_pair.shape[0], 3))
    for q in prange(rev_pair.shape[0]):
        p = rev_pair[q]
        d_rev[q, 0] = d[p, 0]
        d_rev[q, 1] = d[p, 1]
        d_rev[q, 2] = d[p, 2]
    dsum = np.zeros((n, 3))
    for k in prange(n):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for p in range(start[k], start[k + 1]):
            s0 += d[p, 0]
            s1 += d[p, 1]
            s2 += d[p, 2]
        dsum[k, 0] = s0
        dsum[k, 1] = s1
        dsum[k, 2] = s2
    return dsum, d_rev


def force_weights(start: np.ndarray, d: np.ndarray, rev_pair: np.ndarray):
    """The constant parts of :func:`mls_forces`, computed once at set-up (d is fixed at rest).

    Returns ``dsum`` (N, 3), sum_j d_kj of each particle k (summed in row order), and ``d_rev`` (M, 3), the
    weights d_ik in reverse-pair order (``d[rev_pair]``), so the gather of :func:`mls_forces` reads them
    sequentially instead of at random.
    """
    d = np.ascontiguousarray(d, np.float64)
    return _weight_sums(start, d, rev_pair)


def mls_forces(dsum, rev_start, rev_owner, d_rev, pv, force, grad_rev=None):
    """Gather the elastic-plastic forces: f_k = v_k P_k sum_j d_kj - sum_{i: k in N(i)} v_i P_i d_ik (adds).

    ``dsum`` and ``d_rev`` are from :func:`force_weights`; ``rev_start``/``rev_owner`` from
    :func:`reverse_neighbourhoods`.  ``grad_rev`` (M, 3), in reverse-pair order: the hourglass pair gradients of
    :func:`mls_stress_hourglass`, subtracted in the same gather (f_k -= sum_{i: k in N(i)} dU/dx'_ik).
    """
    _mls_forces(dsum, rev_start, rev_owner, d_rev, pv, force, _NO_ROWS if grad_rev is None else grad_rev)


@parallel_kernel
def _mls_forces(dsum, rev_start, rev_owner, d_rev, pv, force, grad_rev):
    """:func:`mls_forces` (``grad_rev`` of zero rows: no hourglass forces)."""
    hg = grad_rev.shape[0] > 0
    n = force.shape[0]
    for k in prange(n):
        s0 = dsum[k, 0]
        s1 = dsum[k, 1]
        s2 = dsum[k, 2]
        f0 = pv[k, 0] * s0 + pv[k, 1] * s1 + pv[k, 2] * s2
        f1 = pv[k, 3] * s0 + pv[k, 4] * s1 + pv[k, 5] * s2
        f2 = pv[k, 6] * s0 + pv[k, 7] * s1 + pv[k, 8] * s2
        for q in range(rev_start[k], rev_start[k + 1]):
            o = rev_owner[q]
            d0 = d_rev[q, 0]
            d1 = d_rev[q, 1]
            d2 = d_rev[q, 2]
            f0 -= pv[o, 0] * d0 + pv[o, 1] * d1 + pv[o, 2] * d2
            f1 -= pv[o, 3] * d0 + pv[o, 4] * d1 + pv[o, 5] * d2
            f2 -= pv[o, 6] * d0 + pv[o, 7] * d1 + pv[o, 8] * d2
            if hg:
                f0 -= grad_rev[q, 0]
                f1 -= grad_rev[q, 1]
                f2 -= grad_rev[q, 2]
        force[k, 0] += f0
        force[k, 1] += f1
        force[k, 2] += f2


@parallel_kernel
def _hourglass_coefficients(x0, h, start, index, beta, modulus, coef):
    """coef[p] = beta_i M_i w_ij / sum_k w_ik |x_ik|^2 for every rest pair p = (i, j) (v_i is applied per step)."""
    n = x0.shape[0]
    for i in prange(n):
        hi = h[i]
        total = 0.0
        for p in range(start[i], start[i + 1]):
            j = index[p]
            r0 = x0[j, 0] - x0[i, 0]
            r1 = x0[j, 1] - x0[i, 1]
            r2 = x0[j, 2] - x0[i, 2]
            rr = r0 * r0 + r1 * r1 + r2 * r2
            w = poly6(math.sqrt(rr), hi)
            coef[p] = w
            total += w * rr
        scale = beta[i] * modulus[i] / total if total > 0.0 else 0.0
        for p in range(start[i], start[i + 1]):
            coef[p] *= scale


def hourglass_coefficients(x0: np.ndarray, h: np.ndarray, start: np.ndarray, index: np.ndarray, beta: np.ndarray,
                           modulus: np.ndarray) -> np.ndarray:
    """The constant part of the hourglass stiffness of every rest pair (module docstring), computed once at set-up.

    Parameters
    ----------
    x0, h : (N, 3), (N,) rest positions and support radii (the MLS weights w_ij = W_poly6(|x_ij|, h_i))
    start, index : CSR rest neighbourhoods
    beta, modulus : (N,) the material's ``hourglass`` coefficient and P-wave modulus lambda + k_v + 2 mu

    Returns
    -------
    coef : (M,) ndarray, beta_i M_i w_ij / sum_k w_ik |x_ik|^2 (the pair stiffness c_ij of the module docstring
    divided by the volume v_i)
    """
    coef = np.zeros(len(index))
    _hourglass_coefficients(np.ascontiguousarray(x0, np.float64), np.ascontiguousarray(h, np.float64), start,
                            index, np.ascontiguousarray(beta, np.float64), np.ascontiguousarray(modulus, np.float64),
                            coef)
    return coef


@parallel_kernel
def _hourglass_constants(x0, start, index, rev_pair):
    m = index.shape[0]
    rest = np.empty(m)
    inv_rest = np.zeros(m)
    for i in prange(start.shape[0] - 1):
        for p in range(start[i], start[i + 1]):
            j = index[p]
            d0 = x0[j, 0] - x0[i, 0]
            d1 = x0[j, 1] - x0[i, 1]
            d2 = x0[j, 2] - x0[i, 2]
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            rest[p] = r
            if r > 0.0:
                inv_rest[p] = 1.0 / r
    rev_pos = np.empty(m, np.int64)
    for q in prange(m):  # rev_pair is a permutation: each slot written once
        rev_pos[rev_pair[q]] = q
    return rest, inv_rest, rev_pos


def hourglass_constants(x0: np.ndarray, start: np.ndarray, index: np.ndarray, rev_pair: np.ndarray):
    """The fixed per-pair arrays of :func:`hourglass_pairs`: rest lengths |x_ij|, their reciprocals (0 for a zero
    length), and each pair slot's position in reverse-pair order (``rev_pos[rev_pair[q]] = q``).  One compiled
    pass (the NumPy expression of the same arithmetic took 4 s of the set-up at 1,000,000 particles)."""
    return _hourglass_constants(np.ascontiguousarray(x0, np.float64), start, index, rev_pair)


@parallel_kernel
def hourglass_forces(rev_start, grad_rev, force):
    """The neighbours' half of the hourglass pair forces alone (adds): f_k -= sum_{i: k in N(i)} dU/dx'_ik, from
    ``grad_rev`` of :func:`hourglass_pairs` (the step does this inside :func:`mls_forces` instead)."""
    n = force.shape[0]
    for k in prange(n):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for q in range(rev_start[k], rev_start[k + 1]):
            f0 -= grad_rev[q, 0]
            f1 -= grad_rev[q, 1]
            f2 -= grad_rev[q, 2]
        force[k, 0] += f0
        force[k, 1] += f1
        force[k, 2] += f2


def compact_index(a: np.ndarray) -> np.ndarray:
    """``a`` (non-negative indices) as uint32 when every value fits, else as it is: the step's gathers read these
    arrays every step, and half the bytes is half that memory traffic; unsigned, Numba also drops the check for a
    negative index (wraparound) at every access they make (the solid's forces 1.12 x faster than with int32 on 2
    threads, the same on 1: timed in one process at 20,000 particles)."""
    if a.size == 0 or int(a.max()) < np.iinfo(np.uint32).max:
        return np.ascontiguousarray(a, np.uint32)
    return a


class SolidTerm(Term):
    """The MLS elastic-plastic solid (paper §2.1) over fixed rest neighbourhoods, on the particles of every
    material with ``model = "solid"``; its parameters are the material's keys (``[materials.NAME]``)."""

    name = "solid"
    order = 10
    stable_dt_reason = ("elastic wave Courant limit 0.5 spacing / sqrt((lambda + 2 mu + k_v) (1 + 0.125 hourglass) "
                        "/ rho0)")

    @classmethod
    def setup(cls, scenario, state):
        fluid = np.zeros(state.n, np.bool_)
        fluid[state.particles_of_model("fluid")] = True
        fluid[state.particles_of_model("tissue")] = True  # not solid either: the tissue term moves them
        if fluid.all():
            return None
        return cls(scenario, state, fluid)

    def __init__(self, scenario, state, fluid):
        self.fluid = fluid
        self.lam = state.per_particle(scenario, lambda mat: lame(mat["youngs_modulus"], mat["poisson_ratio"])[0])
        self.mu = state.per_particle(scenario, lambda mat: lame(mat["youngs_modulus"], mat["poisson_ratio"])[1])
        self.kv = state.per_particle(scenario, lambda mat: mat["volume_constant"])
        self.gamma1 = state.per_particle(scenario, lambda mat: mat["elastic_limit"])
        self.gamma2 = state.per_particle(scenario, lambda mat: mat["plastic_limit"])
        self.creep_time = state.per_particle(scenario, lambda mat: mat["creep_time"])
        self.law = state.per_particle(scenario, lambda mat: LAWS[mat.get("law", "st_venant_kirchhoff")]).astype(
            np.int64)
        self.hg_beta = state.per_particle(scenario, lambda mat: mat["hourglass"])
        # P-wave modulus of the linearised law (the volume term adds k_v to lambda) and the wave speed, raised by
        # the hourglass control's stiffness (HOURGLASS_WAVE)
        self.wave_speed = np.sqrt((self.lam + 2.0 * self.mu + self.kv) * (1.0 + HOURGLASS_WAVE * self.hg_beta)
                                  / state.rho0)
        self._alpha_dt = None
        solid = np.flatnonzero(~fluid)
        n = state.n
        if len(solid) == n:
            self.nb_start, self.nb_index = rest_neighbourhoods(state.x0, state.h, state.spheroid)
        else:  # fluid particles have no fixed rest neighbourhoods (forces.fluid rebuilds theirs every step)
            start_s, index_s = rest_neighbourhoods(state.x0[solid], state.h[solid], state.spheroid[solid])
            counts = np.zeros(n, np.int64)
            counts[solid] = np.diff(start_s)
            self.nb_start = np.zeros(n + 1, np.int64)
            np.cumsum(counts, out=self.nb_start[1:])
            self.nb_index = solid[index_s].astype(np.int64)
        self.mls_d, bad = mls_weights(state.x0, state.h, self.nb_start, self.nb_index)
        bad = bad[~fluid[bad]]
        if len(bad):
            s = int(state.spheroid[bad[0]])
            raise InputError(f"spheroids.{s}.particles: {len(bad)} particles have degenerate MLS "
                             "neighbourhoods; use more particles (or less sampling jitter)")
        self.rev_start, self.rev_pair, self.rev_owner = reverse_neighbourhoods(self.nb_start, self.nb_index, n)
        self.mls_dsum, self.mls_d_rev = force_weights(self.nb_start, self.mls_d, self.rev_pair)
        # hourglass control (module docstring): beta = 0 on every particle leaves the solid as it was
        self.hg_beta[fluid] = 0.0
        self.hg_on = bool(np.any(self.hg_beta > 0.0))
        if self.hg_on:
            self.hg_coef = hourglass_coefficients(state.x0, state.h, self.nb_start, self.nb_index, self.hg_beta,
                                                  self.lam + self.kv + 2.0 * self.mu)
            self.hg_energy = np.zeros(n)
            # plastic residual q_ij of every rest pair (pair order), the non-affine counterpart of ``plastic``:
            # zero at rest, updated by the plastic law in add_forces
            self.hg_plastic = np.zeros(len(self.nb_index))
            # elastic limit of e_ij - q_ij: where the pair's stress beta M |e - q| reaches the particle's deviatoric
            # yield stress 2 mu gamma1 (module docstring), so that beta, a numerical stiffness, leaves the yield
            # stress the material's
            self.hg_cap = self.gamma2  # largest |q_ij|, the particles' plastic limit (0: no flow)
            modulus = self.hg_beta * (self.lam + self.kv + 2.0 * self.mu)
            self.hg_limit = np.divide(2.0 * self.mu * self.gamma1, modulus, out=self.gamma1.copy(),
                                      where=modulus > 0.0)
            # each pair's gradient goes to its reverse slot, where the gather of mls_forces reads it in sequence;
            # fixed rest lengths and their reciprocals save a root and a division per pair
            self.hg_rest, self.hg_inv_rest, self.hg_rev_pos = hourglass_constants(state.x0, self.nb_start,
                                                                                  self.nb_index, self.rev_pair)
            self.hg_grad_rev = np.zeros((len(self.nb_index), 3))
            self._hg_hold = np.zeros(n, np.uint8)  # "nobody yielded": the plastic residuals held
        self.plastic = np.zeros((n, 9))
        self.pv = np.zeros((n, 9))
        self.grad_u = np.zeros((n, 9))  # F - I of the last stress pass (read by the hourglass control)
        self.yielded = np.zeros(n, np.uint8)  # 1 where the particle flowed in the last stress pass
        # the step's kernels read the fixed CSR arrays every step: 32-bit unsigned indices halve that traffic and
        # skip the wraparound checks (the set-up above ran on the 64-bit ones)
        self.nb_start, self.nb_index, self.rev_start, self.rev_owner = map(
            compact_index, (self.nb_start, self.nb_index, self.rev_start, self.rev_owner))
        if self.hg_on:
            self.hg_rev_pos = compact_index(self.hg_rev_pos)
        self._dt = state.dt
        self.stress(state)  # fields of the initial frame

    @property
    def alpha(self):
        """Per-particle fraction of the plastic return applied per step (depends on dt, which may change)."""
        if self._alpha_dt != self._dt:
            times, which = np.unique(self.creep_time, return_inverse=True)  # a few materials: one value each
            self._alpha = np.asarray([creep_fraction(t, self._dt) for t in times])[which.reshape(-1)]
            self._alpha_dt = self._dt
        return self._alpha

    def stress(self, state):
        """F, plastic flow and stress of every particle (fills the state's per-particle fields)."""
        f = state.fields
        self._dt = state.dt
        mls_stress(state.x, state.x0, self.nb_start, self.nb_index, self.mls_d, state.vol, self.lam, self.mu,
                   self.kv, self.gamma1, self.gamma2, self.alpha, self.plastic, self.pv, f["volume_ratio"],
                   f["stress_norm"], f["plastic_strain"], self.law, self.grad_u, self.yielded)

    def stable_dt(self, state):
        """Courant limit of the elastic wave: SOLID_COURANT x rest spacing / sqrt((lambda + 2 mu + k_v)
        (1 + HOURGLASS_WAVE beta) / rho0)."""
        return SOLID_COURANT * state.spacing / float(self.wave_speed[~self.fluid].max())

    def add_forces(self, state, force):
        self.stress(state)
        if not self.hg_on:
            mls_forces(self.mls_dsum, self.rev_start, self.rev_owner, self.mls_d_rev, self.pv, force)
            return
        # plastic residuals, dU_hg/dF into pv and the owners' pair forces; then one gather of the stress and the
        # neighbours' pair forces (the forces of hourglass(flow=True) + mls_forces, summed in another order)
        hourglass_pairs(state.x, state.x0, self.nb_start, self.nb_index, self.grad_u, self.hg_coef, self.hg_rest,
                        self.hg_inv_rest, state.vol, self.pv, self.hg_plastic, self.hg_limit, self.hg_cap, self.alpha,
                        self.yielded, self.hg_rev_pos, self.hg_grad_rev, self.hg_energy, force)
        mls_forces(self.mls_dsum, self.rev_start, self.rev_owner, self.mls_d_rev, self.pv, force, self.hg_grad_rev)

    def hourglass(self, state, pv, force, grad_u=None, flow=False):
        """Hourglass control at ``state.x``: add dU_hg,i/dF_i to ``pv`` (N, 9), the pair forces at fixed F to
        ``force`` (N, 3), and set ``hg_energy`` (per owner; module docstring).

        ``grad_u`` (N, 9): F - I at ``state.x``; by default that of the last :meth:`stress`, which must then have
        been called at the same positions (as :meth:`add_forces` does).  ``flow``: first update the pairs'
        plastic residuals ``hg_plastic`` by the plastic law (once per step, as :meth:`add_forces` does); otherwise
        they are held fixed.
        """
        grad_u = self.grad_u if grad_u is None else grad_u
        hourglass_pairs(state.x, state.x0, self.nb_start, self.nb_index, grad_u, self.hg_coef, self.hg_rest,
                        self.hg_inv_rest, state.vol, pv, self.hg_plastic, self.hg_limit, self.hg_cap, self.alpha,
                        self.yielded if flow else self._hg_hold, self.hg_rev_pos, self.hg_grad_rev, self.hg_energy,
                        force)
        hourglass_forces(self.rev_start, self.hg_grad_rev, force)

    def check(self, state, frame):
        det = state.fields["volume_ratio"][~self.fluid]
        if det.min() <= 0.0:
            raise SimulationUnstable(f"frame {frame}: inverted elements (det F <= 0 at {int(np.sum(det <= 0))}"
                                     f" particles); {step_cause(state)}")

    def describe(self):
        laws = sorted({name for name, code in LAWS.items() if np.any(self.law[~self.fluid] == code)})
        betas = sorted({float(b) for b in self.hg_beta[~self.fluid]})
        return (f"solid: {int(np.sum(~self.fluid))} particles, {len(self.nb_index)} rest pairs, "
                f"law {', '.join(laws)}, hourglass {', '.join(f'{b:g}' for b in betas)}")


def creep_fraction(creep_time: float, dt: float) -> float:
    """Fraction of the plastic return applied per step: 1 for tau = 0, else 1 - exp(-dt / tau)."""
    return 1.0 if creep_time == 0 else -math.expm1(-dt / creep_time)


__all__ = ["LAWS", "NEO_HOOKEAN", "ST_VENANT_KIRCHHOFF", "SOLID_COURANT", "HOURGLASS_WAVE",
           "lame", "mls_weights", "reverse_neighbourhoods", "force_weights", "mls_stress", "mls_forces",
           "hourglass_coefficients", "hourglass_constants", "hourglass_pairs", "hourglass_forces",
           "stored_energy", "SolidTerm",
           "creep_fraction"]


def stored_energy(solid: SolidTerm, state) -> float:
    """Elastic energy sum_i v_i Psi(F_i) of the solid particles at ``state`` without plastic strain (validation
    of energy conservation; the laws' energies: St Venant-Kirchhoff mu E:E + lambda/2 tr(E)^2 + k_v/2 (J - 1)^2,
    neo-Hookean mu/2 (tr C - 3) - mu ln J + (lambda + k_v)/2 (ln J)^2), plus the hourglass energy U_hg (module
    docstring) where the control is on, at the pairs' current plastic residuals q (the particles' E_p is ignored
    but the pairs' q is not: the two conventions agree for elastic runs, the energy validation's)."""
    n = state.n
    counts = np.diff(solid.nb_start)
    owner = np.repeat(np.arange(n), counts)
    u = state.x - state.x0
    du = u[solid.nb_index] - u[owner]
    f = np.zeros((n, 3, 3))
    np.add.at(f, owner, du[:, :, None] * solid.mls_d[:, None, :])
    f += np.eye(3)
    c = np.einsum("nki,nkj->nij", f, f)
    jac = np.linalg.det(f)
    green = 0.5 * (c - np.eye(3))
    tr = np.trace(green, axis1=1, axis2=2)
    svk = (solid.mu * np.einsum("nij,nij->n", green, green) + 0.5 * solid.lam * tr**2
           + 0.5 * solid.kv * (jac - 1.0) ** 2)
    log_j = np.log(np.where(jac > 0, jac, np.nan))
    nh = (0.5 * solid.mu * (np.trace(c, axis1=1, axis2=2) - 3.0) - solid.mu * log_j
          + 0.5 * (solid.lam + solid.kv) * log_j**2)
    psi = np.where(solid.law == NEO_HOOKEAN, nh, svk)
    elastic = float(np.sum((state.vol * psi)[~solid.fluid]))
    if not solid.hg_on:
        return elastic
    # fills hg_energy at state.x, with this F (the last stress pass may be at other positions)
    grad_u = np.ascontiguousarray((f - np.eye(3)).reshape(n, 9))
    solid.hourglass(state, np.zeros((n, 9)), np.zeros_like(state.x), grad_u)
    return elastic + float(np.sum(solid.hg_energy[~solid.fluid]))
