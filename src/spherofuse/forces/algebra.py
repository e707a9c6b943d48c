"""Closed-form algebra of symmetric 3x3 matrices for the Numba kernels (six entries in, scalars out).

The kernels accumulate moment matrices A = sum_j w_j x_j x_j^T entry by entry in registers; these helpers
invert and test them without building an array (``inline="always"``: the arithmetic is the caller's own).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def symmetric_cofactors(a00, a01, a02, a11, a12, a22):
    """Cofactors and determinant of the symmetric matrix [[a00, a01, a02], [., a11, a12], [., ., a22]].

    Returns ``(c00, c01, c02, c11, c12, c22, det)``; the inverse is ``c / det`` (symmetric too), and
    ``det = a00 c00 + a01 c01 + a02 c02`` (expansion along the first row).
    """
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return c00, c01, c02, c11, c12, c22, a00 * c00 + a01 * c01 + a02 * c02


@njit(cache=True)
def symmetric_eigen_extremes(a00, a01, a02, a11, a12, a22):
    """Smallest and largest eigenvalue of the symmetric matrix [[a00, a01, a02], [., a11, a12], [., ., a22]].

    Closed form (the trigonometric solution of the characteristic cubic): with q = tr(A) / 3,
    p^2 = |A - q I|_F^2 / 6 and r = det((A - q I) / p) / 2, the eigenvalues are q + 2 p cos(phi + 2 pi k / 3),
    phi = arccos(r) / 3.  Absolute error about eps |A| for separated eigenvalues and about sqrt(eps) |A| where
    two coincide (arccos near +-1): enough for a conditioning test at 1e-4.
    """
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
    if p2 <= 0.0:
        return q, q
    p = math.sqrt(p2 / 6.0)
    det_b = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02))
    r = min(1.0, max(-1.0, det_b / (2.0 * p * p * p)))
    phi = math.acos(r) / 3.0
    return q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0), q + 2.0 * p * math.cos(phi)
