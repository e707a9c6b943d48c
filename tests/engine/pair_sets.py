"""Reference pair sets for the neighbour-search tests (O(N^2), tests only)."""

import numpy as np


def brute_force_pairs(x: np.ndarray, radius: float, group=None, cross_only=False) -> set[tuple[int, int]]:
    """Reference O(N^2) pair set."""
    d = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    i, j = np.nonzero(d < radius)
    keep = i != j
    if cross_only and group is not None:
        keep &= np.asarray(group)[i] != np.asarray(group)[j]
    return {(int(a), int(b)) for a, b in zip(i[keep], j[keep], strict=True)}


def csr_pairs(start: np.ndarray, index: np.ndarray) -> set[tuple[int, int]]:
    """The pair set held by a CSR neighbour list."""
    counts = np.diff(start)
    rows = np.repeat(np.arange(len(counts)), counts)
    return {(int(a), int(b)) for a, b in zip(rows, index, strict=True)}
