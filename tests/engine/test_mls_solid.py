"""MLS elastic-plastic solid (paper §2.1; errata 3-6): exactness, invariances, energy, E and nu."""

import numpy as np
import pytest
from conftest import MLSBody, random_rotation

from spherofuse.forces.elastic import lame
from spherofuse.geometry import sample_sphere


def test_mls_gradient_exact_for_affine_fields(ball):
    # MLS reproduces linear fields exactly (the moment matrix is inverted exactly), including surface particles
    rng = np.random.default_rng(0)
    a = rng.normal(scale=0.2, size=(3, 3))
    t = rng.normal(size=3)
    x = ball.x0 + ball.x0 @ a.T + t
    f = ball.gradients(x)
    np.testing.assert_allclose(f, np.broadcast_to(np.eye(3) + a, f.shape), atol=1e-12)


def test_no_force_under_rigid_motion(ball):
    rng = np.random.default_rng(1)
    for _ in range(3):
        r = random_rotation(rng)
        x = ball.x0 @ r.T + rng.normal(size=3) * 5
        f = ball.forces(x)
        # rigid motion: F = R, E = 0, det F = 1 -> zero stress; residual is round-off of O(1e-15) E * area
        assert np.abs(f).max() < 1e-12
        assert np.allclose(ball.det_f, 1.0, atol=1e-12)


def test_internal_forces_sum_to_zero(ball):
    rng = np.random.default_rng(2)
    x = ball.x0 + rng.normal(scale=0.05, size=ball.x0.shape)
    f = ball.forces(x)
    scale = np.abs(f).max()
    assert scale > 1e-3  # a real deformation gives real forces
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12 * len(f) * scale)
    # angular momentum: forces from an objective energy exert no net torque
    torque = np.cross(x, f).sum(axis=0)
    np.testing.assert_allclose(torque, 0.0, atol=1e-11 * len(f) * scale)


def _relative_stretch(body, x):
    """e_ij = s_ij / |x_ij|, s_ij = (x'_ij - F_i x_ij) . x'_ij / |x'_ij| (forces.elastic docstring), in numpy;
    also returns the pair owners, the rest offsets and their unnormalised poly6 weights."""
    owner = np.repeat(np.arange(body.n), np.diff(body.start))
    rest = body.x0[body.index] - body.x0[owner]
    w = np.clip(1.0 - np.sum(rest**2, 1) / body.h[owner] ** 2, 0.0, None) ** 3
    cur = x[body.index] - x[owner]
    resid = cur - np.einsum("pab,pb->pa", body.gradients(x)[owner], rest)
    s = np.sum(resid * cur, 1) / np.linalg.norm(cur, axis=1)
    return s / np.linalg.norm(rest, axis=1), owner, rest, w


def _hourglass_energy(body, x):
    """U_hg = sum_i beta M_i v_i sum_j w_ij |x_ij|^2 (e_ij - q_ij)^2 / (2 sum_j w_ij |x_ij|^2) (forces.elastic
    docstring) at the body's plastic residuals q, in numpy.

    The weights without the poly6 normalisation, which cancels in the ratio (one h_i per owner).
    """
    e, owner, rest, w = _relative_stretch(body, x)
    rr = np.sum(rest**2, 1)
    total = np.bincount(owner, w * rr, body.n)
    modulus = body.lam + body.kv + 2.0 * body.mu
    return float(np.sum((body.beta * modulus * body.vol)[owner] * w * rr * (e - body.hg_plastic) ** 2
                        / (2.0 * total[owner])))


def _energy(body, x):
    """Discrete energy sum_i v_i [mu E:E + lambda/2 tr E^2 + k_v/2 (det F - 1)^2] + U_hg (no plasticity)."""
    g = body.gradients(x)
    e = 0.5 * (np.einsum("nki,nkj->nij", g, g) - np.eye(3))
    tr = np.trace(e, axis1=1, axis2=2)
    psi = body.mu * np.einsum("nij,nij->n", e, e) + 0.5 * body.lam * tr**2 + 0.5 * body.kv * (np.linalg.det(g) - 1) ** 2
    return float(np.sum(body.vol * psi)) + _hourglass_energy(body, x)


def _assert_minus_gradient(body, x, f, rng, h=1e-6):
    """f = -dU/dx by central differences of the body's energy at six random particles (all three components)."""
    for i in rng.choice(body.n, 6, replace=False):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += h
            xm[i, c] -= h
            numeric = -(_energy(body, xp) - _energy(body, xm)) / (2 * h)
            assert f[i, c] == pytest.approx(numeric, rel=1e-5, abs=1e-9)


def test_force_is_negative_energy_gradient(ball):
    # f = -dU/dx checked by central differences on a few coordinates of a finite deformation
    rng = np.random.default_rng(3)
    x = ball.x0 + rng.normal(scale=0.08, size=ball.x0.shape)
    f = ball.forces(x)
    _assert_minus_gradient(ball, x, f, rng)


def test_hourglass_force_vanishes_for_affine_motion(ball):
    # F_i is the exact fit of an affine field (test above), so every residual s_ij is round-off: no force, no energy
    rng = np.random.default_rng(4)
    a = rng.normal(scale=0.2, size=(3, 3))
    x = ball.x0 + ball.x0 @ a.T + rng.normal(size=3)
    # scale of a non-affine force and energy of the same amplitude: round-off is 1e-12 of the force
    scale = np.abs(ball.hourglass_only(ball.x0 + rng.normal(scale=0.2, size=ball.x0.shape))).max()
    energy_scale = ball.hg_energy.sum()
    f = ball.hourglass_only(x)
    assert np.abs(f).max() < 1e-12 * scale
    assert ball.hg_energy.sum() < 1e-24 * energy_scale  # quadratic in the round-off residual


def test_hourglass_conserves_momentum_and_angular_momentum(ball):
    rng = np.random.default_rng(5)
    x = ball.x0 + rng.normal(scale=0.05, size=ball.x0.shape)
    f = ball.hourglass_only(x)
    scale = np.abs(f).max()
    assert scale > 1e-3 and ball.hg_energy.sum() > 0.0  # a non-affine displacement is resisted
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12 * len(f) * scale)
    # U_hg is objective (s_ij does not change under a rotation of x), so its exact gradient exerts no torque
    np.testing.assert_allclose(np.cross(x, f).sum(axis=0), 0.0, atol=1e-11 * len(f) * scale)
    r = random_rotation(rng)
    np.testing.assert_allclose(ball.hourglass_only(x @ r.T), f @ r.T, atol=1e-12 * scale)


def test_hourglass_off_is_the_plain_solid(ball):
    plain = MLSBody(ball.x0, youngs=2.0, poisson=0.4, kv=1.0, vol=ball.vol, hourglass=0.0)
    x = ball.x0 + np.random.default_rng(6).normal(scale=0.05, size=ball.x0.shape)
    f_plain = plain.forces(x)
    f_hg = ball.forces(x)
    # beta = 0 skips the kernels; beta > 0 adds exactly the hourglass forces to the plain solid's
    np.testing.assert_allclose(f_hg - f_plain, ball.hourglass_only(x), atol=1e-12 * np.abs(f_plain).max())
    assert np.abs(f_hg - f_plain).max() > 1e-3 * np.abs(f_plain).max()


def _plastic_ball(gamma1, gamma2):
    pts, _ = sample_sphere(1.0, 300)
    return MLSBody(pts, youngs=2.0, poisson=0.4, kv=1.0, gamma1=gamma1, gamma2=gamma2,
                   vol=np.full(len(pts), 4.0 / 3.0 * np.pi / len(pts)))


def test_hourglass_force_is_the_energy_gradient_at_fixed_plastic_residual():
    """With plastic residuals q_ij held (an elastic limit nothing reaches), the forces are still -dU/dx of the
    energy with (e_ij - q_ij)^2, sum to zero and exert no torque; an affine motion is now resisted (q is a
    non-affine rest shape)."""
    body = _plastic_ball(gamma1=1e6, gamma2=0.5)
    rng = np.random.default_rng(7)
    body.hg_plastic[:] = rng.normal(scale=0.05, size=body.hg_plastic.shape)
    held = body.hg_plastic.copy()
    x = body.x0 + rng.normal(scale=0.05, size=body.x0.shape)
    f = body.forces(x)
    np.testing.assert_array_equal(body.hg_plastic, held)  # below the elastic limit: no flow
    _assert_minus_gradient(body, x, f, rng)
    f_hg = body.hourglass_only(x)
    scale = np.abs(f_hg).max()
    np.testing.assert_allclose(f_hg.sum(axis=0), 0.0, atol=1e-12 * len(f) * scale)
    np.testing.assert_allclose(np.cross(x, f_hg).sum(axis=0), 0.0, atol=1e-11 * len(f) * scale)
    affine = body.x0 + body.x0 @ rng.normal(scale=0.1, size=(3, 3)).T
    assert np.abs(body.hourglass_only(affine)).max() > 1e-3 * scale


def test_plastic_residual_flows_only_past_the_elastic_limit_and_is_capped():
    """q_ij follows the particles' return mapping on e_ij where its owner particle yields in the step: nothing below
    gamma1; past it q += alpha (|e - q| - gamma1) sign(e - q), capped at |q| = gamma2; nothing where the owner did not
    yield, nor at all where plastic flow is off (gamma2 = 0)."""
    gamma1, gamma2 = 0.02, 0.05
    body = _plastic_ball(gamma1, gamma2)
    rng = np.random.default_rng(8)
    noise = rng.normal(size=body.x0.shape)
    e_unit = np.abs(_relative_stretch(body, body.x0 + 1e-3 * noise)[0]).max() / 1e-3
    small = body.x0 + 0.5 * gamma1 / e_unit * noise  # every |e_ij| about half the limit
    assert np.abs(_relative_stretch(body, small)[0]).max() < gamma1
    body.forces(small)
    assert not body.hg_plastic.any()
    big = body.x0 + 0.08 * noise
    e, owner = _relative_stretch(body, big)[:2]
    past = np.abs(e) > gamma1
    capped = np.abs(e) - gamma1 > gamma2
    assert past.mean() > 0.2 and capped.mean() > 0.05 and (past & ~capped).mean() > 0.05  # all three cases
    for alpha in (1.0, 0.3):  # the full return, then a creep fraction, each from q = 0
        body.hg_plastic[:] = 0.0
        body.alpha[:] = alpha
        body.forces(big)
        flowed = body.yielded[owner] == 1
        assert (past & flowed).mean() > 0.2  # (owners that did not yield: test_hourglass.py)
        expected = np.where(past & flowed, np.sign(e) * np.minimum(alpha * (np.abs(e) - gamma1), gamma2), 0.0)
        np.testing.assert_allclose(body.hg_plastic, expected, rtol=1e-9, atol=1e-14)
        if alpha == 1.0:  # the full return: the uncapped pairs end exactly at the elastic limit
            np.testing.assert_allclose(np.abs(body.hg_plastic).max(), gamma2, rtol=1e-12)
            free = past & ~capped & flowed
            np.testing.assert_allclose(np.abs(e - body.hg_plastic)[free], gamma1, rtol=1e-9)
    off = _plastic_ball(gamma1, 0.0)
    off.forces(big)
    assert not off.hg_plastic.any()


def _block(nx=13, ny=6, nz=6):
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    return g.astype(float)


@pytest.mark.parametrize("youngs,poisson", [(1.0, 0.3), (2.5, 0.45), (0.8, 0.0)])
def test_youngs_modulus_and_poisson_ratio_from_stretch(youngs, poisson):
    """Stretch a block by 0.1 % between grips that hold only the axial coordinate, relax, measure.

    The stress is the traction across the mid-plane through the interior columns (exact area a^2 per column
    for full neighbourhoods, checked in the affine state), the strains are read off the gauge section like an
    extensometer.  stress / axial strain must be E and -lateral / axial strain nu.  Tolerances: 3 % on E and
    0.012 on nu: a 6 x 6 section leaves the gauge columns two spacings from the free faces, whose one-sided
    neighbourhoods perturb the field by O(h / width) (measured without hourglass control: up to 2.2 % on E and
    0.007 on nu; with the default beta = 2: up to 0.4 % and 0.002).
    """
    x0 = _block()
    nx = int(x0[:, 0].max()) + 1
    body = MLSBody(x0, youngs=youngs, poisson=poisson, kv=0.0)
    strain = 1e-3
    length = nx - 1
    left = x0[:, 0] == 0
    right = x0[:, 0] == length
    x = x0.copy()
    x[:, 0] *= 1 + strain
    centre = x0[:, 1:].mean(0)
    x[:, 1:] = centre + (x0[:, 1:] - centre) * (1 - 0.25 * strain)  # a wrong guess of nu: relaxation finds it
    v = np.zeros_like(x)
    dt = 0.3
    for _ in range(4000):
        f = body.forces(x)
        v = 0.97 * v + dt * f / body.m[:, None]
        v[left | right, 0] = 0.0
        x += dt * v
    ny, nz = int(x0[:, 1].max()) + 1, int(x0[:, 2].max()) + 1
    body.forces(x)  # stresses of the relaxed state
    # interior columns: particles whose whole support (h ~ 1.7 a) lies inside the lateral faces
    core = np.all((x0[:, 1:] >= 2) & (x0[:, 1:] <= np.array([ny, nz]) - 3), axis=1)
    n_core_columns = len({(a, b) for a, b in x0[core, 1:]})
    stress = -_traction_across_cut(body, x0[:, 0] > length / 2, core)[0] / n_core_columns
    # extensometer on the gauge section: the ends near the grips strain less (one-sided MLS neighbourhoods)
    gauge = (np.abs(x0[:, 0] - length / 2) <= 2.0) & core
    axial = np.polyfit(x0[gauge, 0], x[gauge, 0], 1)[0] - 1.0
    lateral = np.polyfit(x0[gauge, 1] - centre[0], x[gauge, 1] - centre[0], 1)[0] - 1.0
    assert axial == pytest.approx(strain, rel=0.2)
    assert stress / axial == pytest.approx(youngs, rel=0.03)
    assert -lateral / axial == pytest.approx(poisson, abs=0.012)


def _traction_across_cut(body, right, owners):
    """Force that the particles left of a cut exert on those right of it, from the MLS energy terms.

    Element i (energy U_i) acts on the right set with -v_i P_i sum_{j in N(i), right} d_ij if i is left, and
    with +v_i P_i sum_{j in N(i), left} d_ij if i is right (the exact split of f = -dU/dx across the cut); the
    hourglass pair forces g_ij of the crossing pairs likewise.
    """
    counts = np.diff(body.start)
    owner = np.repeat(np.arange(body.n), counts)
    pv = body.pv.reshape(-1, 3, 3)
    # v_i P_i d_ij (pv holds dU_hg/dF too) plus the hourglass pair force at fixed F (on j: -g_ij, on i: +g_ij)
    contrib = np.einsum("pab,pb->pa", pv[owner], body.d) + body.hg_grad_rev[body.hg_rev_pos]  # pair order
    left_to_right = (~right[owner]) & right[body.index] & owners[owner]
    right_to_left = right[owner] & (~right[body.index]) & owners[owner]
    return -contrib[left_to_right].sum(0) + contrib[right_to_left].sum(0)


def test_lame_constants():
    lam, mu = lame(2.0, 0.25)
    assert mu == pytest.approx(0.8)
    assert lam == pytest.approx(0.8)


def test_plastic_flow_caps_strain_and_is_deviatoric():
    x0 = _block(6, 6, 6)
    body = MLSBody(x0, youngs=1.0, poisson=0.3, kv=0.0, gamma1=0.01, gamma2=0.05)
    shear = np.eye(3)
    shear[0, 1] = 0.2
    x = x0 @ shear.T
    body.forces(x)
    p = body.plastic.reshape(-1, 3, 3)
    norms = np.sqrt(np.einsum("nij,nij->n", p, p))
    assert norms.max() == pytest.approx(0.05, rel=1e-9)           # plastic limit gamma2
    np.testing.assert_allclose(np.trace(p, axis1=1, axis2=2), 0.0, atol=1e-12)  # deviatoric flow
    # a pure dilation has no deviatoric part: no plastic flow at all
    body2 = MLSBody(x0, youngs=1.0, poisson=0.3, kv=0.0, gamma1=0.01, gamma2=0.05)
    body2.forces(x0 * 1.05)
    assert np.abs(body2.plastic).max() < 1e-12
