"""Neighbour search: the engine's one uniform-grid cell list in Numba, and a Verlet pair list with a skin.

:func:`grid_shape` and :func:`bin_into_cells` are the grid (also used by the fluid model's per-step search,
:mod:`spherofuse.forces.fluid`, with variable support radii and :func:`dilate_max`).

The cell list bins particles into cubic cells at least as large as the search radius (counting sort), then
each particle scans the 27 surrounding cells in parallel: O(N) per build, no O(N^2) loop anywhere.  The result
is a full CSR neighbour list (each pair appears in both particles' rows), so force loops can gather without
atomics and stay deterministic.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .jit import parallel_kernel


@njit(cache=True)
def bin_into_cells(x, lo, cell, dims):
    """Uniform-grid cell list: stable counting sort of the particles by cell (O(N), deterministic).

    Cells are numbered (cx * ny + cy) * nz + cz.  Returns ``cxyz`` (N, 3) each particle's cell coordinates,
    ``cid`` (N,) its cell number, ``cstart`` (ncell + 1,) and ``order`` (N,): the particles of cell c are
    ``order[cstart[c]:cstart[c+1]]``, in increasing index.
    """
    n = x.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    cid = np.empty(n, np.int64)
    cxyz = np.empty((n, 3), np.int64)
    for i in range(n):
        cx = min(max(int((x[i, 0] - lo[0]) / cell), 0), nx - 1)
        cy = min(max(int((x[i, 1] - lo[1]) / cell), 0), ny - 1)
        cz = min(max(int((x[i, 2] - lo[2]) / cell), 0), nz - 1)
        cxyz[i, 0] = cx
        cxyz[i, 1] = cy
        cxyz[i, 2] = cz
        cid[i] = (cx * ny + cy) * nz + cz
    ncell = nx * ny * nz
    cstart = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        cstart[cid[i] + 1] += 1
    for c in range(ncell):
        cstart[c + 1] += cstart[c]
    fill = cstart[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):  # stable counting sort: deterministic order
        c = cid[i]
        order[fill[c]] = i
        fill[c] += 1
    return cxyz, cid, cstart, order


@njit(cache=True)
def _group_ranges(group, cid, ncell):
    """Smallest and largest group label in each cell: lets a cross-group search skip cells holding one group."""
    gmin = np.full(ncell, np.iinfo(np.int64).max)
    gmax = np.full(ncell, np.iinfo(np.int64).min)
    for i in range(group.shape[0]):
        c = cid[i]
        gmin[c] = min(gmin[c], group[i])
        gmax[c] = max(gmax[c], group[i])
    return gmin, gmax


@njit(cache=True)
def bounding_box(x):
    """Per-axis minimum and maximum of the rows of ``x`` (N, 3), N >= 1, in one pass; a NaN coordinate makes
    that axis's bounds NaN, as NumPy's min and max do (whose reductions over the short axis took 1.2 ms each at
    20,000 particles, a third of a pair-list build)."""
    lo = x[0].copy()
    hi = x[0].copy()
    for i in range(1, x.shape[0]):
        for c in range(3):
            v = x[i, c]
            if v < lo[c] or v != v:
                lo[c] = v
            if v > hi[c] or v != v:
                hi[c] = v
    return lo, hi


@njit(cache=True)
def _block_group_ranges(gmin, gmax, dims):
    """Smallest and largest group label over each cell's 3 x 3 x 3 block (separable min and max filters): a
    particle whose block holds its own group alone has no cross-group neighbour, and its scan is skipped."""
    sizes = (dims[0], dims[1], dims[2])
    strides = (dims[1] * dims[2], dims[2], 1)  # cells are numbered (cx * ny + cy) * nz + cz
    lo, hi = gmin.copy(), gmax.copy()
    for axis in range(3):
        src_lo, src_hi = lo.copy(), hi.copy()
        step, size = strides[axis], sizes[axis]
        for c in range(lo.shape[0]):
            pos = (c // step) % size  # the cell's coordinate along this axis
            a, b = src_lo[c], src_hi[c]
            if pos > 0:
                a = min(a, src_lo[c - step])
                b = max(b, src_hi[c - step])
            if pos < size - 1:
                a = min(a, src_lo[c + step])
                b = max(b, src_hi[c + step])
            lo[c] = a
            hi[c] = b
    return lo, hi


def grid_shape(x: np.ndarray, cell: float, budget: int, fit_budget: bool = False):
    """Origin, cell size and cell counts of a grid of cubic cells of at least ``cell`` over ``x``'s bounding box.

    Cells grow (by 1.25 at a time) until there are at most ``budget`` of them, keeping memory linear in N for
    sparse layouts; ``fit_budget`` first jumps to the cell size that fills the budget exactly.
    Returns ``(lo, cell, dims)``.
    """
    lo, hi = bounding_box(np.ascontiguousarray(x, np.float64))
    lo -= 1e-9
    extent = np.maximum(hi - lo, 1e-12)
    if fit_budget and np.prod(np.ceil(extent / cell)) > budget:
        cell = max(cell, float((np.prod(extent) / budget) ** (1.0 / 3.0)) * 1.01)
    dims = np.maximum(np.ceil(extent / cell).astype(np.int64), 1)
    while np.prod(dims.astype(np.float64)) > budget:  # flat boxes; float: no int64 overflow for a runaway extent
        cell *= 1.25
        dims = np.maximum(np.ceil(extent / cell).astype(np.int64), 1)
    return lo, cell, dims


@njit(cache=True)
def dilate_max(hc, dims, k):
    """Max filter of half-width ``k`` cells over the grid (separable): hd[c] = max of hc over the
    (2k+1)^3 block around c.  A neighbour j of i (r < h_ij <= h_max) lies within k = ceil(h_max / cell) cells
    of i's cell, so h_j <= hd[cell of i] and the search reach (h_i + hd)/2 is safe."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    a = hc.copy()
    b = np.empty_like(hc)
    for ax in range(nx):  # along z
        for ay in range(ny):
            base = (ax * ny + ay) * nz
            for az in range(nz):
                m = 0.0
                for t in range(max(az - k, 0), min(az + k + 1, nz)):
                    m = max(m, a[base + t])
                b[base + az] = m
    for ax in range(nx):  # along y
        for az in range(nz):
            for ay in range(ny):
                m = 0.0
                for t in range(max(ay - k, 0), min(ay + k + 1, ny)):
                    m = max(m, b[(ax * ny + t) * nz + az])
                a[(ax * ny + ay) * nz + az] = m
    for ay in range(ny):  # along x
        for az in range(nz):
            for ax in range(nx):
                m = 0.0
                for t in range(max(ax - k, 0), min(ax + k + 1, nx)):
                    m = max(m, a[(t * ny + ay) * nz + az])
                b[(ax * ny + ay) * nz + az] = m
    return b


@parallel_kernel
def _scan(x, group, cross_only, cxyz, start, order, gmin, gmax, bmin, bmax, dims, r2, counts, out_start, out_index,
          fill):
    """Count (fill=False) or write (fill=True) the neighbours of every particle (``gmin``/``gmax``: each cell's
    group range, ``bmin``/``bmax``: its block's, :func:`_block_group_ranges`)."""
    n = x.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in prange(n):
        c = 0
        base = out_start[i] if fill else 0
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        gi = group[i]
        own = (cxyz[i, 0] * ny + cxyz[i, 1]) * nz + cxyz[i, 2]
        if cross_only and bmin[own] == gi and bmax[own] == gi:  # no other group within reach
            if not fill:
                counts[i] = 0
            continue
        for ax in range(max(cxyz[i, 0] - 1, 0), min(cxyz[i, 0] + 2, nx)):
            for ay in range(max(cxyz[i, 1] - 1, 0), min(cxyz[i, 1] + 2, ny)):
                for az in range(max(cxyz[i, 2] - 1, 0), min(cxyz[i, 2] + 2, nz)):
                    cell_index = (ax * ny + ay) * nz + az
                    if cross_only and gmin[cell_index] == gi and gmax[cell_index] == gi:
                        continue
                    for k in range(start[cell_index], start[cell_index + 1]):
                        j = order[k]
                        if j == i:
                            continue
                        if cross_only and group[j] == gi:
                            continue
                        d0 = x[j, 0] - xi0
                        d1 = x[j, 1] - xi1
                        d2 = x[j, 2] - xi2
                        if d0 * d0 + d1 * d1 + d2 * d2 < r2:
                            if fill:
                                out_index[base + c] = j
                            c += 1
        if not fill:
            counts[i] = c


@parallel_kernel
def _sort_rows(start, index):
    """Sort each CSR row in place: insertion sort for the short rows of neighbour lists, quicksort beyond."""
    for i in prange(start.shape[0] - 1):
        a, b = start[i], start[i + 1]
        if b - a > 32:
            index[a:b].sort()
            continue
        for p in range(a + 1, b):
            v = index[p]
            q = p
            while q > a and index[q - 1] > v:
                index[q] = index[q - 1]
                q -= 1
            index[q] = v


def neighbour_list(x: np.ndarray, radius: float, group: np.ndarray | None = None, cross_only: bool = False,
                   max_cells_per_particle: int = 8):
    """All pairs closer than ``radius`` by a uniform-grid cell list.

    Parameters
    ----------
    x : (N, 3) float64 positions
    radius : search radius
    group : (N,) int labels (spheroid ids); with ``cross_only`` only pairs of different groups are kept
    max_cells_per_particle : the cell size grows beyond ``radius`` when the bounding box would otherwise need
        more than this many cells per particle (sparse layouts), keeping memory linear in N

    Returns
    -------
    start : (N + 1,) int64 and index : (M,) int64, the neighbours of i being ``index[start[i]:start[i+1]]``
        in increasing order (every pair appears in both rows).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = x.shape[0]
    if group is None:
        group = np.zeros(n, np.int64)
    group = np.ascontiguousarray(group, dtype=np.int64)
    if n == 0:
        return np.zeros(1, np.int64), np.zeros(0, np.int64)
    lo, cell, dims = grid_shape(x, float(radius), max(max_cells_per_particle * n, 27), fit_budget=True)
    cxyz, cid, cstart, order = bin_into_cells(x, lo, cell, dims)
    gmin, gmax = _group_ranges(group, cid, len(cstart) - 1)
    bmin, bmax = _block_group_ranges(gmin, gmax, dims) if cross_only else (gmin, gmax)
    counts = np.zeros(n, np.int64)
    dummy = np.zeros(1, np.int64)
    r2 = float(radius) ** 2
    _scan(x, group, cross_only, cxyz, cstart, order, gmin, gmax, bmin, bmax, dims, r2, counts,
          np.zeros(n + 1, np.int64), dummy, False)
    start = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    index = np.empty(int(start[-1]), np.int64)
    _scan(x, group, cross_only, cxyz, cstart, order, gmin, gmax, bmin, bmax, dims, r2, counts, start, index, True)
    _sort_rows(start, index)
    return start, index


@parallel_kernel
def _scan_radii(x, radii, group, lo, cell, start, order, dims, rows, out_start, counts, out_index, fill):
    """The j != i of the same group with |x_j - x_i| <= radii[i] for each i in ``rows``, scanning the cells that
    overlap the cube of half-side radii[i] around x_i: ``fill`` 0 counts them (``counts``), 1 writes them at
    ``out_start`` into ``out_index``, 2 counts them and writes the first ``cap`` of row i at ``i * cap`` (one
    pass for the rows that fit)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    cap = out_start.shape[0] if fill == 2 else 0
    for t in prange(rows.shape[0]):
        i = rows[t]
        c = 0
        base = out_start[i] if fill == 1 else i * cap
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        gi = group[i]
        ri = radii[i]
        ri2 = ri * ri
        bx0 = max(int((xi0 - ri - lo[0]) / cell), 0)
        bx1 = min(int((xi0 + ri - lo[0]) / cell), nx - 1)
        by0 = max(int((xi1 - ri - lo[1]) / cell), 0)
        by1 = min(int((xi1 + ri - lo[1]) / cell), ny - 1)
        bz0 = max(int((xi2 - ri - lo[2]) / cell), 0)
        bz1 = min(int((xi2 + ri - lo[2]) / cell), nz - 1)
        for ax in range(bx0, bx1 + 1):
            for ay in range(by0, by1 + 1):
                row = (ax * ny + ay) * nz  # cells (ax, ay, bz0..bz1) are consecutive: one contiguous range
                for k in range(start[row + bz0], start[row + bz1 + 1]):
                    j = order[k]
                    if j == i or group[j] != gi:
                        continue
                    d0 = x[j, 0] - xi0
                    d1 = x[j, 1] - xi1
                    d2 = x[j, 2] - xi2
                    if d0 * d0 + d1 * d1 + d2 * d2 <= ri2:
                        if fill == 1 or c < cap:
                            out_index[base + c] = j
                        c += 1
        if fill != 1:
            counts[i] = c


@parallel_kernel
def _gather_rows(buf, cap, start, index):
    """Copy row i of ``buf`` (rows of ``cap``) to the CSR index, for the rows that fit (the others are rescanned)."""
    for i in prange(start.shape[0] - 1):
        a = start[i]
        m = start[i + 1] - a
        if m <= cap:
            for c in range(m):
                index[a + c] = buf[i * cap + c]


#: Cell size of :func:`neighbour_list_within` as a fraction of the largest radius (each particle scans the
#: cells overlapping its own search cube, so smaller radii scan fewer cells)
WITHIN_CELL_FRACTION = 0.5
#: Row capacity of the one-pass build of :func:`neighbour_list_within` (rows beyond it: a counted second pass)
WITHIN_ROW_CAPACITY = 32


def neighbour_list_within(x: np.ndarray, radii: np.ndarray, group: np.ndarray):
    """The j != i of the same group within a per-particle radius of i (|x_j - x_i| <= ``radii[i]``).

    One uniform-grid cell list (the row of i is not symmetric: j may be in i's row and not i in j's).
    Returns CSR ``(start, index)``, each row in increasing order.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    radii = np.ascontiguousarray(radii, dtype=np.float64)
    group = np.ascontiguousarray(group, dtype=np.int64)
    n = x.shape[0]
    if n == 0:
        return np.zeros(1, np.int64), np.zeros(0, np.int64)
    lo, cell, dims = grid_shape(x, WITHIN_CELL_FRACTION * float(radii.max()), max(8 * n, 27), fit_budget=True)
    _, _, cstart, order = bin_into_cells(x, lo, cell, dims)
    counts = np.zeros(n, np.int64)
    start = np.zeros(n + 1, np.int64)
    # one pass into rows of WITHIN_ROW_CAPACITY (a rest neighbourhood has about 20), then the rows that overflow
    # it again, written straight into the CSR index
    cap = WITHIN_ROW_CAPACITY
    buf = np.empty(n * cap, np.int32 if n < np.iinfo(np.int32).max else np.int64)
    _scan_radii(x, radii, group, lo, cell, cstart, order, dims, np.arange(n), np.zeros(cap, np.int64), counts, buf,
                2)
    np.cumsum(counts, out=start[1:])
    index = np.empty(int(start[-1]), np.int64)
    _gather_rows(buf, cap, start, index)
    del buf
    over = np.flatnonzero(counts > cap)
    if len(over):
        _scan_radii(x, radii, group, lo, cell, cstart, order, dims, over, start, counts, index, 1)
    _sort_rows(start, index)
    return start, index


@parallel_kernel
def _knn_scan(x, lo, cell, dims, cstart, order, best):
    """Squared distances to the ``best.shape[1]`` nearest j != i of every particle, ascending, in ``best``.

    Cells are scanned in Chebyshev shells of growing radius r around i's cell; the search stops once the
    k-th distance so far is within the distance from x_i to the faces of the (2r + 1)^3 block scanned (no
    point outside it can be nearer) or the block covers the grid.  Exact, whatever the distribution.
    """
    n = x.shape[0]
    k = best.shape[1]
    nx, ny, nz = dims[0], dims[1], dims[2]
    for i in prange(n):
        xi0, xi1, xi2 = x[i, 0], x[i, 1], x[i, 2]
        cx = min(max(int((xi0 - lo[0]) / cell), 0), nx - 1)
        cy = min(max(int((xi1 - lo[1]) / cell), 0), ny - 1)
        cz = min(max(int((xi2 - lo[2]) / cell), 0), nz - 1)
        for m in range(k):
            best[i, m] = np.inf
        r = 0
        while True:
            for ax in range(max(cx - r, 0), min(cx + r, nx - 1) + 1):
                edge_x = ax == cx - r or ax == cx + r
                for ay in range(max(cy - r, 0), min(cy + r, ny - 1) + 1):
                    edge_y = edge_x or ay == cy - r or ay == cy + r
                    row = (ax * ny + ay) * nz
                    for az in range(max(cz - r, 0), min(cz + r, nz - 1) + 1):
                        # on the shell only: inner cells were scanned at smaller r
                        if not edge_y and az != cz - r and az != cz + r:
                            continue
                        c = row + az
                        for q in range(cstart[c], cstart[c + 1]):
                            j = order[q]
                            if j == i:
                                continue
                            d0 = x[j, 0] - xi0
                            d1 = x[j, 1] - xi1
                            d2 = x[j, 2] - xi2
                            dd = d0 * d0 + d1 * d1 + d2 * d2
                            if dd < best[i, k - 1]:
                                m = k - 1
                                while m > 0 and best[i, m - 1] > dd:
                                    best[i, m] = best[i, m - 1]
                                    m -= 1
                                best[i, m] = dd
            # nearest face of the scanned block (faces on the grid's boundary bound nothing: nothing beyond)
            reach = np.inf
            if cx - r > 0:
                reach = min(reach, xi0 - (lo[0] + (cx - r) * cell))
            if cx + r < nx - 1:
                reach = min(reach, lo[0] + (cx + r + 1) * cell - xi0)
            if cy - r > 0:
                reach = min(reach, xi1 - (lo[1] + (cy - r) * cell))
            if cy + r < ny - 1:
                reach = min(reach, lo[1] + (cy + r + 1) * cell - xi1)
            if cz - r > 0:
                reach = min(reach, xi2 - (lo[2] + (cz - r) * cell))
            if cz + r < nz - 1:
                reach = min(reach, lo[2] + (cz + r + 1) * cell - xi2)
            if reach == np.inf or best[i, k - 1] <= reach * reach:
                break
            r += 1


#: Largest number of points in one cell for which :func:`k_nearest_distances` keeps its grid
KNN_MAX_CELL_OCCUPANCY = 64
#: Points per cell of the bounding box in :func:`k_nearest_distances`
KNN_POINTS_PER_CELL = 2.0


def k_nearest_distances(x: np.ndarray, k: int) -> np.ndarray:
    """Distances from each point to its ``k`` nearest other points, ascending: ``(N, k)``.

    The same values as ``scipy.spatial.cKDTree(x).query(x, k + 1)[0][:, 1:]`` (the squared distance summed
    over x, y, z, then its square root), from one uniform-grid cell list: cells hold about two points, and
    each point scans shells of cells until no unscanned point can be nearer (:func:`_knn_scan`).
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    n = x.shape[0]
    if not 0 < k < n:
        raise ValueError(f"k_nearest_distances: need 0 < k < N points, got k = {k}, N = {n}")
    span = np.ptp(x, axis=0)
    if not np.all(np.isfinite(span)):
        raise ValueError("k_nearest_distances: positions must be finite")
    # the grid's box (grid_shape pads it by 1e-9); flat or linear sets get thin boxes, not empty ones
    extent = np.maximum(span + 1e-9, float(span.max()) * 1e-6)
    # about two points per cell of the bounding box (a sphere fills half its box: about four in the body)
    cell = float((np.prod(extent) * KNN_POINTS_PER_CELL / n) ** (1.0 / 3.0))
    lo, cell, dims = grid_shape(x, cell, max(int(2 * n / KNN_POINTS_PER_CELL), 27), fit_budget=True)
    _, _, cstart, order = bin_into_cells(x, lo, cell, dims)
    if np.diff(cstart).max() > KNN_MAX_CELL_OCCUPANCY:
        # strongly clustered points (a few far outliers stretch the box): the grid would scan whole clusters
        import numba
        from scipy.spatial import cKDTree

        return cKDTree(x).query(x, k=k + 1, workers=numba.get_num_threads())[0][:, 1:].copy()
    best = np.empty((n, k))
    _knn_scan(x, lo, cell, dims, cstart, order, best)
    return np.sqrt(best, out=best)


@parallel_kernel
def max_displacement_sq(x, x_ref):
    """Largest squared displacement since ``x_ref`` (decides when the Verlet list is rebuilt)."""
    n = x.shape[0]
    best = np.zeros(n)
    for i in prange(n):
        d0 = x[i, 0] - x_ref[i, 0]
        d1 = x[i, 1] - x_ref[i, 1]
        d2 = x[i, 2] - x_ref[i, 2]
        best[i] = d0 * d0 + d1 * d1 + d2 * d2
    return best.max() if n else 0.0


class VerletList:
    """Pairs within ``cutoff + skin``, rebuilt only when some particle has moved more than ``skin / 2``.

    Any pair closer than ``cutoff`` at the current positions is guaranteed to be in the list (triangle
    inequality), so forces with that cutoff computed from the list are exact.
    """

    def __init__(self, cutoff: float, skin: float, group: np.ndarray, cross_only: bool = True):
        self.cutoff = float(cutoff)
        self.skin = float(skin)
        self.group = np.ascontiguousarray(group, dtype=np.int64)
        self.cross_only = cross_only
        self.start = np.zeros(len(group) + 1, np.int64)
        self.index = np.zeros(0, np.int64)
        self.x_ref = None
        self.builds = 0

    def update(self, x: np.ndarray) -> bool:
        """Rebuild if needed; return True when the list was rebuilt."""
        if self.x_ref is not None and max_displacement_sq(x, self.x_ref) < (0.5 * self.skin) ** 2:
            return False
        self.start, self.index = neighbour_list(x, self.cutoff + self.skin, self.group, self.cross_only)
        self.x_ref = x.copy()
        self.builds += 1
        return True


__all__ = ["neighbour_list", "neighbour_list_within", "VerletList", "max_displacement_sq", "grid_shape",
           "bin_into_cells", "dilate_max"]
