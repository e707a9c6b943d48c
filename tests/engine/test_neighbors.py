"""Cell-list neighbours equal brute force (hypothesis on random clouds)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pair_sets import brute_force_pairs, csr_pairs

from spherofuse.neighbors import VerletList, neighbour_list


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 150), radius=st.floats(0.05, 1.5), spread=st.floats(0.1, 5.0), seed=st.integers(0, 2**31),
       flat=st.booleans(), cross=st.booleans())
def test_cell_list_equals_brute_force(n, radius, spread, seed, flat, cross):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-spread, spread, size=(n, 3))
    if flat:
        x[:, 2] *= 1e-3
    group = rng.integers(0, 3, n)
    start, index = neighbour_list(x, radius, group, cross_only=cross)
    assert csr_pairs(start, index) == brute_force_pairs(x, radius, group, cross_only=cross)
    # rows are sorted, so the order is deterministic
    for i in range(n):
        row = index[start[i]:start[i + 1]]
        assert np.all(np.diff(row) > 0)


def test_sparse_layout_keeps_cells_bounded():
    # two tiny clusters very far apart: the grid must not allocate (extent / radius)^3 cells
    rng = np.random.default_rng(1)
    x = np.vstack([rng.normal(size=(50, 3)) * 0.1, rng.normal(size=(50, 3)) * 0.1 + 1e4])
    start, index = neighbour_list(x, 0.05)
    assert csr_pairs(start, index) == brute_force_pairs(x, 0.05)


def test_verlet_list_contains_every_pair_within_cutoff():
    rng = np.random.default_rng(2)
    x = rng.uniform(0, 3, size=(200, 3))
    group = (x[:, 0] > 1.5).astype(np.int64)
    vl = VerletList(cutoff=0.4, skin=0.2, group=group, cross_only=True)
    vl.update(x)
    builds = vl.builds
    for _ in range(30):
        x = x + rng.normal(scale=0.01, size=x.shape)
        vl.update(x)
        listed = csr_pairs(vl.start, vl.index)
        assert brute_force_pairs(x, 0.4, group, cross_only=True) <= listed
    assert vl.builds < builds + 30  # the skin spares rebuilds


def test_bounding_box_is_numpys_min_and_max_nan_included():
    from spherofuse.neighbors import bounding_box

    x = np.random.default_rng(3).normal(size=(500, 3))
    lo, hi = bounding_box(x)
    np.testing.assert_array_equal(lo, x.min(axis=0))
    np.testing.assert_array_equal(hi, x.max(axis=0))
    x[7, 1] = np.nan  # a blown-up particle: that axis's bounds are NaN, as NumPy's
    lo, hi = bounding_box(x)
    assert np.isnan(lo[1]) and np.isnan(hi[1]) and np.isfinite(lo[[0, 2]]).all() and np.isfinite(hi[[0, 2]]).all()


def test_cross_list_of_two_pressed_bodies_misses_no_pair():
    """Two dense balls pressed together (a fused doublet), most cells holding one of them: the cross-group scan skips
    the particles whose 3x3x3 block of cells holds their own group alone, and still finds every cross pair."""
    rng = np.random.default_rng(4)
    a = rng.uniform(-1, 1, size=(4000, 3))
    a = a[np.linalg.norm(a, axis=1) < 1]
    x = np.vstack([a - [0.9, 0, 0], a + [0.9, 0, 0]])
    group = np.repeat([0, 1], len(a))
    start, index = neighbour_list(x, 0.15, group, cross_only=True)
    assert csr_pairs(start, index) == brute_force_pairs(x, 0.15, group, cross_only=True)
    assert 0 < np.count_nonzero(np.diff(start)) < len(x) // 4  # a thin contact layer has cross neighbours
