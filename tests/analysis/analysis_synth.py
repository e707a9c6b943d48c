"""Synthetic doublets with known geometry, for the accuracy tests, the validation and the benchmarks (not installed).

A truncated-sphere doublet is the union of two balls of radius ``a`` whose centres are ``2 a cos(theta)``
apart (half-angle ``theta``).  Its length is 2a(1 + cos theta), its width 2a (theta <= 90 deg), its contact
(neck) length 2a sin theta (errata 9), its volume ``2 (4/3 pi a^3) - 2 pi h^2 (3a - h) / 3`` and its area
``2 (4 pi a^2) - 4 pi a h`` with cap height ``h = a (1 - cos theta)``.
"""

from __future__ import annotations

import numpy as np


def truth(a: float, theta_deg: float) -> dict:
    """Exact measures of a truncated-sphere doublet of radius ``a`` and half-angle ``theta_deg``."""
    th = np.radians(theta_deg)
    h = a * (1 - np.cos(th))
    return {
        "length": 2 * a * (1 + np.cos(th)),
        "width": 2 * a,
        "contact": 2 * a * np.sin(th),
        "sin2_theta": np.sin(th) ** 2,
        "volume": 2 * (4 / 3 * np.pi * a ** 3) - 2 * np.pi * h ** 2 * (3 * a - h) / 3,
        "area": 2 * 4 * np.pi * a ** 2 - 2 * 2 * np.pi * a * h,
    }


def fibonacci_sphere(n: int) -> np.ndarray:
    """``n`` nearly evenly spaced unit vectors."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    g = np.pi * (3 - np.sqrt(5)) * i
    return np.column_stack([np.cos(g) * np.sin(phi), np.sin(g) * np.sin(phi), np.cos(phi)])


def doublet_ball_cloud(a: float, theta_deg: float, ball_radius: float, spacing: float,
                       interior_spacing: float | None = None, axis=(1.0, 0.0, 0.0)):
    """Particles whose union of balls (radius ``ball_radius``) is exactly the truncated-sphere doublet.

    The union of balls of radius r centred on the surface of a ball of radius ``a - r`` is the ball of radius
    ``a`` less an inner core, so particles on the two eroded spheres (Fibonacci points ``spacing`` apart) plus
    a coarse interior lattice give the doublet's union of balls, up to scallops of depth about
    ``spacing^2 / (8 r)`` between surface particles.

    Returns
    -------
    points : (N, 3) ndarray
    labels : (N,) int ndarray, 0 and 1 for the two spheroids
    """
    th = np.radians(theta_deg)
    ax = np.asarray(axis, float)
    ax /= np.linalg.norm(ax)
    rs = a - ball_radius
    n = max(50, int(4 * np.pi * rs ** 2 / spacing ** 2))
    shell = fibonacci_sphere(n) * rs
    pts, labs = [], []
    isp = interior_spacing or 3 * ball_radius
    g = np.arange(-rs, rs + 1e-9, isp)
    G = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    G = G[np.linalg.norm(G, axis=1) < rs - 0.5 * ball_radius]
    for k, sign in enumerate((-1.0, 1.0)):
        c = sign * a * np.cos(th) * ax
        p = np.concatenate([shell, G]) + c
        pts.append(p)
        labs.append(np.full(len(p), k))
    return np.concatenate(pts), np.concatenate(labs)


def doublet_lattice(a: float, theta_deg: float, spacing: float, jitter: float = 0.0, seed: int = 0):
    """A simple-cubic lattice of particles ``spacing`` apart filling the doublet (centres inside a ball).

    Each particle owns a cell of volume ``spacing^3``, so the lattice's volume is the doublet's up to
    boundary discretisation.  Returns points (N, 3) and labels (N,) (nearest centre).
    """
    th = np.radians(theta_deg)
    cx = a * np.cos(th)
    rng = np.random.default_rng(seed)
    off = rng.uniform(0, spacing, 3)
    xs = np.arange(-cx - a, cx + a + spacing, spacing) + off[0] - spacing / 2
    ys = np.arange(-a, a + spacing, spacing) + off[1] - spacing / 2
    zs = np.arange(-a, a + spacing, spacing) + off[2] - spacing / 2
    G = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    d1 = np.linalg.norm(G - [-cx, 0, 0], axis=1)
    d2 = np.linalg.norm(G - [cx, 0, 0], axis=1)
    keep = (d1 < a) | (d2 < a)
    G = G[keep]
    lab = (d2[keep] < d1[keep]).astype(int)
    if jitter:
        G = G + rng.normal(0, jitter * spacing, G.shape)
    return G, lab


def doublet_sdf_2d(shape, a_px: float, theta_deg: float, centre=None, angle_deg: float = 0.0,
                   radius2_px: float | None = None) -> np.ndarray:
    """Signed distance (pixels, negative inside) to two overlapping discs in an image of ``shape``."""
    th = np.radians(theta_deg)
    h, w = shape
    cy, cx = centre if centre is not None else ((h - 1) / 2, (w - 1) / 2)
    u = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    half = a_px * np.cos(th)
    c1 = np.array([cx, cy]) - half * u
    c2 = np.array([cx, cy]) + half * u
    Y, X = np.mgrid[0:h, 0:w].astype(float)
    d1 = np.hypot(X - c1[0], Y - c1[1]) - a_px
    d2 = np.hypot(X - c2[0], Y - c2[1]) - (radius2_px or a_px)
    return np.minimum(d1, d2)


def microscope_image(a_px: float = 90.0, theta_deg: float = 45.0, *, kind: str = "brightfield",
                     shape=(400, 560), angle_deg: float = 17.0, blur: float = 1.5, noise: float = 0.03,
                     illumination: float = 0.3, clutter: int = 40, bits: int = 8, seed: int = 0
                     ) -> tuple[np.ndarray, dict]:
    """A microscope-like image of a truncated-sphere doublet, with its true measures in pixels.

    Bright field: dark, textured spheroids on a bright background; fluorescence: bright spheroids on a dark
    one.  Both get a Gaussian point-spread function (``blur`` px), multiplicative uneven illumination (a
    gradient plus vignetting, ``illumination`` relative amplitude), Gaussian noise (``noise`` relative to
    full scale), a cluttered background (``clutter`` debris specks and fibres, plus faint out-of-focus
    blobs, none touching the doublet) and ``bits``-bit quantisation.
    """
    from scipy import ndimage as ndi

    rng = np.random.default_rng(seed)
    h, w = shape
    sdf = doublet_sdf_2d(shape, a_px, theta_deg, angle_deg=angle_deg)
    cov = np.clip(0.5 - sdf, 0, 1)
    texture = 1 + 0.08 * ndi.gaussian_filter(rng.normal(0, 1, shape), 3) / 0.1
    Y, X = np.mgrid[0:h, 0:w].astype(float)
    xn, yn = (X - w / 2) / (w / 2), (Y - h / 2) / (h / 2)
    illum = 1 + illumination * (0.6 * xn - 0.4 * yn) / 2 - 0.5 * illumination * (xn ** 2 + yn ** 2) / 2
    # clutter, kept at least 12 px from the doublet
    junk = np.zeros(shape)
    far = sdf > 12 + 6
    placed = 0
    tries = 0
    while placed < clutter and tries < clutter * 50:
        tries += 1
        y0, x0 = rng.uniform(0, h), rng.uniform(0, w)
        if not far[int(min(y0, h - 1)), int(min(x0, w - 1))]:
            continue
        if placed % 5 == 4:          # a fibre: a thin segment
            ang, ln = rng.uniform(0, np.pi), rng.uniform(15, 40)
            t = np.linspace(-ln / 2, ln / 2, int(ln * 2))
            px, py = x0 + t * np.cos(ang), y0 + t * np.sin(ang)
            ok = (px >= 0) & (px < w) & (py >= 0) & (py < h)
            if not np.all(far[py[ok].astype(int), px[ok].astype(int)]):
                continue
            junk[py[ok].astype(int), px[ok].astype(int)] += rng.uniform(0.3, 0.6)
        else:                        # a speck
            rr = rng.uniform(1, 4)
            d = np.hypot(X - x0, Y - y0)
            if np.any((d < rr + 2) & ~far):
                continue
            junk += rng.uniform(0.2, 0.7) * (d < rr)
        placed += 1
    blobs = np.zeros(shape)
    for _ in range(3):
        y0, x0 = rng.uniform(0, h), rng.uniform(0, w)
        blobs += np.exp(-((X - x0) ** 2 + (Y - y0) ** 2) / (2 * 25.0 ** 2))
    blobs *= far
    if kind == "brightfield":
        trans = 1 - 0.6 * cov * texture - 0.5 * np.clip(junk, 0, 1) - 0.06 * blobs
        img = 0.85 * illum * trans
    elif kind == "fluorescence":
        sig = 0.7 * cov * texture + 0.5 * np.clip(junk, 0, 1) + 0.06 * blobs
        img = 0.05 + illum * sig
    else:
        raise ValueError(f"kind: {kind!r}; allowed brightfield, fluorescence")
    img = ndi.gaussian_filter(img, blur)
    img = img + rng.normal(0, noise, shape)
    img = np.clip(img, 0, 1)
    top = 2 ** bits - 1
    out = np.round(img * top).astype(np.uint8 if bits <= 8 else np.uint16)
    t = truth(a_px, theta_deg)
    return out, {k: t[k] for k in ("length", "width", "contact", "sin2_theta")}


def filled_doublet(a: float, sin2_theta: float, spacing: float, seed: int = 0, rotate: bool = False):
    """A cubic lattice ``spacing`` apart filling two overlapping balls of radius ``a``, as a run's particles do.

    The balls' centres are ``2 a cos(theta)`` apart, so the exact sin^2(theta) of the union is ``sin2_theta``.
    Kept are the lattice points at least ``spacing / 2`` inside the union (exact distance to its boundary: to
    the far cap of either ball, or to the rim circle of the neck), so that the union of balls of radius
    ``spacing / 2`` around them is the doublet up to the lattice steps, as for the particles of
    :func:`spherofuse.geometry.sample_sphere`.  The lattice has a random offset, and a random orientation when
    ``rotate`` (else its axes are the doublet's, as in a ``pair`` layout).  Labels: the side of the neck plane.
    """
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    neck = a * np.sqrt(sin2_theta)
    half = np.sqrt(a * a - neck * neck)
    n = int((a + half) / spacing) + 3
    g = np.arange(-n, n + 1) * spacing
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + rng.uniform(-0.5, 0.5, 3) * spacing
    if rotate:
        pts = pts @ Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix().T
    rho = np.linalg.norm(pts[:, 1:], axis=1)
    rim = np.hypot(rho - neck, pts[:, 0])
    depth = np.full(len(pts), -np.inf)
    for sign in (-1.0, 1.0):
        v = pts - [sign * half, 0.0, 0.0]
        dist = np.linalg.norm(v, axis=1)
        nearest_x = sign * half + a * v[:, 0] / np.maximum(dist, 1e-12)
        on_cap = sign * nearest_x >= 0.0         # the nearest sphere point is on this ball's outer cap
        inside = dist <= a
        depth = np.where(inside, np.maximum(depth, np.where(on_cap, a - dist, rim)), depth)
    pts = pts[depth >= 0.5 * spacing - 1e-9]
    return pts, (pts[:, 0] > 0).astype(int)


def sampled_truncated_doublet(n: int, sin2_theta: float, rotation=None):
    """Two spheres sampled as a run samples them (:func:`spherofuse.geometry.sample_sphere`, radius 1) and cut flat.

    Centres ``2 cos(theta)`` apart; each sphere keeps its particles on its own side of the mid-plane, and the
    second is moved so that the two flat faces of the unions of balls (radius spacing/2) meet, as two spheroids
    pressed together by the contact pressure.  Returns points, labels, the spacing and the exact sin^2(theta) of
    the two truncated spheres at their faces (the mean of both, which differ by the lattice steps).
    """
    from spherofuse.geometry import sample_sphere

    p, s = sample_sphere(1.0, n)
    if rotation is not None:
        p = p @ np.asarray(rotation).T
    h = np.sqrt(1.0 - sin2_theta)
    a, b = p - [h, 0.0, 0.0], p + [h, 0.0, 0.0]
    a, b = a[a[:, 0] <= 0.0], b[b[:, 0] >= 0.0]
    face_a, face_b = a[:, 0].max() + s / 2, b[:, 0].min() - s / 2
    exact = 0.5 * ((1.0 - (face_a + h) ** 2) + (1.0 - (face_b - h) ** 2))
    b = b - [face_b - face_a, 0.0, 0.0]
    pts = np.vstack([a, b])
    return pts, np.r_[np.zeros(len(a), int), np.ones(len(b), int)], s, exact
