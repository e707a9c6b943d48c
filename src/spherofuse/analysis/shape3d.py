"""3D measures of a particle construct: length, width, neck, principal extents, volume and area.

The construct is the union of balls of radius ``r`` (the particle radius, by default half the median
nearest-neighbour spacing at rest) around the particles.  Its measures are exact for that union:

- axis: the line through the two spheroids' centres of mass;
- length: ``max(s_i) - min(s_i) + 2r`` along the axis;
- width: the largest caliper diameter of the particles projected on the plane perpendicular to the axis
  (convex hull, every pair of hull vertices), ``+ 2r``;
- neck: the deepest waist of the cross-section diameter profile ``w(s)``; the cross-section of the union at
  ``s`` is the union of discs of radius ``sqrt(r^2 - (s - s_i)^2)``, and its diameter is the largest caliper
  width over 180 directions (relative error below 2e-4).  Between two layers of particles ``L`` apart (the
  median nearest-neighbour spacing) this union pinches to nothing when ``r = L/2`` (balls that only touch), so
  the waist would be found in a lattice gap, not at the neck: at 100 particles per spheroid a true sin^2(theta)
  of 0.50 measured 0.29-0.32 and an exact lattice of touching spheroids measured contact 0.  The profile is
  therefore the largest ``w`` within ``+-(L/2 - r/2)`` along the axis (:func:`layer_window`): every point is
  then within ``r/2`` of a layer, where a ball's disc still has ``sqrt(1 - 1/4) = 0.87`` of its radius.  Where
  the balls overlap well (``r >= L``) the window is 0 and the profile is the exact one of the union.
  Measured against particle-filled truncated-sphere doublets (``validation/morphology/neck_resolution.md``).

Volume and area come from the run's surface mesh ``surfaces/construct_{frame:05d}.ply`` when it exists
(:func:`mesh_volume_area`), otherwise from an iso-surface of the particles' normalised kernel sum
(:func:`particle_volume_area`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..kernels import poly6_sq
from .profile import DEFAULT_THRESHOLDS, derived_measures, find_neck


@njit(cache=True, nogil=True)
def _section_diameters(s_sorted, y, z, radius, queries, cosd, sind):
    """Cross-section diameter of the union of balls at each query ``s`` (points sorted by ``s``)."""
    n = s_sorted.shape[0]
    m = cosd.shape[0]
    out = np.zeros(queries.shape[0])
    hi = np.empty(m)
    lo = np.empty(m)
    for q in range(queries.shape[0]):
        s = queries[q]
        # first index with s_i > s - r
        a, b = 0, n
        while a < b:
            mid = (a + b) // 2
            if s_sorted[mid] <= s - radius:
                a = mid + 1
            else:
                b = mid
        start = a
        for k in range(m):
            hi[k] = -1e300
            lo[k] = 1e300
        found = False
        i = start
        while i < n and s_sorted[i] < s + radius:
            ds = s_sorted[i] - s
            c2 = radius * radius - ds * ds
            if c2 > 0.0:
                c = np.sqrt(c2)
                found = True
                for k in range(m):
                    p = y[i] * cosd[k] + z[i] * sind[k]
                    if p + c > hi[k]:
                        hi[k] = p + c
                    if p - c < lo[k]:
                        lo[k] = p - c
            i += 1
        if found:
            best = 0.0
            for k in range(m):
                d = hi[k] - lo[k]
                if d > best:
                    best = d
            out[q] = best
    return out


def layer_window(spacing: float, radius: float) -> float:
    """Half-width along the axis of the running maximum that bridges the gaps between particle layers.

    Layers ``spacing`` apart leave a point at most ``spacing/2`` from a layer; a window of
    ``spacing/2 - radius/2`` brings it to ``radius/2`` of one, where the ball's disc keeps 0.87 of its radius.
    0 when the balls overlap enough (``radius >= spacing``).
    """
    return max(0.0, 0.5 * float(spacing) - 0.5 * float(radius))


def orthonormal_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``u`` to a right-handed orthonormal basis."""
    u = u / np.linalg.norm(u)
    helper = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(helper, u)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    return e1, e2


def planar_diameter(q: np.ndarray) -> float:
    """Largest distance between two of the 2D points ``q`` (via the convex hull)."""
    if len(q) < 2:
        return 0.0
    try:
        from scipy.spatial import ConvexHull
        h = q[ConvexHull(q).vertices] if len(q) >= 3 else q
    except Exception:   # degenerate (collinear) point sets
        h = q
    if len(h) > 3000:
        h = h[:: int(np.ceil(len(h) / 3000))]
    d2 = ((h[:, None, :] - h[None, :, :]) ** 2).sum(-1)
    return float(np.sqrt(d2.max()))


def principal_extents(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Extents (largest first) of the union of balls along the points' principal axes, and the axes (3, 3)."""
    c = points.mean(axis=0)
    x = points - c
    evals, evecs = np.linalg.eigh(x.T @ x)
    axes = evecs[:, np.argsort(evals)[::-1]].T
    proj = x @ axes.T
    ext = proj.max(axis=0) - proj.min(axis=0) + 2 * radius
    return ext, axes


def measure_pair(points: np.ndarray, labels: np.ndarray, radius: float, *, thresholds=DEFAULT_THRESHOLDS,
                 neck_tolerance: float = 0.01, n_directions: int = 180, spacing: float | None = None) -> dict:
    """3D doublet measures of the union of balls of two labelled particle groups (labels 0 and 1 here).

    Parameters
    ----------
    points : (N, 3) particle positions
    labels : (N,) which spheroid each particle belongs to (two distinct values)
    radius : particle (ball) radius
    thresholds, neck_tolerance : see :mod:`.profile`
    spacing : the particle layer spacing ``L`` that sets the profile's window (:func:`layer_window`); by
        default the median nearest-neighbour distance of ``points``

    Returns
    -------
    dict with length, width, contact, sin2_theta, fusion_angle_deg, aspect_ratio, fusion_class, and the axis
    """
    points = np.asarray(points, np.float64)
    ids = np.unique(labels)
    c1 = points[labels == ids[0]].mean(axis=0)
    c2 = points[labels == ids[-1]].mean(axis=0)
    u = c2 - c1
    if len(ids) < 2 or np.linalg.norm(u) < 1e-9 * max(radius, 1e-12):
        _, axes = principal_extents(points, radius)
        u = axes[0]
    u = u / np.linalg.norm(u)
    e1, e2 = orthonormal_basis(u)
    s = points @ u
    y, z = points @ e1, points @ e2
    length = float(s.max() - s.min() + 2 * radius)
    width = planar_diameter(np.column_stack([y, z])) + 2 * radius
    order = np.argsort(s)
    ss, yy, zz = s[order].copy(), y[order].copy(), z[order].copy()
    ang = np.linspace(0.0, np.pi, n_directions, endpoint=False)
    cosd, sind = np.cos(ang), np.sin(ang)

    if spacing is None:
        from scipy.spatial import cKDTree

        d, _ = cKDTree(points).query(points, k=2) if len(points) > 1 else (np.zeros((1, 2)), None)
        spacing = float(np.median(d[:, 1]))
    window = layer_window(spacing, radius)
    offsets = np.linspace(-window, window, 9) if window > 0 else np.zeros(1)

    def profile(q):
        # the largest section within +-window: the neck, not a gap between two layers of particles
        q = np.ascontiguousarray(q, np.float64)
        shifted = np.ascontiguousarray((q[:, None] + offsets[None, :]).ravel())
        w = _section_diameters(ss, yy, zz, float(radius), shifted, cosd, sind)
        return w.reshape(len(q), len(offsets)).max(axis=1)

    neck = find_neck(profile, float(ss[0] - radius), float(ss[-1] + radius), n_samples=400,
                     tolerance=neck_tolerance, refine=6)
    contact = neck.width if neck.has_waist else width
    out = {"length": length, "width": width, "contact": contact}
    out.update(derived_measures(length, width, contact, thresholds))
    out["axis"] = u
    out["centres"] = (c1, c2)
    return out


def mesh_volume_area(path) -> tuple[float, float]:
    """Enclosed volume and area of a triangle mesh file (PLY/OBJ/STL), read with trimesh."""
    import trimesh

    from ..errors import InputError
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:
        raise InputError(f"surface: {path} could not be read ({exc})") from None
    if len(mesh.faces) == 0:
        raise InputError(f"surface: {path} holds no triangles")
    from ..surface.mesh import volume_area

    vol, area = volume_area(mesh.vertices, mesh.faces)
    return abs(vol), area


@njit(cache=True, nogil=True)
def _scatter_poly6(points, lo, voxel, shape0, shape1, shape2, h):
    """Sum of poly6 kernels of support ``h`` centred on ``points``, on a regular grid (paper eq. 10)."""
    phi = np.zeros((shape0, shape1, shape2))
    reach = int(np.ceil(h / voxel))
    h2 = h * h
    for p in range(points.shape[0]):
        fx = (points[p, 0] - lo[0]) / voxel
        fy = (points[p, 1] - lo[1]) / voxel
        fz = (points[p, 2] - lo[2]) / voxel
        ix, iy, iz = int(np.floor(fx)), int(np.floor(fy)), int(np.floor(fz))
        for a in range(max(ix - reach, 0), min(ix + reach + 2, shape0)):
            dx = (a - fx) * voxel
            for b in range(max(iy - reach, 0), min(iy + reach + 2, shape1)):
                dy = (b - fy) * voxel
                for c in range(max(iz - reach, 0), min(iz + reach + 2, shape2)):
                    dz = (c - fz) * voxel
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 < h2:
                        phi[a, b, c] += poly6_sq(r2, h)
    return phi


def particle_volume_area(points: np.ndarray, spacing: float, *, volume_per_particle: float | None = None,
                         voxel: float | None = None, support: float | None = None, level: float = 0.5,
                         max_voxels: int = 1_000_000) -> tuple[float, float]:
    """Volume and area of the iso-surface of the particles' normalised kernel sum.

    ``phi(x) = v sum_i W(|x - x_i|, h)`` with the poly6 kernel ``W`` (support ``h`` = 1.8 x spacing, the
    measured best compromise between a bumpy surface and shrinkage on curved parts) and
    ``v`` the volume per particle, so that ``phi`` is 1 inside a filled region (the kernel integrates to 1).
    It is evaluated on a grid of ``voxel`` (spacing / 4) and contoured at ``level`` (1/2) by marching cubes:
    the surface lies about half a spacing beyond the outer particle layer, each particle owning its cell.
    No convex hull is used, so necks and concave parts are kept.

    Parameters
    ----------
    points : (N, 3) positions
    spacing : typical particle spacing (sets the kernel support and the grid)
    volume_per_particle : ``v``; by default ``spacing^3`` (a simple cubic lattice).  For a run it is the
        spheroids' initial volume divided by the number of particles.
    max_voxels : the voxel grows (x1.25 steps) until the grid has at most this many voxels
    """
    from skimage.measure import marching_cubes

    from ..surface.mesh import volume_area

    points = np.asarray(points, np.float64)
    h = support or 1.8 * spacing
    voxel = voxel or spacing / 4.0
    lo = points.min(axis=0) - h - 2 * voxel
    hi = points.max(axis=0) + h + 2 * voxel
    shape = np.ceil((hi - lo) / voxel).astype(int) + 1
    while np.prod(shape) > max_voxels:
        voxel *= 1.25
        shape = np.ceil((hi - lo) / voxel).astype(int) + 1
    phi = _scatter_poly6(points, lo, float(voxel), int(shape[0]), int(shape[1]), int(shape[2]), float(h))
    phi *= volume_per_particle or spacing ** 3
    if phi.max() <= level:
        return 0.0, 0.0
    verts, faces, _, _ = marching_cubes(phi, level, spacing=(voxel, voxel, voxel))
    vol, area = volume_area(verts, faces)
    return abs(vol), area
