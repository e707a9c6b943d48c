"""SPH smoothing kernels (paper eq. 10, 15, 17; errata 7), each normalised to integrate to 1 over its support.

Scalar Numba functions of the distance ``r`` and support radius ``h``; vectorised wrappers for NumPy callers
(``poly6_v`` etc., built on first use).
"""

from __future__ import annotations

import math

from numba import njit, vectorize

POLY6_NORM = 315.0 / (64.0 * math.pi)
SPIKY_NORM = 15.0 / math.pi
VISC_NORM = 15.0 / (2.0 * math.pi)


@njit(cache=True, inline="always")
def poly6_sq(r2: float, h: float) -> float:
    """Poly6 kernel, eq. (10), of the squared distance ``r2``: 315/(64 pi h^9) (h^2 - r^2)^3 for r < h, else 0."""
    q = h * h - r2
    if q <= 0.0:
        return 0.0
    return POLY6_NORM / h**9 * q * q * q


@njit(cache=True, inline="always")
def poly6(r: float, h: float) -> float:
    """Poly6 kernel, eq. (10): W = 315/(64 pi h^9) (h^2 - r^2)^3 for r <= h, else 0."""
    if r >= h:
        return 0.0
    return poly6_sq(r * r, h)


@njit(cache=True, inline="always")
def spiky(r: float, h: float) -> float:
    """Spiky kernel, eq. (15): W = 15/(pi h^6) (h - r)^3 for r <= h."""
    if r >= h:
        return 0.0
    q = h - r
    return SPIKY_NORM / h**6 * q * q * q


@njit(cache=True, inline="always")
def spiky_grad_scalar(r: float, h: float) -> float:
    """dW_spiky/dr = -45/(pi h^6) (h - r)^2 (errata 7); the gradient is this times r_hat."""
    if r >= h:
        return 0.0
    q = h - r
    return -3.0 * SPIKY_NORM / h**6 * q * q


@njit(cache=True, inline="always")
def viscosity(r: float, h: float) -> float:
    """Viscosity kernel, eq. (17): 15/(2 pi h^3) (-r^3/(2h^3) + r^2/h^2 + h/(2r) - 1) for 0 < r <= h."""
    if r >= h or r <= 0.0:
        return 0.0
    return VISC_NORM / h**3 * (-(r**3) / (2.0 * h**3) + r * r / (h * h) + h / (2.0 * r) - 1.0)


@njit(cache=True, inline="always")
def viscosity_laplacian(r: float, h: float) -> float:
    """Laplacian of the viscosity kernel: 45/(pi h^6) (h - r) (errata 7)."""
    if r >= h:
        return 0.0
    return 3.0 * SPIKY_NORM / h**6 * (h - r)


# Vectorised wrappers for NumPy callers (tests, notebooks), built on first use: building the five ufuncs, even
# from Numba's cache, costs about a second, which every process importing this module (each ``spherofuse``
# command) would otherwise pay for functions the engine never calls.
def _poly6_elementwise(r, h):
    return poly6(r, h)


def _spiky_elementwise(r, h):
    return spiky(r, h)


def _spiky_grad_elementwise(r, h):
    return spiky_grad_scalar(r, h)


def _viscosity_elementwise(r, h):
    return viscosity(r, h)


def _viscosity_laplacian_elementwise(r, h):
    return viscosity_laplacian(r, h)


_VECTORISED = {
    "poly6_v": (_poly6_elementwise, "poly6"),
    "spiky_v": (_spiky_elementwise, "spiky"),
    "spiky_grad_v": (_spiky_grad_elementwise, "spiky_grad_scalar"),
    "viscosity_v": (_viscosity_elementwise, "viscosity"),
    "viscosity_laplacian_v": (_viscosity_laplacian_elementwise, "viscosity_laplacian"),
}


def __getattr__(name: str):
    """``poly6_v``, ``spiky_v``, ``spiky_grad_v``, ``viscosity_v``, ``viscosity_laplacian_v``: NumPy ufuncs of
    ``(r, h)`` (float64) for the scalar kernels of the same name, compiled (or loaded from the cache) on first
    access."""
    if name not in _VECTORISED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    fn, scalar = _VECTORISED[name]
    ufunc = vectorize(["float64(float64, float64)"], cache=True)(fn)
    ufunc.__doc__ = f"Vectorised :func:`{scalar}`."
    globals()[name] = ufunc
    return ufunc
