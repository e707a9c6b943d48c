"""Fluid-based model (paper §2.2-2.3, eq. 7-8, 10-11, 13-17, algorithm 2): SPH pressure, viscosity and an
updated-Lagrangian elastic-plastic stress, over neighbourhoods that follow the particles (a Verlet table with a
skin, rebuilt once some particle has moved half the skin: :data:`SKIN_FRACTION`).

Each fluid particle i interacts with the fluid particles j of ANY spheroid closer than the symmetric support
h_ij = (h_i + h_j) / 2, so touching fluid spheroids are one continuum (the spheroid index is only a label; the
spheroids also interact through pull, Lennard-Jones, collisions and adhesion links).  Per step:

    rho_i   = m_i W_poly6(0, h_i) + sum_j m_j W_poly6(r_ij, h_ij)                      (eq. 10-11)
    rho~_i  = max(c_s rho_i, rho0 / det F_e,i)                                          (free surface, default)
    p_i     = k (rho~_i - rho0)                                                         (eq. 8)

c_s calibrates the SPH sum of spheroid s (rho0 over the 90th percentile of its bulk particles' rest sums); a
kernel cut by the free surface under-reads the density, and the particle's own volume det F_e reads the
compression there instead.  ``pressure_reference = "own_rest"`` gives the first implementation's
rho~_i = rho0 rho_i / rho_i^rest (each particle's own rest density).

The elastic-plastic force (algorithm 2 lines 20-31) uses an elastic deformation gradient per particle,
advanced with the velocity gradient L_i measured over the current neighbours (so the reference shape follows
the plastic flow -- the paper's "reference shape updated every step"):

    L_i     = [sum_j w_ij (v_j - v_i) r_ij^T] A_i^-1,   A_i = sum_j w_ij r_ij r_ij^T    (MLS, exact for linear v)
    F_e    <- (I - dt/2 L_i)^-1 (I + dt/2 L_i) F_e                                     (midpoint: objective)
    Fbar    = det(F_e)^(-1/3) F_e,  E = 1/2 (Fbar^T Fbar - I),  D = dev E               (errata 3, 6)
    if |D| > gamma1:   dE_p = alpha (|D| - gamma1)/|D| D,  E_p <- E_p + dE_p  (capped at gamma2 with
                       plastic_law = "capped", the paper's law; the default "maxwell" has no cap)
                       F_e <- F_e (I - dE_p)  (made exactly isochoric)                  (alg. 2 lines 25-29)
    S_i     = mu dev(Fbar Fbar^T) / det F_e,   sigma_i = S_i - p_i I                   (Cauchy stress)

Forces: every pair force is central, equal and opposite, so linear and angular momentum are conserved exactly:

    f_i = sum_j m_i m_j [5/2 rhat^T (S_i/rho~_i^2 + S_j/rho~_j^2) rhat - p_i/rho~_i^2 - p_j/rho~_j^2]
              grad_i W_spiky(r_ij, h_ij)                                                (eq. 14-15)
        + 10 mu_v sum_j V_i V_j ((v_j - v_i).rhat) rhat F(r_ij),  F = -W'_poly6 / r      (eq. 16, central)

5/2 = (d + 2)/2 makes the central deviatoric force tend to div S, 10 = 2 (d + 2) the viscosity to
mu_v lap v + 2 mu_v grad div v (Monaghan 1997, Cleary 1998).  The explicit step limits are in
:meth:`FluidTerm.step_limits`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..errors import SimulationUnstable
from ..jit import parallel_kernel
from ..kernels import POLY6_NORM, SPIKY_NORM, poly6
from ..neighbors import bin_into_cells, dilate_max, grid_shape, max_displacement_sq, neighbour_list
from .algebra import symmetric_cofactors
from .base import Term
from .plasticity import deviator, plastic_return

SPIKY_GRAD_NORM = 3.0 * SPIKY_NORM  # 45 / pi: |grad W_spiky| and lap W_visc prefactor (errata 7)

#: Moment matrices with det(A) below this fraction of (tr A / 3)^3 give L = 0 (a particle with too few
#: non-coplanar neighbours, e.g. one that has detached); its F_e then stays constant.
MIN_MOMENT_RCOND = 1e-6
#: Cell size of the per-step neighbour grid, as a fraction of the largest support radius (1/4, 1/3 and 1/2 measured
#: within 6 % of each other; pruning the scanned columns to the search ball measured slower).
CELL_FRACTION = 0.5
#: Skin of the fluid's Verlet list, as a fraction of the largest support radius: the table holds the pairs
#: closer than h_ij + skin and is rebuilt only once some particle has moved skin / 2 since the last build (every
#: pair closer than h_ij now is then in it, by the triangle inequality); the passes skip the pairs beyond h_ij
SKIN_FRACTION = 0.1
#: 2 (d + 2) in 3-D: the central viscosity sum_j V_j ((v_j - v_i).r) r F(r) tends to (lap v + 2 grad div v) / 10
VISC_CENTRAL = 10.0
#: 6 x the poly6 normalisation: -W'_poly6(r) / r = POLY6_GRAD_NORM (h^2 - r^2)^2 / h^9
POLY6_GRAD_NORM = 6.0 * POLY6_NORM
#: (d + 2) / 2 in 3-D: sum_j (r^T D r / r^2) grad W tends to 2/5 div D for a traceless D, the full tensor's to div D
DEV_CENTRAL = 2.5
#: Positions beyond this (or not finite) mean the run blew up within a frame (no grid can bin them)
RUNAWAY = 1e9
#: Free-surface reference: the SPH sum at rest of this quantile of a spheroid's bulk particles (those whose
#: support lies inside it) is read as rho0, so the sampled sphere starts (nearly) free of pressure
BULK_QUANTILE = 0.9


def pack_cells(x, v, m, h, order, cid, ncell):
    """The particles in cell order ("slots", :func:`spherofuse.neighbors.bin_into_cells`): ``packed`` (N, 4) =
    (x, y, z, h) and ``pv`` (N, 4) = (vx, vy, vz, m) from :func:`pack_slots`, so the neighbour loops read
    neighbouring particles from nearby memory; and ``hc`` (ncell,), the largest support radius in each cell."""
    packed, pv = pack_slots(x, np.ascontiguousarray(v, np.float64), m, h, order)
    hc = np.zeros(ncell)
    np.maximum.at(hc, cid, h)
    return packed, pv, hc


@parallel_kernel
def pack_slots(x, v, m, h, order):
    """The particles in the slot order ``order`` (of the last neighbour build): ``packed`` (N, 4) = (x, y, z, h),
    ``pv`` (N, 4) = (vx, vy, vz, m)."""
    n = x.shape[0]
    packed = np.empty((n, 4))
    pv = np.empty((n, 4))
    for q in prange(n):
        i = order[q]
        packed[q, 0] = x[i, 0]
        packed[q, 1] = x[i, 1]
        packed[q, 2] = x[i, 2]
        packed[q, 3] = h[i]
        pv[q, 0] = v[i, 0]
        pv[q, 1] = v[i, 1]
        pv[q, 2] = v[i, 2]
        pv[q, 3] = m[i]
    return packed, pv


@parallel_kernel
def fluid_density(x, m, h, start, index):
    """Raw SPH density (eq. 11) over the neighbours of any spheroid, with the symmetric support h_ij."""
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
            acc += m[j] * poly6(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), 0.5 * (hi + h[j]))
        rho[i] = acc
    return rho


@njit(cache=True)
def _scan_cells(s_i, xi0, xi1, xi2, hi, reach, skin, lo, cell, nx, ny, nz, cstart, packed, out):
    """Forward neighbours (any spheroid, r < h_ij + skin, later in cell order: slot > ``s_i``) of the particle at slot
    ``s_i``, written to ``out`` as slots; returns their number (which may exceed ``len(out)``: only the first
    ``len(out)`` are written).  Each pair is found once, by its earlier particle; :func:`mirror_pairs` adds it
    to the other row."""
    cap = out.shape[0]
    bx0 = max(int((xi0 - reach - lo[0]) / cell), 0)
    bx1 = min(int((xi0 + reach - lo[0]) / cell), nx - 1)
    by0 = max(int((xi1 - reach - lo[1]) / cell), 0)
    by1 = min(int((xi1 + reach - lo[1]) / cell), ny - 1)
    bz0 = max(int((xi2 - reach - lo[2]) / cell), 0)
    bz1 = min(int((xi2 + reach - lo[2]) / cell), nz - 1)
    count = 0
    for ax in range(bx0, bx1 + 1):
        for ay in range(by0, by1 + 1):
            base = (ax * ny + ay) * nz  # cells (ax, ay, bz0..bz1) are consecutive: one contiguous range
            for q in range(max(cstart[base + bz0], s_i + 1), cstart[base + bz1 + 1]):
                r0 = packed[q, 0] - xi0
                r1 = packed[q, 1] - xi1
                r2 = packed[q, 2] - xi2
                hij = 0.5 * (hi + packed[q, 3]) + skin
                if r0 * r0 + r1 * r1 + r2 * r2 >= hij * hij:
                    continue
                if count < cap:
                    out[count] = q
                count += 1
    return count


@parallel_kernel
def forward_neighbours(lo, cell, dims, cstart, packed, hd, skin, nbr, cnt):
    """Rows (by slot) of forward neighbours (see :func:`_scan_cells`) of every slot; ``cnt[s]`` their number.

    The reach of a particle is (h_i + hd)/2 + skin (``hd``: the largest support radius near its cell,
    :func:`dilate_max`), which covers every j with r_ij < h_ij + skin.
    """
    nx, ny, nz = dims[0], dims[1], dims[2]
    for s_i in prange(packed.shape[0]):
        xi0, xi1, xi2, hi = packed[s_i, 0], packed[s_i, 1], packed[s_i, 2], packed[s_i, 3]
        cx = min(max(int((xi0 - lo[0]) / cell), 0), nx - 1)
        cy = min(max(int((xi1 - lo[1]) / cell), 0), ny - 1)
        cz = min(max(int((xi2 - lo[2]) / cell), 0), nz - 1)
        reach = 0.5 * (hi + hd[(cx * ny + cy) * nz + cz]) + skin
        cnt[s_i] = _scan_cells(s_i, xi0, xi1, xi2, hi, reach, skin, lo, cell, nx, ny, nz, cstart, packed,
                               nbr[s_i])


@njit(cache=True)
def mirror_pairs(nbr, cnt):
    """Complete the rows: append i to the row of each forward neighbour j of i (serial, O(pairs)).

    On entry ``cnt`` holds the forward counts, on exit the full counts (which may exceed the table width:
    the caller then widens the table and starts again).
    """
    n = nbr.shape[0]
    cap = nbr.shape[1]
    fwd = cnt.copy()
    for i in range(n):
        for p in range(min(fwd[i], cap)):
            j = nbr[i, p]
            c = cnt[j]
            if c < cap:
                nbr[j, c] = i
            cnt[j] = c + 1


@parallel_kernel
def fluid_state(packed, pv, order, nbr, cnt, rho_scale, rho_ref, free, k, mu, visc, gamma1, gamma2, cap, alpha, dt,
                fe, ep, fe_out, ep_out, rho_out, p_out, qs, det_out, stress_norm, plastic_norm, bad):
    """First pass: density, pressure, trial F_e (with plastic return) and sigma / rho~^2 of every particle.

    Works in slots (cell order, :func:`pack_cells`): ``nbr[s, :cnt[s]]`` are the slots of the candidate
    neighbours (any spheroid, r < h_ij + skin at the last build) of slot s, found by :func:`forward_neighbours`
    and :func:`mirror_pairs` (those now beyond h_ij are skipped), and
    particle i = ``order[s]``.  The density is scaled by ``rho_scale`` (the calibration of the SPH sum, or the
    own-rest reference); where ``free`` (the free-surface reference) rho~ is the larger of that and
    rho_ref / det F_e; the pressure is ``k (rho~ - rho_ref)``; the plastic strain is capped at ``gamma2`` only
    where ``cap`` (the paper's law).  ``fe``/``ep`` (N, 9, by particle) are the committed elastic deformation
    gradient and plastic strain; the trial values go to ``fe_out``/``ep_out`` (committed by the caller once
    the step is taken).  ``qs`` (N, 9, by slot) receives dev(sigma)/rho~^2 as (xx, yy, zz, xy, xz, yz), then
    the volume m/rho~, the viscosity and p/rho~^2, for :func:`fluid_forces`.  ``bad[i]`` is set where det F_e <= 0.
    """
    n = packed.shape[0]
    for s_i in prange(n):
        i = order[s_i]
        xi0, xi1, xi2, hi = packed[s_i, 0], packed[s_i, 1], packed[s_i, 2], packed[s_i, 3]
        vi0, vi1, vi2 = pv[s_i, 0], pv[s_i, 1], pv[s_i, 2]
        rho = pv[s_i, 3] * poly6(0.0, hi)
        a00 = a01 = a02 = a11 = a12 = a22 = 0.0
        g00 = g01 = g02 = g10 = g11 = g12 = g20 = g21 = g22 = 0.0
        for p in range(cnt[s_i]):
            j = nbr[s_i, p]
            r0 = packed[j, 0] - xi0
            r1 = packed[j, 1] - xi1
            r2 = packed[j, 2] - xi2
            rr = r0 * r0 + r1 * r1 + r2 * r2
            hij = 0.5 * (hi + packed[j, 3])
            h2 = hij * hij
            if rr >= h2:  # in the skin of the Verlet list, not a neighbour now
                continue
            h4 = h2 * h2
            qq = h2 - rr
            w = POLY6_NORM / (h4 * h4 * hij) * qq * qq * qq  # poly6(r, h_ij), eq. (10)
            rho += pv[j, 3] * w
            a00 += w * r0 * r0
            a01 += w * r0 * r1
            a02 += w * r0 * r2
            a11 += w * r1 * r1
            a12 += w * r1 * r2
            a22 += w * r2 * r2
            u0 = w * (pv[j, 0] - vi0)
            u1 = w * (pv[j, 1] - vi1)
            u2 = w * (pv[j, 2] - vi2)
            g00 += u0 * r0
            g01 += u0 * r1
            g02 += u0 * r2
            g10 += u1 * r0
            g11 += u1 * r1
            g12 += u1 * r2
            g20 += u2 * r0
            g21 += u2 * r1
            g22 += u2 * r2
        rt = rho * rho_scale[i]
        # L = G A^-1 (A symmetric): inverse by cofactors
        c00, c01, c02, c11, c12, c22, det_a = symmetric_cofactors(a00, a01, a02, a11, a12, a22)
        t3 = (a00 + a11 + a22) / 3.0
        l00 = l01 = l02 = l10 = l11 = l12 = l20 = l21 = l22 = 0.0
        if t3 > 0.0 and det_a > MIN_MOMENT_RCOND * t3 * t3 * t3:
            s = 1.0 / det_a
            b00, b01, b02, b11, b12, b22 = c00 * s, c01 * s, c02 * s, c11 * s, c12 * s, c22 * s
            l00 = g00 * b00 + g01 * b01 + g02 * b02
            l01 = g00 * b01 + g01 * b11 + g02 * b12
            l02 = g00 * b02 + g01 * b12 + g02 * b22
            l10 = g10 * b00 + g11 * b01 + g12 * b02
            l11 = g10 * b01 + g11 * b11 + g12 * b12
            l12 = g10 * b02 + g11 * b12 + g12 * b22
            l20 = g20 * b00 + g21 * b01 + g22 * b02
            l21 = g20 * b01 + g21 * b11 + g22 * b12
            l22 = g20 * b02 + g21 * b12 + g22 * b22
        # trial F_e = (I - dt/2 L)^-1 (I + dt/2 L) F_e: the midpoint (Hughes-Winget) update, incrementally
        # objective -- a spin (antisymmetric L) gives an exact rotation, so det F_e and the stress do not change
        hd = 0.5 * dt
        p00 = 1.0 + hd * l00  # P = I + dt/2 L
        p01 = hd * l01
        p02 = hd * l02
        p10 = hd * l10
        p11 = 1.0 + hd * l11
        p12 = hd * l12
        p20 = hd * l20
        p21 = hd * l21
        p22 = 1.0 + hd * l22
        n00 = 1.0 - hd * l00  # Q = I - dt/2 L, inverted by cofactors
        n01 = -hd * l01
        n02 = -hd * l02
        n10 = -hd * l10
        n11 = 1.0 - hd * l11
        n12 = -hd * l12
        n20 = -hd * l20
        n21 = -hd * l21
        n22 = 1.0 - hd * l22
        k00 = n11 * n22 - n12 * n21
        k01 = n02 * n21 - n01 * n22
        k02 = n01 * n12 - n02 * n11
        k10 = n12 * n20 - n10 * n22
        k11 = n00 * n22 - n02 * n20
        k12 = n02 * n10 - n00 * n12
        k20 = n10 * n21 - n11 * n20
        k21 = n01 * n20 - n00 * n21
        k22 = n00 * n11 - n01 * n10
        dq = 1.0 / (n00 * k00 + n01 * k10 + n02 * k20)
        m00 = dq * (k00 * p00 + k01 * p10 + k02 * p20)  # M = Q^-1 P
        m01 = dq * (k00 * p01 + k01 * p11 + k02 * p21)
        m02 = dq * (k00 * p02 + k01 * p12 + k02 * p22)
        m10 = dq * (k10 * p00 + k11 * p10 + k12 * p20)
        m11 = dq * (k10 * p01 + k11 * p11 + k12 * p21)
        m12 = dq * (k10 * p02 + k11 * p12 + k12 * p22)
        m20 = dq * (k20 * p00 + k21 * p10 + k22 * p20)
        m21 = dq * (k20 * p01 + k21 * p11 + k22 * p21)
        m22 = dq * (k20 * p02 + k21 * p12 + k22 * p22)
        F = fe[i]
        f00 = m00 * F[0] + m01 * F[3] + m02 * F[6]
        f01 = m00 * F[1] + m01 * F[4] + m02 * F[7]
        f02 = m00 * F[2] + m01 * F[5] + m02 * F[8]
        f10 = m10 * F[0] + m11 * F[3] + m12 * F[6]
        f11 = m10 * F[1] + m11 * F[4] + m12 * F[7]
        f12 = m10 * F[2] + m11 * F[5] + m12 * F[8]
        f20 = m20 * F[0] + m21 * F[3] + m22 * F[6]
        f21 = m20 * F[1] + m21 * F[4] + m22 * F[7]
        f22 = m20 * F[2] + m21 * F[5] + m22 * F[8]
        jac = f00 * (f11 * f22 - f12 * f21) - f01 * (f10 * f22 - f12 * f20) + f02 * (f10 * f21 - f11 * f20)
        pl = ep[i]
        q00, q11, q22, q01, q02, q12 = pl[0], pl[4], pl[8], pl[1], pl[2], pl[5]
        if jac <= 0.0:
            bad[i] = True
            jac_c = 1.0
        else:
            jac_c = jac ** (-1.0 / 3.0)
        if free[i] and jac > 0.0:
            # free surface: a kernel cut by the surface under-reads the density, so the particle's own volume
            # (det F_e, from the corrected velocity gradient, exact at the surface too) reads it instead when
            # larger; tension needs both to say the particle is expanded
            rt = max(rt, rho_ref[i] / jac)
        rho_out[i] = rt
        pr = k[i] * (rt - rho_ref[i])
        p_out[i] = pr
        # isochoric Green strain of Fbar = J^-1/3 F_e and its deviatoric part (algorithm 2 line 25)
        s2 = jac_c * jac_c
        e00 = 0.5 * (s2 * (f00 * f00 + f10 * f10 + f20 * f20) - 1.0)
        e11 = 0.5 * (s2 * (f01 * f01 + f11 * f11 + f21 * f21) - 1.0)
        e22 = 0.5 * (s2 * (f02 * f02 + f12 * f12 + f22 * f22) - 1.0)
        e01 = 0.5 * s2 * (f00 * f01 + f10 * f11 + f20 * f21)
        e02 = 0.5 * s2 * (f00 * f02 + f10 * f12 + f20 * f22)
        e12 = 0.5 * s2 * (f01 * f02 + f11 * f12 + f21 * f22)
        d00, d11, d22, dn = deviator(e00, e11, e22, e01, e02, e12)
        if gamma2[i] > 0.0 and dn > gamma1[i] and jac > 0.0:
            # algorithm 2 lines 27-29: return toward the elastic limit (with the paper's law, plastic strain
            # capped at gamma2; the default Maxwell-like law has no cap, so steady shear keeps relaxing)
            n00, n11, n22, n01, n02, n12 = plastic_return(q00, q11, q22, q01, q02, q12, d00, d11, d22, e01, e02,
                                                          e12, dn, gamma1[i], gamma2[i] if cap[i] else math.inf,
                                                          alpha[i])
            # the applied increment moves the reference shape: F_e <- F_e (I - dE_p), made isochoric
            z00 = 1.0 - (n00 - q00)
            z11 = 1.0 - (n11 - q11)
            z22 = 1.0 - (n22 - q22)
            z01 = -(n01 - q01)
            z02 = -(n02 - q02)
            z12 = -(n12 - q12)
            dz = z00 * (z11 * z22 - z12 * z12) - z01 * (z01 * z22 - z12 * z02) + z02 * (z01 * z12 - z11 * z02)
            if dz > 0.0:
                cz = dz ** (-1.0 / 3.0)
                z00 *= cz
                z11 *= cz
                z22 *= cz
                z01 *= cz
                z02 *= cz
                z12 *= cz
                h00 = f00 * z00 + f01 * z01 + f02 * z02
                h01 = f00 * z01 + f01 * z11 + f02 * z12
                h02 = f00 * z02 + f01 * z12 + f02 * z22
                h10 = f10 * z00 + f11 * z01 + f12 * z02
                h11 = f10 * z01 + f11 * z11 + f12 * z12
                h12 = f10 * z02 + f11 * z12 + f12 * z22
                h20 = f20 * z00 + f21 * z01 + f22 * z02
                h21 = f20 * z01 + f21 * z11 + f22 * z12
                h22 = f20 * z02 + f21 * z12 + f22 * z22
                f00, f01, f02, f10, f11, f12, f20, f21, f22 = h00, h01, h02, h10, h11, h12, h20, h21, h22
                q00, q11, q22, q01, q02, q12 = n00, n11, n22, n01, n02, n12
        out = fe_out[i]
        out[0] = f00
        out[1] = f01
        out[2] = f02
        out[3] = f10
        out[4] = f11
        out[5] = f12
        out[6] = f20
        out[7] = f21
        out[8] = f22
        po = ep_out[i]
        po[0] = q00
        po[4] = q11
        po[8] = q22
        po[1] = q01
        po[3] = q01
        po[2] = q02
        po[6] = q02
        po[5] = q12
        po[7] = q12
        plastic_norm[i] = math.sqrt(q00 * q00 + q11 * q11 + q22 * q22 + 2.0 * (q01 * q01 + q02 * q02 + q12 * q12))
        det_out[i] = jac
        # Cauchy stress: mu dev(Fbar Fbar^T) / J - p I
        b00 = s2 * (f00 * f00 + f01 * f01 + f02 * f02)
        b11 = s2 * (f10 * f10 + f11 * f11 + f12 * f12)
        b22 = s2 * (f20 * f20 + f21 * f21 + f22 * f22)
        b01 = s2 * (f00 * f10 + f01 * f11 + f02 * f12)
        b02 = s2 * (f00 * f20 + f01 * f21 + f02 * f22)
        b12 = s2 * (f10 * f20 + f11 * f21 + f12 * f22)
        bt = (b00 + b11 + b22) / 3.0
        cm = mu[i] / jac if jac > 0.0 else 0.0
        s00 = cm * (b00 - bt)  # deviatoric part
        s11 = cm * (b11 - bt)
        s22 = cm * (b22 - bt)
        s01 = cm * b01
        s02 = cm * b02
        s12 = cm * b12
        stress_norm[i] = math.sqrt((s00 - pr) ** 2 + (s11 - pr) ** 2 + (s22 - pr) ** 2
                                   + 2.0 * (s01 * s01 + s02 * s02 + s12 * s12))
        inv = 1.0 / (rt * rt)
        qo = qs[s_i]
        qo[8] = pr * inv
        qo[0] = s00 * inv
        qo[1] = s11 * inv
        qo[2] = s22 * inv
        qo[3] = s01 * inv
        qo[4] = s02 * inv
        qo[5] = s12 * inv
        qo[6] = pv[s_i, 3] / rt  # volume m / rho~: one division per particle, not per pair
        qo[7] = visc[i]


@parallel_kernel
def fluid_forces(packed, pv, order, nbr, cnt, qs, force):
    """Second pass: add the stress (pressure + elastic-plastic, eq. 14-15) and viscosity (eq. 16-17) forces.

    In slots, as :func:`fluid_state` (whose ``qs`` it reads); the force on particle ``order[s]`` is added.
    """
    n = packed.shape[0]
    for s_i in prange(n):
        i = order[s_i]
        xi0, xi1, xi2, hi = packed[s_i, 0], packed[s_i, 1], packed[s_i, 2], packed[s_i, 3]
        mi = pv[s_i, 3]
        qi = qs[s_i]
        vol_i = qi[6]
        f0 = f1 = f2 = 0.0
        for p in range(cnt[s_i]):
            j = nbr[s_i, p]
            d0 = xi0 - packed[j, 0]
            d1 = xi1 - packed[j, 1]
            d2 = xi2 - packed[j, 2]
            rr = d0 * d0 + d1 * d1 + d2 * d2
            hij = 0.5 * (hi + packed[j, 3])
            h2 = hij * hij
            if rr >= h2 or rr == 0.0:  # beyond the support (in the skin of the Verlet table), or coincident
                continue
            r = math.sqrt(rr)
            inv_r = 1.0 / r  # reciprocals once per pair: one square root and two divisions
            inv_rr = inv_r * inv_r
            inv_h = 1.0 / hij
            inv_h2 = inv_h * inv_h
            inv_h6 = inv_h2 * inv_h2 * inv_h2
            qj = qs[j]
            mj = pv[j, 3]
            # spiky gradient dW/dr = -45/(pi h^6) (h - r)^2 and viscosity Laplacian 45/(pi h^6) (h - r) (errata 7)
            c6 = SPIKY_GRAD_NORM * inv_h6
            hr = hij - r
            # grad_i W_spiky = dW/dr (x_i - x_j)/r = g (x_i - x_j) / (m_i m_j)
            g = -mi * mj * c6 * hr * hr * inv_r
            # stress along the pair axis: the pressure, and 5/2 r^T dev(sigma) r / r^2, the central form whose
            # continuum limit is div dev(sigma) (as the full tensor's, for a traceless stress): every pair force is
            # central, so angular momentum is conserved exactly
            dev = ((qi[0] + qj[0]) * d0 * d0 + (qi[1] + qj[1]) * d1 * d1 + (qi[2] + qj[2]) * d2 * d2
                   + 2.0 * ((qi[3] + qj[3]) * d0 * d1 + (qi[4] + qj[4]) * d0 * d2 + (qi[5] + qj[5]) * d1 * d2))
            normal = DEV_CENTRAL * dev * inv_rr - (qi[8] + qj[8])
            # central viscosity (Monaghan 1997, Cleary 1998): along the pair axis, from the approach speed
            # (v_j - v_i).r_ij, with F(r) = -W'_poly6(r)/r = 6 N (h^2 - r^2)^2 / h^9 (bounded as r -> 0);
            # 2 (d + 2) = 10 makes its continuum limit mu lap v + 2 mu grad div v
            w0 = pv[j, 0] - pv[s_i, 0]
            w1 = pv[j, 1] - pv[s_i, 1]
            w2 = pv[j, 2] - pv[s_i, 2]
            approach = w0 * d0 + w1 * d1 + w2 * d2
            qq = h2 - rr
            c = (VISC_CENTRAL * 0.5 * (qi[7] + qj[7]) * vol_i * qj[6] * POLY6_GRAD_NORM * inv_h6 * inv_h2 * inv_h
                 * qq * qq * approach * inv_rr)
            t = normal * g + c
            f0 += t * d0
            f1 += t * d1
            f2 += t * d2
        force[i, 0] += f0
        force[i, 1] += f1
        force[i, 2] += f2


class FluidModel:
    """State of the fluid particles of a simulation (a subset ``idx`` of all particles).

    Parameters
    ----------
    idx : (Nf,) int64 indices of the fluid particles in the simulation's arrays
    x0, m, h, group : rest positions, masses, support radii and spheroid ids of all particles
    k, mu, visc, gamma1, gamma2, alpha, rho0 : (N,) per-particle material arrays (only ``idx`` rows are used)
    free_surface : (N,) bool, default all True: single rest density with a free surface (pressure clamped at
        zero, one support radius per spheroid, the SPH sum calibrated per spheroid); False: the own-rest-density
        reference (p = k (rho0 rho_i / rho_i^rest - rho0), per-particle support radii)
    cap : (N,) bool, default all False: cap the plastic strain at ``gamma2`` (the paper's law); False: the
        Maxwell-like law without a cap
    """

    def __init__(self, idx, x0, m, h, group, k, mu, visc, gamma1, gamma2, alpha, rho0, free_surface=None,
                 cap=None):
        self.idx = np.ascontiguousarray(idx, np.int64)
        self.n = len(self.idx)
        self.all = self.n == len(m) and bool(np.all(self.idx == np.arange(len(m))))
        sel = self.idx
        n_all = len(m)

        def take(a):
            return np.ascontiguousarray(np.asarray(a, np.float64)[sel])

        def take_flag(a, default):
            a = np.full(n_all, default) if a is None else np.asarray(a, np.bool_)
            return np.ascontiguousarray(a[sel])

        self.m = take(m)
        self.group = np.ascontiguousarray(np.asarray(group, np.int64)[sel])
        self.k = take(k)
        self.mu = take(mu)
        self.visc = take(visc)
        self.gamma1 = take(gamma1)
        self.gamma2 = take(gamma2)
        self.alpha = take(alpha)
        self.rho0 = take(rho0)
        self.free = take_flag(free_surface, True)
        self.cap = take_flag(cap, False)
        x = np.ascontiguousarray(np.asarray(x0, np.float64)[sel])
        self.h = take(h)
        # the SPH density of each spheroid alone at rest: the own-rest reference, and the calibration of the
        # free-surface reference (one value per spheroid, from the particles whose support lies inside it)
        self.rho_rest = np.empty(self.n)
        self.rho_scale = np.empty(self.n)
        for g in np.unique(self.group):
            rows = np.flatnonzero(self.group == g)
            free = self.free[rows]
            if free.any():  # one support radius per spheroid: the pressure depends on positions, not labels
                self.h[rows[free]] = np.median(self.h[rows])
            xg = np.ascontiguousarray(x[rows])
            start, index = neighbour_list(xg, float(self.h[rows].max()))
            rho = fluid_density(xg, self.m[rows], self.h[rows], start, index)
            self.rho_rest[rows] = rho
            centre = (self.m[rows, None] * xg).sum(0) / self.m[rows].sum()
            dist = np.linalg.norm(xg - centre, axis=1)
            inside = dist + self.h[rows] < dist.max()
            bulk = np.quantile(rho[inside], BULK_QUANTILE) if inside.any() else rho.max()
            self.rho_scale[rows] = np.where(free, self.rho0[rows] / bulk, self.rho0[rows] / rho)
        self.rho_ref = self.rho0.copy()
        self.radius = float(self.h.max())
        n = self.n
        eye = np.tile(np.eye(3).reshape(1, 9), (n, 1))
        self.fe = eye.copy()
        self.ep = np.zeros((n, 9))
        self.fe_trial = eye.copy()
        self.ep_trial = np.zeros((n, 9))
        self.rho = self.rho0.copy()
        self.p = np.zeros(n)
        self.qs = np.zeros((n, 9))  # by slot: dev(sigma) / rho~^2 (6), m / rho~, viscosity, p / rho~^2
        self.det = np.ones(n)
        self.stress_norm = np.zeros(n)
        self.plastic_norm = np.zeros(n)
        self.bad = np.zeros(n, np.bool_)
        self.force = np.zeros((n, 3))
        self.builds = 0
        self.pairs_last = 0
        self.skin = SKIN_FRACTION * self.radius
        self._x_ref = None  # positions at the last neighbour build
        self._packed = None
        self.order = np.arange(n, dtype=np.int64)
        self.nbr = np.empty((n, 48), np.int32)  # neighbour table (ELL rows), widened on overflow
        self.cnt = np.zeros(n, np.int32)

    def _local(self, a):
        return a if self.all else np.ascontiguousarray(a[self.idx])

    def _grid(self, x, v):
        """Bin the particles into cells of half the largest support radius plus the skin (the engine's grid,
        :mod:`spherofuse.neighbors`; sparse layouts grow the cells, keeping memory linear in N)."""
        lo, cell, dims = grid_shape(x, CELL_FRACTION * (self.radius + self.skin), max(8 * len(x), 27))
        _, cid, cstart, order = bin_into_cells(x, lo, cell, dims)
        packed, pv, hc = pack_cells(x, v, self.m, self.h, order, cid, len(cstart) - 1)
        hd = dilate_max(hc, dims, int(math.ceil((self.radius + self.skin) / cell)))
        return lo, cell, dims, cstart, order, packed, pv, hd

    def _build(self, x, v):
        """Rebuild the Verlet table (pairs closer than h_ij + skin) and the slot order; returns the packed arrays."""
        lo, cell, dims, cstart, order, packed, pv, hd = self._grid(x, v)
        self.order = order
        self.builds += 1
        while True:
            forward_neighbours(lo, cell, dims, cstart, packed, hd, self.skin, self.nbr, self.cnt)
            mirror_pairs(self.nbr, self.cnt)
            most = int(self.cnt.max()) if self.n else 0
            if most <= self.nbr.shape[1]:
                break
            self.nbr = np.empty((self.n, most + 16), np.int32)  # overflow (compressed region): widen, redo
        self.pairs_last = int(self.cnt.sum())
        self._x_ref = x.copy()
        return packed, pv

    def compute(self, x_all, v_all, dt, force_all):
        """Update the neighbour table if needed, density/pressure/trial F_e, and add the fluid forces."""
        x = self._local(x_all)
        v = self._local(v_all)
        if not (np.abs(x).max(initial=0.0) < RUNAWAY and np.isfinite(v).all()):
            self.bad[:] = True  # blown up within a frame: the frame's check names the step limit broken
            return
        x = np.ascontiguousarray(x, np.float64)
        if (self._x_ref is None or self._x_ref.shape != x.shape
                or max_displacement_sq(x, self._x_ref) >= (0.5 * self.skin) ** 2):
            packed, pv = self._build(x, v)
        else:
            packed, pv = pack_slots(x, np.ascontiguousarray(v, np.float64), self.m, self.h, self.order)
        self._packed = packed
        order = self.order
        self.bad[:] = False
        fluid_state(packed, pv, order, self.nbr, self.cnt, self.rho_scale, self.rho_ref, self.free, self.k, self.mu,
                    self.visc, self.gamma1, self.gamma2, self.cap, self.alpha, dt, self.fe, self.ep, self.fe_trial,
                    self.ep_trial, self.rho, self.p, self.qs, self.det, self.stress_norm, self.plastic_norm, self.bad)
        if self.all:
            fluid_forces(packed, pv, order, self.nbr, self.cnt, self.qs, force_all)
        else:
            f = self.force
            f[:] = 0.0
            fluid_forces(packed, pv, order, self.nbr, self.cnt, self.qs, f)
            force_all[self.idx] += f

    def neighbours(self, i: int) -> np.ndarray:
        """Particle indices (in the fluid subset) of the neighbours of fluid particle ``i`` (r_ij < h_ij) at the
        last :meth:`compute`."""
        slot = int(np.flatnonzero(self.order == i)[0])
        row = self.nbr[slot, :self.cnt[slot]]
        p = self._packed
        r2 = ((p[row, :3] - p[slot, :3]) ** 2).sum(1)
        hij = 0.5 * (p[row, 3] + p[slot, 3])
        return self.order[row[r2 < hij * hij]]

    def commit(self):
        """Accept the trial elastic deformation gradients and plastic strains of the last :meth:`compute`."""
        self.fe, self.fe_trial = self.fe_trial, self.fe
        self.ep, self.ep_trial = self.ep_trial, self.ep




def bulk_stiffness(material: dict) -> float:
    """The equation-of-state stiffness k of a fluid material: its ``stiffness``, or for ``"auto"`` the bulk
    modulus of its Young's modulus and Poisson ratio over its rest density, K / rho0 = E / (3 (1 - 2 nu) rho0)."""
    if material["stiffness"] != "auto":
        return float(material["stiffness"])
    e, nu = material["youngs_modulus"], material["poisson_ratio"]
    return e / (3.0 * (1.0 - 2.0 * nu) * material["rest_density"])


#: Courant number of the sound-speed limit dt <= CFL h / (c + |v|max) (h: the smallest support radius)
CFL = 0.4
#: Explicit viscous limit dt <= VISCOUS_NUMBER h^2 rho0 / mu_v (h: support radius; the central viscosity blew up
#: above 0.015-0.022 at 400 particles, 0.0125 keeps a margin)
VISCOUS_NUMBER = 0.0125


class FluidTerm(Term):
    """The fluid-based model (paper §2.2) on the particles of every material with ``model = "fluid"``: SPH
    pressure, viscosity and elastic-plastic stress over neighbourhoods that follow the particles (a Verlet table
    rebuilt on displacement, :class:`FluidModel`)."""

    name = "fluid"
    order = 20

    @classmethod
    def setup(cls, scenario, state):
        idx = state.particles_of_model("fluid")
        if len(idx) == 0:
            return None
        return cls(scenario, state, idx)

    def __init__(self, scenario, state, idx):
        from .elastic import creep_fraction, lame

        def per_particle(key):
            return state.per_particle(scenario, lambda mat: mat[key])

        mu = state.per_particle(scenario, lambda mat: lame(mat["youngs_modulus"], mat["poisson_ratio"])[1])
        alpha = state.per_particle(scenario, lambda mat: creep_fraction(mat["creep_time"], state.dt))
        free_surface = state.per_particle(scenario, lambda mat: mat["pressure_reference"] == "free_surface") > 0.5
        cap = state.per_particle(scenario, lambda mat: mat["plastic_law"] == "capped") > 0.5
        self.model = FluidModel(idx, state.x0, state.m, state.h, state.spheroid,
                                state.per_particle(scenario, bulk_stiffness), mu, per_particle("viscosity"),
                                per_particle("elastic_limit"), per_particle("plastic_limit"), alpha, state.rho0,
                                free_surface=free_surface, cap=cap)

    def add_forces(self, state, force):
        fl = self.model
        fl.compute(state.x, state.v, state.dt, force)
        f = state.fields  # the fluid particles' det F_e, stress norm and plastic strain
        f["volume_ratio"][fl.idx] = fl.det
        f["stress_norm"][fl.idx] = fl.stress_norm
        f["plastic_strain"][fl.idx] = fl.plastic_norm

    def commit(self, state):
        self.model.commit()

    def step_limits(self, state, moving: bool = True) -> dict[str, float]:
        """The explicit step limits of the fluid (time): ``"sound"`` -- CFL h / (c + |v|max) with the wave speed
        c = sqrt((k rho0 + 4/3 mu) / rho0) of the equation of state and the shear modulus, and ``"viscous"`` --
        0.0125 h^2 rho0 / mu_v; h is each particle's support radius, the smallest limit over the particles is
        kept.  ``moving=False`` leaves out |v|max (the material's limits, as the unstable-run messages report)."""
        fl = self.model
        v = fl._local(state.v)
        speed = float(np.sqrt((v * v).sum(1)).max()) if fl.n and moving else 0.0
        wave = np.sqrt(fl.k + (4.0 / 3.0) * fl.mu / fl.rho0)
        sound = float((CFL * fl.h / (wave + speed)).min())
        with np.errstate(divide="ignore"):
            viscous = float((VISCOUS_NUMBER * fl.h * fl.h * fl.rho0 / fl.visc).min())
        return {"sound": sound, "viscous": viscous}

    def stable_dt(self, state) -> float:
        """The largest stable time step of the fluid: the smaller of :meth:`step_limits`."""
        return min(self.step_limits(state).values())

    def stable_dt_cause(self, state) -> str:
        """The tightest of :meth:`step_limits`, named (e.g. when a given solver.dt above it is refused)."""
        limits = self.step_limits(state)
        name = min(limits, key=limits.get)
        return {"sound": f"sound-speed (CFL) limit {CFL:g} h / (c + |v|max), c = sqrt(stiffness + 4/3 shear "
                         "modulus / rho0)",
                "viscous": f"explicit viscous limit {VISCOUS_NUMBER:g} h^2 rho0 / viscosity"}[name]

    def _broken_limit(self, state) -> str:
        """What the unstable-run messages name as the cause: the step limit dt breaks, if any."""
        dt = state.dt
        limits = self.step_limits(state, moving=False)  # the velocities of a blown-up run say nothing
        broken = [name for name, limit in sorted(limits.items(), key=lambda kv: kv[1]) if dt > limit]
        if not broken:
            return (f"dt = {dt:g} is within the fluid's step limits (sound {limits['sound']:.3g}, viscous "
                    f"{limits['viscous']:.3g}); the fluid stiffness is too small for the attraction")
        what = {"sound": "the sound-speed (CFL) limit of the stiffness and shear modulus",
                "viscous": "the explicit viscous limit 0.0125 h^2 rho0 / viscosity"}
        tightest = limits[broken[0]]
        return (f"dt = {dt:g} exceeds " + " and ".join(f"{what[name]}, {limits[name]:.3g}" for name in broken)
                + f" (try solver.dt <= {tightest:.3g})")

    def check(self, state, frame):
        fl = self.model
        if fl.bad.any():
            raise SimulationUnstable(f"frame {frame}: fluid particles inverted (det F_e <= 0 at "
                                     f"{int(fl.bad.sum())} particles); {self._broken_limit(state)}")
        ratio = fl.rho / fl.rho0
        if ratio.max() > 3.0 or ratio.min() < 0.2:
            raise SimulationUnstable(f"frame {frame}: fluid density ratio left [0.2, 3] ({ratio.min():.3g}-"
                                     f"{ratio.max():.3g}); {self._broken_limit(state)}")

    def describe(self):
        fl = self.model
        return (f"fluid: {fl.n} particles (neighbourhoods across spheroids, Verlet table with a skin of "
                f"{SKIN_FRACTION:g} h; "
                f"{int(fl.free.sum())} with the free-surface pressure, {int(fl.cap.sum())} with the capped "
                "plastic law)")


__all__ = ["pack_cells", "pack_slots", "forward_neighbours", "mirror_pairs", "fluid_density", "fluid_state",
           "fluid_forces", "FluidModel", "FluidTerm", "bulk_stiffness"]
