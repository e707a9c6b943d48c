"""The exact decay time of a free viscous drop's shape modes (the tissue relaxation validation's reference)."""

import pytest

from spherofuse.analysis.drop_modes import affine_bound, decay_time


def test_l2_decay_time_is_nineteen_twentieths():
    """τ_2 = 19 η R / (20 γ): the Stokes solution (sympy by hand gave 20/19 for the rate) and the viscosity-ratio
    → ∞ limit of Taylor's and Rallison's small-deformation drop, (2λ+3)(19λ+16)/(40(λ+1)) η_m R/γ, λ η_m = η."""
    assert decay_time(2) == pytest.approx(19 / 20, rel=1e-6)
    lam = 1e7
    taylor = (2 * lam + 3) * (19 * lam + 16) / (40 * (lam + 1)) / lam
    assert decay_time(2) == pytest.approx(taylor, rel=1e-5)


def test_decay_time_obeys_the_minimum_dissipation_bound_and_falls_with_the_degree():
    """The Stokes flow dissipates least among flows with its surface velocity, so the affine one bounds τ_2; the
    quoted 3.8 η R / γ breaks the bound. Higher modes relax faster (l = 3, 4: 22/35, 17/36)."""
    assert decay_time(2) < affine_bound() < 3.8
    assert decay_time(3) == pytest.approx(22 / 35, rel=1e-6)
    assert decay_time(4) == pytest.approx(17 / 36, rel=1e-6)
    assert decay_time(2) > decay_time(3) > decay_time(4) > decay_time(5)


def test_degree_below_two_is_refused():
    with pytest.raises(ValueError, match="l >= 2"):
        decay_time(1)


def test_decay_time_matches_the_closed_form_for_every_degree():
    """τ_l = 2 (2l² + 4l + 3) / (l (l + 2)(2l + 1)) η R / γ (an independent derivation by a reviewer); 1e-5: the
    nested central differences of a degree-l polynomial field lose ~2e-6 at l = 5."""
    for degree in range(2, 7):
        closed = 2 * (2 * degree**2 + 4 * degree + 3) / (degree * (degree + 2) * (2 * degree + 1))
        assert decay_time(degree) == pytest.approx(closed, rel=1e-5)
