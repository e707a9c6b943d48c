"""Lennard-Jones (eq. 9, errata 1), elastic collisions (eq. 12, errata 2) and the centre-of-mass pull."""

import math

import numpy as np
import pytest

from spherofuse.forces.pairwise import elastic_collisions, lennard_jones_forces, lj_force, lj_potential
from spherofuse.forces.pull import merged_distance, pull_forces
from spherofuse.neighbors import neighbour_list


def test_lj_force_is_minus_derivative_of_potential():
    eps, sigma = 0.7, 0.3
    r = np.linspace(0.8 * sigma, 3 * sigma, 200)
    h = 1e-7
    numeric = -(lj_potential(r + h, eps, sigma) - lj_potential(r - h, eps, sigma)) / (2 * h)
    np.testing.assert_allclose(lj_force(r, eps, sigma), numeric, rtol=1e-6)


def test_lj_zero_crossing_minimum_and_depth():
    eps, sigma = 0.25, 1.7
    assert lj_potential(sigma, eps, sigma) == pytest.approx(0.0, abs=1e-15)       # sigma is the zero crossing
    r_min = 2 ** (1 / 6) * sigma
    assert lj_force(r_min, eps, sigma) == pytest.approx(0.0, abs=1e-12)            # minimum at 2^(1/6) sigma
    assert lj_potential(r_min, eps, sigma) == pytest.approx(-eps, rel=1e-12)       # depth epsilon
    assert lj_force(0.95 * sigma, eps, sigma) > 0 > lj_force(1.5 * sigma, eps, sigma)  # repulsive, attractive


def test_lj_kernel_matches_analytic_pair_and_conserves_momentum():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 2, size=(120, 3))
    group = (x[:, 0] > 1).astype(np.int64)
    eps, sigma, rc = 0.01, 0.2, 0.5
    start, index = neighbour_list(x, rc, group, cross_only=True)
    f = np.zeros_like(x)
    energy = lennard_jones_forces(x, start, index, eps, sigma, rc, f)
    np.testing.assert_allclose(f.sum(0), 0.0, atol=1e-12 * np.abs(f).max())
    # brute-force reference
    ref = np.zeros_like(x)
    e_ref = 0.0
    for i in range(len(x)):
        for j in range(len(x)):
            if group[i] == group[j] or i == j:
                continue
            d = x[i] - x[j]
            r = np.linalg.norm(d)
            if r < rc:
                ref[i] += lj_force(r, eps, sigma) * d / r
                if i < j:
                    e_ref += lj_potential(r, eps, sigma) - lj_potential(rc, eps, sigma)
    np.testing.assert_allclose(f, ref, rtol=1e-10, atol=1e-14)
    assert energy == pytest.approx(e_ref, rel=1e-10)


def _two_particles(vi, vj, mi=1.0, mj=3.0):
    x = np.array([[0.0, 0.0, 0.0], [0.1, 0.02, -0.01]])
    v = np.array([vi, vj], dtype=float)
    m = np.array([mi, mj])
    start, index = neighbour_list(x, 0.5, np.array([0, 1]), cross_only=True)
    return x, v, m, start, index


def test_elastic_collision_conserves_momentum_and_energy():
    x, v, m, start, index = _two_particles([1.0, 0.2, 0.0], [-0.5, 0.0, 0.3])
    p0 = (m[:, None] * v).sum(0)
    e0 = 0.5 * (m * (v**2).sum(1)).sum()
    hits = elastic_collisions(x, v, m, start, index, 0.5)
    assert hits == 1
    np.testing.assert_allclose((m[:, None] * v).sum(0), p0, rtol=1e-14)
    assert 0.5 * (m * (v**2).sum(1)).sum() == pytest.approx(e0, rel=1e-14)
    # afterwards they separate along the line of centres
    assert np.dot(v[0] - v[1], x[0] - x[1]) > 0


def test_separating_pair_is_left_alone():
    x, v, m, start, index = _two_particles([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    v_before = v.copy()
    assert elastic_collisions(x, v, m, start, index, 0.5) == 0
    np.testing.assert_array_equal(v, v_before)


def test_pull_conserves_momentum_and_attracts():
    rng = np.random.default_rng(1)
    x = np.vstack([rng.normal(size=(40, 3)) * 0.3 - [1, 0, 0], rng.normal(size=(60, 3)) * 0.3 + [1, 0, 0],
                   rng.normal(size=(30, 3)) * 0.3 + [0, 2, 0]])
    group = np.repeat([0, 1, 2], [40, 60, 30]).astype(np.int64)
    m = rng.uniform(0.5, 1.5, len(x))
    f = np.zeros_like(x)
    energy = pull_forces(x, m, group, 3, 0.2, 0.5, f)
    # exact up to round-off: sums of 130 terms of size |f| in float64
    np.testing.assert_allclose(f.sum(0), 0.0, atol=1e-14 * len(x) * np.abs(f).max())
    assert energy < 0
    f0 = f[group == 0].sum(0)
    assert f0[0] > 0  # spheroid 0 is pulled toward +x (spheroid 1) and +y (spheroid 2)
    assert f0[1] > 0


def test_pull_range_limits_partners_and_keeps_momentum():
    rng = np.random.default_rng(2)
    centres = np.array([[0.0, 0, 0], [2.0, 0, 0], [10.0, 0, 0]])
    x = np.vstack([rng.normal(size=(30, 3)) * 0.3 + c for c in centres])
    group = np.repeat([0, 1, 2], 30).astype(np.int64)
    m = np.ones(len(x))
    f = np.zeros_like(x)
    pull_forces(x, m, group, 3, 0.2, 0.5, f, pull_range=4.0)
    assert np.all(f[group == 2] == 0.0)  # spheroid 2 is out of range of both others
    np.testing.assert_allclose(f.sum(0), 0.0, atol=1e-14 * len(x) * np.abs(f).max())
    full = np.zeros_like(x)
    pull_forces(x, m, group, 3, 0.2, 0.5, full)
    assert np.abs(full[group == 2]).max() > 0


def test_merged_distance_is_that_of_the_two_parts_of_one_ball():
    v = 4.0 / 3.0 * math.pi
    assert merged_distance(v, v) == pytest.approx(0.75 * 2.0 ** (1.0 / 3.0), rel=1e-12)  # two hemispheres
    # unequal: cut a ball of volume 9 v by a plane into parts 8 v and v; their centroids by quadrature
    r = 9.0 ** (1.0 / 3.0)
    z = np.linspace(-r, r, 200001)
    area = math.pi * (r * r - z * z)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (area[1:] + area[:-1]) * np.diff(z))])
    k = int(np.searchsorted(cum, 8.0 * v))
    lower, upper = slice(0, k + 1), slice(k, None)
    centroid = [np.trapezoid(z[s] * area[s], z[s]) / np.trapezoid(area[s], z[s]) for s in (lower, upper)]
    assert merged_distance(8.0 * v, v) == pytest.approx(centroid[1] - centroid[0], rel=1e-4)
    assert merged_distance(v, 8.0 * v) == pytest.approx(merged_distance(8.0 * v, v), rel=1e-12)


def test_pull_fades_out_at_the_merged_distance_and_keeps_momentum():
    rng = np.random.default_rng(4)
    blob = rng.normal(size=(30, 3)) * 0.3
    group = np.repeat([0, 1], 30).astype(np.int64)
    m = np.tile(rng.uniform(0.5, 1.5, 30), 2)  # the same masses: the centres lie exactly d apart
    merged = np.array([[0.0, 1.0], [1.0, 0.0]])

    def pull(d, fade):
        x = np.vstack([blob, blob + [d, 0.0, 0.0]])
        f = np.zeros_like(x)
        pull_forces(x, m, group, 2, 0.2, 0.5, f, merged=merged if fade else None)
        return f

    for d in (0.5, 0.99):  # centres within d_m: no pull at all
        assert np.all(pull(d, True) == 0.0)
    for d in (1.26, 2.0):  # from (1 + MERGE_BAND) d_m on: the full pull, bit for bit
        np.testing.assert_array_equal(pull(d, True), pull(d, False))
    f, full = pull(1.12, True), pull(1.12, False)
    np.testing.assert_allclose(f.sum(0), 0.0, atol=1e-14 * 60 * np.abs(f).max())
    assert 0.0 < np.abs(f).max() < np.abs(full).max()


def test_pull_over_several_work_items_per_spheroid_is_the_direct_sum():
    """Spheroids larger than one work item of the per-spheroid sums (integrate.GROUP_CHUNK particles): the pull
    and its reaction equal the direct NumPy sums of the module docstring's formula, with momentum conserved."""
    from spherofuse.integrate import GROUP_CHUNK

    rng = np.random.default_rng(7)
    sizes = [2 * GROUP_CHUNK + 123, GROUP_CHUNK + 1, 50]
    centres = np.array([[-1.5, 0.0, 0.0], [1.5, 0.0, 0.0], [0.0, 2.0, 0.0]])
    x = np.vstack([rng.normal(size=(k, 3)) * 0.4 + c for k, c in zip(sizes, centres, strict=True)])
    group = np.repeat(np.arange(3), sizes).astype(np.int64)
    m = rng.uniform(0.5, 1.5, len(x))
    g_strength, soft = 0.2, 0.5
    f = np.zeros_like(x)
    energy = pull_forces(x, m, group, 3, g_strength, soft, f)
    mass = np.bincount(group, m)
    c = np.stack([np.bincount(group, m * x[:, k]) for k in range(3)], axis=1) / mass[:, None]
    expected = np.zeros_like(x)
    expected_energy = 0.0
    for a in range(3):
        own = group == a
        for b in range(3):
            if b == a:
                continue
            d = c[b] - x[own]
            r2 = (d * d).sum(1) + soft ** 2
            pair = (g_strength * m[own] * mass[b] / r2 ** 1.5)[:, None] * d
            expected[own] += pair
            expected[group == b] -= (m[group == b] / mass[b])[:, None] * pair.sum(0)  # the reaction, shared
            expected_energy -= (g_strength * m[own] * mass[b] / np.sqrt(r2)).sum()
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_allclose(energy, expected_energy, rtol=1e-12)
    np.testing.assert_allclose(f.sum(0), 0.0, atol=1e-14 * len(x) * np.abs(f).max())
