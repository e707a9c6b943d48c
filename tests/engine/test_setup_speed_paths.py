"""The fast set-up paths (issue 15) equal the straightforward ones they replace."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from spherofuse.forces.elastic import force_weights, reverse_neighbourhoods
from spherofuse.geometry import _interior_count, _interior_lattice, rest_neighbourhoods, sample_sphere, support_radii
from spherofuse.neighbors import neighbour_list_within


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
