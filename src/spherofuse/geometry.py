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

from .neighbors import k_nearest_distances, neighbour_list_within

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


def sample_pressed_half(a0: float, theta0: float, n: int, jitter: float = 0.0,
                        rng: np.random.Generator | None = None) -> tuple[np.ndarray, float]:
    """Exactly ``n`` points sampling one half of a doublet pressed to the sintering angle ``theta0`` (rad).

    The half is a ball of radius a = a0 (4 / ((1 + cos θ0)² (2 - cos θ0)))^(1/3) (the volume of a ball of radius
    ``a0``: :func:`spherofuse.analysis.sintering.cap_radius`) whose
    centre lies at x = a cos θ0, cut by the plane x = 0 (the neck, radius a sin θ0): the doublet of two such
    halves is the two-cap geometry the sintering angle is defined by. Sampled like
    :func:`sample_sphere`: a cubic lattice whose first plane lies half a spacing from the cut
    (the mirrored half's lies half a spacing beyond it, so the neck is interior tissue) and at least 0.8 spacing
    from one surface layer of Fibonacci points half a spacing below the curved surface (the distance to the
    layer's part beyond x = s/2, so that the neck disc is filled), with the spacing found
    by bisection so that the layer has about one point per spacing squared and the total is ``n``.  ``jitter``:
    a random displacement as a fraction of the spacing, as in :func:`sample_sphere` (x kept positive: mirrored
    through the cut).

    Returns the (n, 3) points (x > 0) and the spacing.
    """
    c0 = math.cos(theta0)
    a = a0 * (4.0 / ((1.0 + c0) ** 2 * (2.0 - c0))) ** (1.0 / 3.0)
    c = a * c0

    def lattice(s):
        shell = a - 0.5 * s
        rim = math.sqrt(max(shell * shell - (c - 0.5 * s) ** 2, 0.0))  # the surface layer's edge at x = s/2
        m = int(math.ceil((c + shell) / s)) + 1
        gx = 0.5 * s + np.arange(m) * s
        k = int(math.floor(shell / s)) + 1
        g = np.arange(-k, k + 1) * s
        pts = np.stack(np.meshgrid(gx, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
        rel = pts - np.array([c, 0.0, 0.0])
        dist = np.sqrt(np.einsum("ij,ij->i", rel, rel))
        radial = np.hypot(pts[:, 1], pts[:, 2])
        # distance to the surface layer, the part of the sphere of radius `shell` beyond x = s/2: along the
        # radius from the centre where that ray meets it, else to its edge circle (near the neck)
        on_cap = c + (pts[:, 0] - c) * shell / np.maximum(dist, 1e-300) >= 0.5 * s
        gap = np.where(on_cap, shell - dist, np.hypot(pts[:, 0] - 0.5 * s, radial - rim))
        return pts[(dist <= shell) & (gap >= 0.8 * s)]

    def cap_fraction(s):  # the part of the layer's sphere (radius a - s/2) beyond the plane x = s/2
        shell = a - 0.5 * s
        return min(1.0, max(0.0, 0.5 * (1.0 + (c - 0.5 * s) / shell)))

    def excess(s):
        shell = a - 0.5 * s
        return len(lattice(s)) + 4.0 * math.pi * shell * shell * cap_fraction(s) / (s * s) - n

    lo, hi = a * 1e-3, a
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if excess(mid) > 0:
            lo = mid
        else:
            hi = mid
    s = hi
    interior = lattice(s)
    n_surface = n - len(interior)
    if n_surface < 0:
        raise ValueError(f"sample_pressed_half: {n} particles are too few for the lattice")
    shell = a - 0.5 * s
    z_cut = (0.5 * s - c) / shell  # keep the Fibonacci points with z >= z_cut, then turn z into x
    guess = int(round(n_surface / max(cap_fraction(s), 1e-9)))
    for total in sorted(range(max(n_surface, guess - 400), guess + 400), key=lambda t: abs(t - guess)):
        u = fibonacci_sphere(total)
        kept = u[u[:, 2] >= z_cut]
        if len(kept) == n_surface:
            break
    else:
        raise ValueError(f"sample_pressed_half: no surface layer of exactly {n_surface} points")
    surface = np.column_stack([kept[:, 2], kept[:, 0], kept[:, 1]]) * shell + np.array([c, 0.0, 0.0])
    points = np.vstack([interior, surface])
    if jitter > 0:
        rng = rng or np.random.default_rng(0)
        points = points + rng.normal(scale=jitter * s, size=points.shape)
        points[:, 0] = np.abs(points[:, 0])
    return points, s


def support_and_spacing(points: np.ndarray, k: int = N_SUPPORT_NEIGHBOURS) -> tuple[np.ndarray, np.ndarray]:
    """:func:`support_radii` and :func:`nearest_spacing` of ``points`` from one nearest-neighbour search
    (:func:`spherofuse.neighbors.k_nearest_distances`: the k-d tree's distances from a Numba cell list)."""
    if len(points) <= k:
        raise ValueError(f"need more than {k} points to form neighbourhoods, got {len(points)}")
    d = k_nearest_distances(points, k)
    return d[:, k - 1].copy(), d[:, 0].copy()


def support_radii(points: np.ndarray, k: int = N_SUPPORT_NEIGHBOURS) -> np.ndarray:
    """Distance from each point to its ``k``-th nearest neighbour (errata 8)."""
    return support_and_spacing(points, k)[0]


def nearest_spacing(points: np.ndarray) -> np.ndarray:
    """Distance from each point to its nearest neighbour."""
    return k_nearest_distances(points, 1)[:, 0].copy()


def rest_neighbourhoods(points: np.ndarray, h: np.ndarray, group: np.ndarray):
    """Neighbours j != i of each particle within its support radius h_i and in the same group (spheroid).

    The radius is h_i (1 - 1e-12): the neighbour at exactly h_i (the 15th, whose kernel weight is zero) and
    those at the same distance up to rounding are left out.  One Numba cell-list pass
    (:func:`spherofuse.neighbors.neighbour_list_within`), no Python loop over particles.

    Returns CSR arrays ``(start, index)``: the neighbours of i are ``index[start[i]:start[i+1]]``, sorted.
    """
    return neighbour_list_within(points, np.asarray(h, np.float64) * (1.0 - 1e-12), group)
