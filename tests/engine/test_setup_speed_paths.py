"""The fast set-up paths (issue 15) equal the straightforward ones they replace."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from spherofuse.forces.algebra import symmetric_eigen_extremes
from spherofuse.forces.elastic import force_weights, mls_weights, reverse_neighbourhoods
from spherofuse.geometry import _interior_count, _interior_lattice, rest_neighbourhoods, sample_sphere, support_radii
from spherofuse.neighbors import k_nearest_distances, neighbour_list_within


def _brute_within(x, radii, group):
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    keep = (d2 <= radii[:, None] ** 2) & (group[:, None] == group[None, :])
    np.fill_diagonal(keep, False)
    return [np.flatnonzero(row) for row in keep]


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 120), spread=st.floats(0.2, 4.0), seed=st.integers(0, 2**31))
def test_neighbour_list_within_equals_brute_force(n, spread, seed):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-spread, spread, size=(n, 3))
    radii = rng.uniform(0.05, 1.5, n)
    group = rng.integers(0, 2, n)
    start, index = neighbour_list_within(x, radii, group)
    expected = _brute_within(x, radii, group)
    for i in range(n):
        assert np.array_equal(index[start[i]:start[i + 1]], expected[i])


def test_rest_neighbourhoods_on_a_lattice_leave_out_the_ties_at_h():
    # the 15th neighbour (and the others at the same distance on the lattice) sit at h: left out
    pts, _ = sample_sphere(2.0, 800)
    h = support_radii(pts)
    group = np.zeros(len(pts), np.int64)
    start, index = rest_neighbourhoods(pts, h, group)
    expected = _brute_within(pts, h * (1.0 - 1e-12), group)
    for i in range(len(pts)):
        assert np.array_equal(index[start[i]:start[i + 1]], expected[i])
        assert len(expected[i]) < 15


@settings(max_examples=200, deadline=None)
@given(radius=st.floats(0.5, 8.0), fraction=st.floats(0.03, 0.9))
def test_lattice_count_equals_the_lattice(radius, fraction):
    spacing = radius * fraction
    assert _interior_count(radius, spacing) == len(_interior_lattice(radius, spacing))


def test_reverse_rows_and_force_weights():
    rng = np.random.default_rng(3)
    n = 60
    counts = rng.integers(0, 9, n)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    index = rng.integers(0, n, int(start[-1])).astype(np.int64)
    rev_start, rev_pair, rev_owner = reverse_neighbourhoods(start, index, n)
    order = np.argsort(index, kind="stable")  # the reference: a stable sort of the pair slots by neighbour
    assert np.array_equal(rev_pair, order)
    assert np.array_equal(rev_owner, np.repeat(np.arange(n), counts)[order])
    assert np.array_equal(rev_start, np.concatenate([[0], np.cumsum(np.bincount(index, minlength=n))]))
    d = rng.normal(size=(len(index), 3))
    dsum, d_rev = force_weights(start, d, rev_pair)
    assert np.array_equal(d_rev, d[rev_pair])
    for k in range(n):
        assert np.allclose(dsum[k], d[start[k]:start[k + 1]].sum(0), rtol=1e-14, atol=1e-14)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 400), k=st.integers(1, 20), shape=st.sampled_from(["box", "flat", "line", "duplicates",
                                                                            "cluster"]), seed=st.integers(0, 2**31))
def test_k_nearest_distances_are_the_k_d_trees(n, k, shape, seed):
    """The cell-list search returns cKDTree's distances bit for bit, whatever the layout (flat, collinear,
    repeated points, a tight cluster beside far outliers)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, size=(n, 3))
    if shape == "flat":
        x[:, 2] = 0.0
    elif shape == "line":
        x[:, 1:] = 0.0
    elif shape == "duplicates":
        x = np.repeat(x[: max(1, n // 3)], 3, axis=0)[:n]
    elif shape == "cluster":
        x *= 1e-3
        x[:3] *= 1e6
    k = min(k, len(x) - 1)
    expected = cKDTree(x).query(x, k + 1)[0][:, 1:]
    assert np.array_equal(k_nearest_distances(x, k), expected)


def test_support_radii_of_a_sphere_sampling_are_the_k_d_trees():
    from scipy.spatial import cKDTree

    pts = sample_sphere(3.0, 5000)[0]
    assert np.array_equal(support_radii(pts), cKDTree(pts).query(pts, 16)[0][:, 15])


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31), scale=st.floats(1e-6, 1e6), squash=st.floats(1e-9, 1.0))
def test_closed_form_eigen_extremes_match_lapack(seed, scale, squash):
    """The moment matrix's conditioning test (eigenvalue ratio 1e-4) uses a closed form: within 1e-7 |A| of LAPACK.

    The trigonometric solution is accurate to about eps |A| for separated eigenvalues and to about sqrt(eps) |A|
    where two coincide (arccos near +-1), far below the 1e-4 |A| that the test compares with.
    """
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    ev = scale * np.array([squash, rng.uniform(squash, 1.0), 1.0])
    a = (q * ev) @ q.T
    a = 0.5 * (a + a.T)
    lo, hi = symmetric_eigen_extremes(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2])
    ref = np.linalg.eigvalsh(a)
    tol = 1e-7 * abs(ref).max()
    assert abs(lo - ref[0]) <= tol and abs(hi - ref[2]) <= tol


def test_mls_weights_match_the_lapack_inverse():
    """d_ij = A_i^-1 x_ij w_ij with A_i inverted by cofactors equals the LAPACK inverse to rounding, and the
    singular (flat) neighbourhood is still reported."""
    from spherofuse.kernels import poly6_v

    pts = sample_sphere(2.0, 600)[0]
    h = support_radii(pts)
    start, index = rest_neighbourhoods(pts, h, np.zeros(len(pts), np.int64))
    d, bad = mls_weights(pts, h, start, index)
    assert len(bad) == 0
    for i in range(0, len(pts), 37):
        rows = slice(start[i], start[i + 1])
        r = pts[index[rows]] - pts[i]
        w = poly6_v(np.linalg.norm(r, axis=1), h[i])
        a = (r * w[:, None]).T @ r
        ref = (np.linalg.inv(a) @ r.T).T * w[:, None]
        assert np.allclose(d[rows], ref, rtol=1e-12, atol=1e-12 * abs(ref).max())
    flat = np.random.default_rng(0).uniform(-1, 1, (40, 3))
    flat[:, 2] = 0.0                                    # every neighbourhood in a plane: A_i singular
    hf = support_radii(flat)
    s2, i2 = rest_neighbourhoods(flat, hf, np.zeros(40, np.int64))
    assert len(mls_weights(flat, hf, s2, i2)[1]) == 40
