"""The plastic return mapping shared by the solid (:mod:`.elastic`) and the fluid (:mod:`.fluid`) models.

Algorithm 2, lines 25-29 (errata 6): with D the deviatoric part of the elastic strain and |D| its Frobenius norm,
flow starts above the elastic limit gamma1,

    E_p <- E_p + alpha (|D| - gamma1) / |D| D,      then scaled back to norm gamma2 if larger,

alpha = 1 being the full return of line 28 and alpha < 1 a creep (1 - exp(-dt / tau)).  Symmetric tensors are
passed as their six components (xx, yy, zz, xy, xz, yz); the functions are inlined into the callers' kernels.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def deviator(e00, e11, e22, e01, e02, e12):
    """Diagonal of the deviatoric part of a symmetric tensor and its Frobenius norm: (d00, d11, d22, |dev|)."""
    t3 = (e00 + e11 + e22) / 3.0
    d00 = e00 - t3
    d11 = e11 - t3
    d22 = e22 - t3
    return d00, d11, d22, math.sqrt(d00 * d00 + d11 * d11 + d22 * d22 + 2.0 * (e01 * e01 + e02 * e02 + e12 * e12))


@njit(cache=True, inline="always")
def plastic_return(p00, p11, p22, p01, p02, p12, d00, d11, d22, d01, d02, d12, dn, gamma1, gamma2, alpha):
    """The plastic strain after one return (call only where ``dn > gamma1``): E_p + alpha (|D| - gamma1)/|D| D,
    capped at norm ``gamma2`` (``math.inf``: no cap).  Returns its six components (xx, yy, zz, xy, xz, yz)."""
    s = alpha * (dn - gamma1) / dn
    q00 = p00 + s * d00
    q11 = p11 + s * d11
    q22 = p22 + s * d22
    q01 = p01 + s * d01
    q02 = p02 + s * d02
    q12 = p12 + s * d12
    qn = math.sqrt(q00 * q00 + q11 * q11 + q22 * q22 + 2.0 * (q01 * q01 + q02 * q02 + q12 * q12))
    if qn > gamma2:
        c = gamma2 / qn
        q00 *= c
        q11 *= c
        q22 *= c
        q01 *= c
        q02 *= c
        q12 *= c
    return q00, q11, q22, q01, q02, q12


__all__ = ["deviator", "plastic_return"]
