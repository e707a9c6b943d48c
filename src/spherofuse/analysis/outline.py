"""Measures of a 2D outline (closed polygons in pixel coordinates): the code that measures every image.

Both microscope images (:func:`spherofuse.analysis.image.measure_image`) and silhouettes of simulated
constructs (projections along a view axis, rendered to images) end here, so the in-vitro and in-silico
numbers come from one definition (see :mod:`.profile`).

Method: the doublet axis is the major principal axis of the filled outline (exact polygon moments by Green's
theorem).  For a doublet symmetric about the line through its two centres (any body of revolution seen from
the side) that line is a principal axis, and it is the major one while length > width.  Length and width are
the outline's extents along and across the axis; the chord profile ``w(s)`` (extent of the outline's
crossings of the line perpendicular to the axis at ``s``) gives the neck by :func:`.profile.find_neck`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .profile import DEFAULT_THRESHOLDS, derived_measures, find_neck


@dataclass
class OutlineMeasures:
    """Measures of one outline, in the units of the polygon coordinates times ``pixel_size``.

    ``geometry`` holds pixel-space items for drawing: centroid, axis, normal, s range, neck position,
    the position of the largest chord.
    """

    length: float
    width: float
    contact: float
    sin2_theta: float
    fusion_angle_deg: float
    aspect_ratio: float
    projected_area: float
    fusion_class: str
    has_waist: bool
    geometry: dict = field(default_factory=dict)

    def as_dict(self, suffix: str = "") -> dict:
        names = ("length", "width", "contact", "sin2_theta", "fusion_angle_deg", "aspect_ratio",
                 "projected_area", "fusion_class")
        out = {}
        for n in names:
            out[n] = getattr(self, n)
        return out


def polygon_moments(polys: list[np.ndarray]) -> tuple[float, np.ndarray, np.ndarray]:
    """Area, centroid (2,) and central second-moment matrix (2, 2) of the union of closed polygons (x, y).

    Each polygon is oriented independently (absolute area), so holes are not subtracted: outlines here are
    outer boundaries.
    """
    area = 0.0
    m1 = np.zeros(2)
    m2 = np.zeros((2, 2))
    for p in polys:
        x, y = p[:, 0], p[:, 1]
        x1, y1 = np.roll(x, -1), np.roll(y, -1)
        cross = x * y1 - x1 * y
        a = cross.sum() / 2.0
        sign = 1.0 if a >= 0 else -1.0
        area += sign * a
        m1 += sign * np.array([((x + x1) * cross).sum() / 6.0, ((y + y1) * cross).sum() / 6.0])
        ixx = ((x * x + x * x1 + x1 * x1) * cross).sum() / 12.0
        iyy = ((y * y + y * y1 + y1 * y1) * cross).sum() / 12.0
        ixy = ((x * y1 + 2 * x * y + 2 * x1 * y1 + x1 * y) * cross).sum() / 24.0
        m2 += sign * np.array([[ixx, ixy], [ixy, iyy]])
    if area <= 0:
        return 0.0, np.zeros(2), np.zeros((2, 2))
    c = m1 / area
    cov = m2 / area - np.outer(c, c)
    return area, c, cov


class ChordProfile:
    """Extent of the outline along ``t`` at each ``s`` (the chord of the line ``s = const``).

    Parameters
    ----------
    st : list of (M, 2) polygons in axis coordinates (s, t)
    """

    def __init__(self, st: list[np.ndarray]):
        a = np.concatenate([p for p in st])
        b = np.concatenate([np.roll(p, -1, axis=0) for p in st])
        keep = a[:, 0] != b[:, 0]
        self.s0, self.t0 = a[keep, 0], a[keep, 1]
        self.s1, self.t1 = b[keep, 0], b[keep, 1]
        self.lo = np.minimum(self.s0, self.s1)
        self.hi = np.maximum(self.s0, self.s1)
        self.vertices = np.sort(a[:, 0])

    def bounds(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest crossing ``t`` at each ``s`` (nan where the line misses the outline)."""
        s = np.atleast_1d(np.asarray(s, dtype=np.float64))
        tmax = np.full(s.shape, -np.inf)
        tmin = np.full(s.shape, np.inf)
        chunk = max(1, 2_000_000 // max(len(self.s0), 1))
        for i in range(0, len(s), chunk):
            ss = s[i:i + chunk][:, None]
            inside = (ss >= self.lo[None, :]) & (ss <= self.hi[None, :])
            frac = (ss - self.s0[None, :]) / (self.s1 - self.s0)[None, :]
            t = self.t0[None, :] + frac * (self.t1 - self.t0)[None, :]
            tmax[i:i + chunk] = np.where(inside, t, -np.inf).max(axis=1)
            tmin[i:i + chunk] = np.where(inside, t, np.inf).min(axis=1)
        miss = ~np.isfinite(tmax)
        tmax[miss] = np.nan
        tmin[miss] = np.nan
        return tmin, tmax

    def __call__(self, s: np.ndarray) -> np.ndarray:
        tmin, tmax = self.bounds(s)
        w = tmax - tmin
        return np.where(np.isfinite(w), w, 0.0)

    def candidates(self, a: float, b: float) -> np.ndarray:
        """Vertex ``s`` values in [a, b]: the chord profile is piecewise linear between them."""
        i, j = np.searchsorted(self.vertices, [a, b])
        return self.vertices[i:j]


def measure_outline(polys_xy: list[np.ndarray], pixel_size: float = 1.0, *, thresholds=DEFAULT_THRESHOLDS,
                    neck_tolerance: float = 0.01, edge_blur_px: float | None = None) -> OutlineMeasures:
    """Measure a doublet outline given as closed polygons in pixel coordinates (x = column, y = row).

    Parameters
    ----------
    polys_xy : list of (M, 2) closed polygons (the outer boundaries of the doublet's parts; two polygons for
        two spheroids that do not touch)
    pixel_size : length of a pixel (µm for images, simulation units for silhouettes)
    thresholds : fusion-class thresholds on sin^2(theta)
    neck_tolerance : relative depth below which a profile has no waist (see :func:`.profile.find_neck`)
    edge_blur_px : Gaussian-equivalent blur of the outline's edge in pixels.  When given, the neck is
        corrected for the rounding of a cusped waist by blur (see :func:`_deblur_neck`)
    """
    area, c, cov = polygon_moments(polys_xy)
    evals, evecs = np.linalg.eigh(cov)
    u = evecs[:, int(np.argmax(evals))]
    if u[0] < 0 or (u[0] == 0 and u[1] < 0):
        u = -u
    v = np.array([-u[1], u[0]])
    st = [np.column_stack([(p - c) @ u, (p - c) @ v]) for p in polys_xy]
    allst = np.concatenate(st)
    s_lo, s_hi = float(allst[:, 0].min()), float(allst[:, 0].max())
    t_lo, t_hi = float(allst[:, 1].min()), float(allst[:, 1].max())
    length, width = s_hi - s_lo, t_hi - t_lo
    prof = ChordProfile(st)
    n_samples = int(min(max(200, 2 * length), 4000))
    neck = find_neck(prof, s_lo, s_hi, n_samples=n_samples, tolerance=neck_tolerance,
                     candidates=prof.candidates)
    neck_corrected = False
    if neck.has_waist and edge_blur_px is not None and neck.width > 0:
        w_fix = _deblur_neck(prof, neck.s, neck.width, s_lo, s_hi, width, edge_blur_px)
        if w_fix is not None:
            neck = type(neck)(neck.s, w_fix, True)
            neck_corrected = True
    contact = neck.width if neck.has_waist else width
    # the largest chord (drawn as the width)
    ss = np.linspace(s_lo, s_hi, n_samples)
    s_w = float(ss[int(np.argmax(prof(ss)))])
    geometry = {"centroid": c, "axis": u, "normal": v, "s_range": (s_lo, s_hi), "t_range": (t_lo, t_hi),
                "neck_s": neck.s if neck.has_waist else s_w, "width_s": s_w, "profile": prof,
                "neck_corrected": neck_corrected}
    d = derived_measures(length, width, contact, thresholds)
    return OutlineMeasures(length=length * pixel_size, width=width * pixel_size, contact=contact * pixel_size,
                           sin2_theta=d["sin2_theta"], fusion_angle_deg=d["fusion_angle_deg"],
                           aspect_ratio=d["aspect_ratio"], projected_area=area * pixel_size ** 2,
                           fusion_class=d["fusion_class"], has_waist=neck.has_waist, geometry=geometry)


def _deblur_neck(prof: ChordProfile, s0: float, w0: float, s_lo: float, s_hi: float, width: float,
                 blur: float) -> float | None:
    """Neck width with the blur-rounded tip of a cusped waist restored.

    Blur (the microscope's point-spread function, smoothing, pixel sampling) fills a cusped neck over about
    ``2 sigma`` along the axis.  The squared half-chord ``(w/2)^2`` of a circle is exactly quadratic in
    ``s``, so it is fitted by a parabola on each side of the neck, outside ``e = 3 sigma + 1`` pixels, over a
    window of ``max(6 sigma, 0.2 width)``; the corrected neck is the lowest point of the upper envelope
    ``max(q_left, q_right)`` inside ``[s0 - e, s0 + e]``.  For a V-shaped (cusped) waist that is the
    intersection of the two sides; for a smooth U-shaped waist both fits are the same parabola and the
    result is its minimum.  The correction is rejected (None) when it would widen the neck or shrink it by
    more than half.
    """
    e = 3.0 * max(blur, 0.0) + 1.0
    win = max(6.0 * blur, 0.2 * width, 6.0)
    fits = []
    for side in (-1.0, 1.0):
        a, b = sorted((s0 + side * e, s0 + side * (e + win)))
        if a < s_lo or b > s_hi:
            return None
        ss = np.linspace(a, b, 40)
        q = (prof(ss) / 2.0) ** 2
        if np.any(q <= 0):
            return None
        fits.append(np.polyfit(ss - s0, q, 2))
    x = np.linspace(-e, e, 801)
    env = np.maximum(np.polyval(fits[0], x), np.polyval(fits[1], x))
    qmin = float(env.min())
    if not qmin > 0:
        return None
    w_new = 2.0 * np.sqrt(qmin)
    if not (0.5 * w0 <= w_new <= w0):
        return None
    return w_new
