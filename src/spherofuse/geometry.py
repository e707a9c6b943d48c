"""Initial geometry: deterministic, quasi-uniform sampling of spheres and rest neighbourhoods.

Each sphere is sampled by a cubic lattice clipped to an inner ball plus one surface layer of Fibonacci-sphere
points half a spacing below the surface, with the spacing chosen so that the count is exactly the requested
number of particles and the surface layer has about one point per spacing squared of area.  Masses are equal
and sum to rho0 x (4/3) pi R^3.  The support radius of each particle is its distance to the 15th nearest
neighbour at rest (paper §2.3, errata 8), then kept.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from .neighbors import neighbour_list_within

N_SUPPORT_NEIGHBOURS = 15


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` quasi-uniform unit vectors (golden-angle spiral), shape (n, 3)."""
    if n <= 0:
        return np.zeros((0, 3))
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _lattice_extent(radius: float, spacing: float):
    """Half-width m (in spacings) and squared radius bound of the interior lattice, or None when it is empty."""
    shell = radius - 0.5 * spacing
    limit = shell - 0.8 * spacing
    if limit < 0:
        return None
    return int(math.floor(limit / spacing)) + 1, limit * limit + 1e-12


def _interior_lattice(radius: float, spacing: float) -> np.ndarray:
    """Cubic-lattice points (through the centre) at least 0.8 spacing inside the surface layer."""
    extent = _lattice_extent(radius, spacing)
    if extent is None:
        return np.zeros((0, 3))
    m, bound = extent
    g = np.arange(-m, m + 1) * spacing
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    return pts[np.einsum("ij,ij->i", pts, pts) <= bound]


@njit(cache=True)
def _count_lattice(m, spacing, bound):
    """How many points :func:`_interior_lattice` keeps, without building them (the same products and sums,
    (x x + y y) + z z, so the same count to the last rounding)."""
    count = 0
    for a in range(-m, m + 1):
        x = a * spacing
        for b in range(-m, m + 1):
            y = b * spacing
            xy = x * x + y * y
            for c in range(-m, m + 1):
                z = c * spacing
                if xy + z * z <= bound:
                    count += 1
    return count


def _interior_count(radius: float, spacing: float) -> int:
    extent = _lattice_extent(radius, spacing)
    return 0 if extent is None else int(_count_lattice(extent[0], float(spacing), extent[1]))


def sample_sphere(radius: float, n: int, jitter: float = 0.0, rng: np.random.Generator | None = None):
    """Sample a ball of ``radius`` centred at the origin with exactly ``n`` particles.

    Returns
    -------
    points : (n, 3) ndarray
    spacing : float, the lattice spacing used
    """
    target = float(n)

    def excess(s):
        shell = radius - 0.5 * s
        return _interior_count(radius, s) + 4.0 * math.pi * shell * shell / (s * s) - target

    lo, hi = radius * 1e-3, 2.0 * radius
    for _ in range(80):  # bisection: excess decreases with the spacing (up to lattice steps)
        mid = 0.5 * (lo + hi)
        if excess(mid) > 0:
            lo = mid
        else:
            hi = mid
    spacing = hi
    interior = _interior_lattice(radius, spacing)
    n_surface = n - len(interior)
    if n_surface < 0:  # lattice step overshoot: drop the outermost interior points
        order = np.argsort(np.einsum("ij,ij->i", interior, interior), kind="stable")
        interior = interior[order[:n]]
        n_surface = 0
    surface = fibonacci_sphere(n_surface) * (radius - 0.5 * spacing)
    points = np.vstack([interior, surface])
    if jitter > 0:
        rng = rng or np.random.default_rng(0)
        points = points + rng.normal(scale=jitter * spacing, size=points.shape)
    return points, spacing


def _workers() -> int:
    """Threads for the k-d tree queries: Numba's thread count (``solver.threads`` / NUMBA_NUM_THREADS)."""
    import numba

    return max(1, int(numba.get_num_threads()))


def support_and_spacing(points: np.ndarray, k: int = N_SUPPORT_NEIGHBOURS) -> tuple[np.ndarray, np.ndarray]:
    """:func:`support_radii` and :func:`nearest_spacing` of ``points`` from one k-d tree query."""
    if len(points) <= k:
        raise ValueError(f"need more than {k} points to form neighbourhoods, got {len(points)}")
    d, _ = cKDTree(points).query(points, k=k + 1, workers=_workers())
    return d[:, k].copy(), d[:, 1].copy()


def support_radii(points: np.ndarray, k: int = N_SUPPORT_NEIGHBOURS) -> np.ndarray:
    """Distance from each point to its ``k``-th nearest neighbour (errata 8)."""
    return support_and_spacing(points, k)[0]


def nearest_spacing(points: np.ndarray) -> np.ndarray:
    """Distance from each point to its nearest neighbour."""
    d, _ = cKDTree(points).query(points, k=2, workers=_workers())
    return d[:, 1].copy()


def rest_neighbourhoods(points: np.ndarray, h: np.ndarray, group: np.ndarray):
    """Neighbours j != i of each particle within its support radius h_i and in the same group (spheroid).

    The radius is h_i (1 - 1e-12): the neighbour at exactly h_i (the 15th, whose kernel weight is zero) and
    those at the same distance up to rounding are left out.  One Numba cell-list pass
    (:func:`spherofuse.neighbors.neighbour_list_within`), no Python loop over particles.

    Returns CSR arrays ``(start, index)``: the neighbours of i are ``index[start[i]:start[i+1]]``, sorted.
    """
    return neighbour_list_within(points, np.asarray(h, np.float64) * (1.0 - 1e-12), group)
