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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..errors import InputError, SimulationUnstable
from ..geometry import rest_neighbourhoods
from ..jit import parallel_kernel
from ..kernels import poly6
from .base import Term
from .plasticity import deviator, plastic_return

#: stress laws of the solid (``law`` of a material): the paper's, and neo-Hookean in ln J (the default)
ST_VENANT_KIRCHHOFF = 0
NEO_HOOKEAN = 1
LAWS = {"st_venant_kirchhoff": ST_VENANT_KIRCHHOFF, "neo_hookean": NEO_HOOKEAN}
#: Courant number of the solid's elastic wave on the rest spacing (measured stability limit over it: see
#: validation/breathing; the step is refused above this, "auto" takes DT_SAFETY of the smallest limit)
SOLID_COURANT = 0.5


def lame(youngs_modulus: float, poisson_ratio: float) -> tuple[float, float]:
    """Lamé constants (errata 5): lambda = E nu / ((1+nu)(1-2nu)), mu = E / (2(1+nu))."""
    e, nu = float(youngs_modulus), float(poisson_ratio)
    return e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), e / (2.0 * (1.0 + nu))


@parallel_kernel
def _mls_weights(x0, h, start, index, d, wsum, min_rcond):
    """d_ij = A_i^-1 x_ij w_ij for every rest pair; returns the indices of ill-conditioned moment matrices."""
    n = x0.shape[0]
    bad = np.zeros(n, np.bool_)
    for i in prange(n):
        a = np.zeros((3, 3))
        hi = h[i]
        for p in range(start[i], start[i + 1]):
            j = index[p]
            r0 = x0[j, 0] - x0[i, 0]
            r1 = x0[j, 1] - x0[i, 1]
            r2 = x0[j, 2] - x0[i, 2]
            w = poly6(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2), hi)
            wsum[i] += w
            a[0, 0] += r0 * r0 * w
            a[0, 1] += r0 * r1 * w
            a[0, 2] += r0 * r2 * w
            a[1, 1] += r1 * r1 * w
            a[1, 2] += r1 * r2 * w
            a[2, 2] += r2 * r2 * w
        a[1, 0] = a[0, 1]
        a[2, 0] = a[0, 2]
        a[2, 1] = a[1, 2]
        ev = np.linalg.eigvalsh(a)
        if ev[2] <= 0.0 or ev[0] < min_rcond * ev[2]:
            bad[i] = True
            continue
        ainv = np.linalg.inv(a)
        for p in range(start[i], start[i + 1]):
            j = index[p]
            r0 = x0[j, 0] - x0[i, 0]
            r1 = x0[j, 1] - x0[i, 1]
            r2 = x0[j, 2] - x0[i, 2]
            w = poly6(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2), hi)
            for c in range(3):
                d[p, c] = (ainv[c, 0] * r0 + ainv[c, 1] * r1 + ainv[c, 2] * r2) * w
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


@parallel_kernel
def mls_stress(x, x0, start, index, d, vol, lam, mu, kv, gamma1, gamma2, alpha, plastic, pv, det_f,
               stress_norm, plastic_norm, law):
    """Per particle: F, plastic update (in place on ``plastic`` (N, 9)), and v_i P_i into ``pv`` (N, 9).

    ``law[i]`` picks the stress: :data:`ST_VENANT_KIRCHHOFF` (the paper's) or :data:`NEO_HOOKEAN`.
    Also writes det F, the Frobenius norm of the Cauchy stress P F^T / det F, and |E_p|.
    """
    n = x.shape[0]
    for i in prange(n):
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
        if gamma2[i] > 0.0:
            v00, v11, v22, dn = deviator(a00, a11, a22, a01, a02, a12)
            if dn > gamma1[i]:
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
            det_n = n00 * (n11 * n22 - n12 * n12) - n01 * (n01 * n22 - n12 * n02) + n02 * (n01 * n12 - n11 * n02)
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


@njit(cache=True)
def _weight_sums(start, d, rev_pair):
    n = start.shape[0] - 1
    d_rev = np.empty((rev_pair.shape[0], 3))
    for q in range(rev_pair.shape[0]):
        p = rev_pair[q]
        d_rev[q, 0] = d[p, 0]
        d_rev[q, 1] = d[p, 1]
        d_rev[q, 2] = d[p, 2]
    dsum = np.zeros((n, 3))
    for k in range(n):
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


@parallel_kernel
def mls_forces(dsum, rev_start, rev_owner, d_rev, pv, force):
    """Gather the elastic-plastic forces: f_k = v_k P_k sum_j d_kj - sum_{i: k in N(i)} v_i P_i d_ik (adds).

    ``dsum`` and ``d_rev`` are from :func:`force_weights`; ``rev_start``/``rev_owner`` from
    :func:`reverse_neighbourhoods`.
    """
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
        force[k, 0] += f0
        force[k, 1] += f1
        force[k, 2] += f2


class SolidTerm(Term):
    """The MLS elastic-plastic solid (paper §2.1) over fixed rest neighbourhoods, on the particles of every
    material with ``model = "solid"``; its parameters are the material's keys (``[materials.NAME]``)."""

    name = "solid"
    order = 10
    stable_dt_reason = "elastic wave Courant limit 0.5 spacing / sqrt((lambda + 2 mu + k_v) / rho0)"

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
        # P-wave modulus of the linearised law (the volume term adds k_v to lambda) and the wave speed
        self.wave_speed = np.sqrt((self.lam + 2.0 * self.mu + self.kv) / state.rho0)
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
        self.rev_start, rev_pair, self.rev_owner = reverse_neighbourhoods(self.nb_start, self.nb_index, n)
        self.mls_dsum, self.mls_d_rev = force_weights(self.nb_start, self.mls_d, rev_pair)
        self.plastic = np.zeros((n, 9))
        self.pv = np.zeros((n, 9))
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
                   f["stress_norm"], f["plastic_strain"], self.law)

    def stable_dt(self, state):
        """Courant limit of the elastic wave: SOLID_COURANT x rest spacing / sqrt((lambda + 2 mu + k_v) / rho0)."""
        return SOLID_COURANT * state.spacing / float(self.wave_speed[~self.fluid].max())

    def add_forces(self, state, force):
        self.stress(state)
        mls_forces(self.mls_dsum, self.rev_start, self.rev_owner, self.mls_d_rev, self.pv, force)

    def check(self, state, frame):
        det = state.fields["volume_ratio"][~self.fluid]
        if det.min() <= 0.0:
            raise SimulationUnstable(f"frame {frame}: inverted elements (det F <= 0 at {int(np.sum(det <= 0))}"
                                     f" particles); dt = {state.dt:g} too large or the volume constant too small")

    def describe(self):
        laws = sorted({name for name, code in LAWS.items() if np.any(self.law[~self.fluid] == code)})
        return (f"solid: {int(np.sum(~self.fluid))} particles, {len(self.nb_index)} rest pairs, "
                f"law {', '.join(laws)}")


def creep_fraction(creep_time: float, dt: float) -> float:
    """Fraction of the plastic return applied per step: 1 for tau = 0, else 1 - exp(-dt / tau)."""
    return 1.0 if creep_time == 0 else -math.expm1(-dt / creep_time)


__all__ = ["LAWS", "NEO_HOOKEAN", "ST_VENANT_KIRCHHOFF", "SOLID_COURANT",
           "lame", "mls_weights", "reverse_neighbourhoods", "force_weights", "mls_stress", "mls_forces",
           "stored_energy", "SolidTerm",
           "creep_fraction"]


def stored_energy(solid: SolidTerm, state) -> float:
    """Elastic energy sum_i v_i Psi(F_i) of the solid particles at ``state`` without plastic strain (validation
    of energy conservation; the laws' energies: St Venant-Kirchhoff mu E:E + lambda/2 tr(E)^2 + k_v/2 (J - 1)^2,
    neo-Hookean mu/2 (tr C - 3) - mu ln J + (lambda + k_v)/2 (ln J)^2)."""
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
    return float(np.sum((state.vol * psi)[~solid.fluid]))
