"""Kernel normalisation and derivatives (paper eq. 10, 15, 17; errata 7)."""

import numpy as np
import pytest

from spherofuse.kernels import poly6_v, spiky_grad_v, spiky_v, viscosity_laplacian_v, viscosity_v


def radial_integral(kernel, h: float, n: int = 20001) -> float:
    """4 pi int_0^h W(r) r^2 dr by Simpson's rule (a quadrature check of normalisation)."""
    from scipy.integrate import simpson

    r = np.linspace(0.0, h, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = kernel(r, np.full_like(r, h))
    return float(4.0 * np.pi * simpson(w * r * r, x=r))


@pytest.mark.parametrize("kernel", [poly6_v, spiky_v, viscosity_v])
@pytest.mark.parametrize("h", [0.3, 1.0, 2.7])
def test_kernels_integrate_to_one(kernel, h):
    # Simpson on 20001 points: error far below 1e-6 for these polynomial kernels; the viscosity kernel's
    # h/(2r) singularity is integrable (times r^2) and handled by the quadrature to ~1e-6.
    assert radial_integral(kernel, h) == pytest.approx(1.0, abs=2e-6)


def test_kernels_vanish_outside_support():
    r = np.array([1.0, 1.5, 10.0])
    h = np.ones(3)
    for k in (poly6_v, spiky_v, viscosity_v, spiky_grad_v, viscosity_laplacian_v):
        assert np.all(k(r, h) == 0.0)


def test_spiky_gradient_is_derivative():
    h = 0.8
    r = np.linspace(0.05, 0.75, 50)
    eps = 1e-6
    numeric = (spiky_v(r + eps, np.full_like(r, h)) - spiky_v(r - eps, np.full_like(r, h))) / (2 * eps)
    np.testing.assert_allclose(spiky_grad_v(r, np.full_like(r, h)), numeric, rtol=1e-6)


def test_viscosity_laplacian_matches_kernel():
    # radial Laplacian W'' + 2 W'/r by central differences of eq. (17); errata 7 gives 45/(pi h^6)(h - r)
    h = 1.3
    r = np.linspace(0.1, 1.2, 40)
    e = 1e-4
    hh = np.full_like(r, h)
    w0, wp, wm = viscosity_v(r, hh), viscosity_v(r + e, hh), viscosity_v(r - e, hh)
    lap = (wp - 2 * w0 + wm) / e**2 + 2.0 / r * (wp - wm) / (2 * e)
    np.testing.assert_allclose(viscosity_laplacian_v(r, hh), lap, rtol=1e-5)


def test_vectorised_kernels_are_built_on_first_use():
    """Importing the kernels module builds none of the NumPy wrappers (about a second at every command's start);
    the first access builds one, and an unknown name is still an AttributeError."""
    import subprocess
    import sys

    code = ("import spherofuse.kernels as k; assert 'poly6_v' not in vars(k); import numpy as np; "
            "assert k.poly6_v(np.array([0.0]), 1.0)[0] == k.POLY6_NORM; assert 'poly6_v' in vars(k)\n"
            "try:\n    k.no_such_kernel\nexcept AttributeError:\n    pass\nelse:\n    raise SystemExit(1)")
    subprocess.run([sys.executable, "-c", code], check=True)
