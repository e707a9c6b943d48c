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
