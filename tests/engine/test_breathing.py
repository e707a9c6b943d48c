"""A free elastic sphere's breathing frequency against the analytic fundamental radial mode (issue 11).

The set-up and the fit are those of ``validation/breathing/validate_breathing.py`` (imported from there so
that the test and the validation cannot drift apart); ``validation/breathing/results.md`` has the measured
figures, why 1,600 particles missed without the hourglass control, and the control's effect.
"""

import importlib.util
import math
from pathlib import Path

import pytest

from spherofuse import Scenario
from spherofuse.forces.elastic import lame

SCRIPT = Path(__file__).resolve().parents[2] / "validation" / "breathing" / "validate_breathing.py"


def _module():
    spec = importlib.util.spec_from_file_location("validate_breathing", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_analytic_reference_is_the_traction_free_radial_mode():
    """The root x of (lambda' + 2 mu) x j0(x) = 4 mu j1(x): sigma_rr = 0 at r = R for u = j1(k r)."""
    vb = _module()
    lam, mu = lame(1.0, 0.45)
    m = lam + 1.4 + 2 * mu
    omega = vb.analytic_omega(1.0, 0.45, 1.4, 1.0, 1.0)
    x = omega / math.sqrt(m)
    j0, j1 = math.sin(x) / x, math.sin(x) / x**2 - math.cos(x) / x
    dj1 = j0 - 2 * j1 / x                                       # j1'(x)
    # radial stress of u = j1(k r): (lambda' + 2 mu) u' + 2 lambda' u / r, zero at the surface
    assert abs(m * dj1 + 2 * (lam + 1.4) * j1 / x) < 1e-9
    assert 0.0 < x < math.pi                                     # the fundamental (first) root


@pytest.mark.parametrize("count", [400, 1600])
def test_breathing_frequency_within_10_percent(count):
    """Measured with the default hourglass control (beta = 2): +2.70 % at 400, +2.35 % at 1,600 particles (without
    it +6.6 % and +10.8 %: validation/breathing/results.md)."""
    vb = _module()
    mat = Scenario.default().materials["cells"]
    omega = vb.analytic_omega(mat["youngs_modulus"], mat["poisson_ratio"], mat["volume_constant"],
                              mat["rest_density"], 1.0)
    lam, mu = lame(mat["youngs_modulus"], mat["poisson_ratio"])
    c_long = math.sqrt((lam + mat["volume_constant"] + 2 * mu) / mat["rest_density"])
    _, _, measured, _, _ = vb.breathe(count, "neo_hookean", 6.0, omega, c_long)
    assert abs(measured / omega - 1.0) < 0.10, measured / omega - 1.0
