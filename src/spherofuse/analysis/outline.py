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
from numba import njit

from .profile import DEFAULT_THRESHOLDS, derived_measures, find_neck


@dataclass
class OutlineMeasures:
    """Measures of one outline, in the units of the polygon coordinates times ``pixel_size``.

    ``volume_of_revolution`` and ``area_of_revolution`` treat the doublet as a body of revolution about its
    axis with radius ``w(s) / 2`` (the usual assumption for a doublet seen from the side).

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
    volume_of_revolution: float = float("nan")
    area_of_revolution: float = float("nan")
    geometry: dict = field(default_factory=dict)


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


@njit(cache=True, nogil=True)
def _edge_crossings(sq, s0, t0, s1, t1):
    """Lowest and highest ``t`` where the polygon edges cross each sorted query line ``s = sq[k]``."""
    n = sq.shape[0]
    tmin = np.full(n, np.inf)
    tmax = np.full(n, -np.inf)
    for e in range(s0.shape[0]):
        a, b = s0[e], s1[e]
        lo, hi = (a, b) if a < b else (b, a)
        # first query >= lo
        i, j = 0, n
        while i < j:
            mid = (i + j) // 2
            if sq[mid] < lo:
                i = mid + 1
            else:
                j = mid
        slope = (t1[e] - t0[e]) / (b - a)
        while i < n and sq[i] <= hi:
            t = t0[e] + (sq[i] - a) * slope
            if t < tmin[i]:
                tmin[i] = t
            if t > tmax[i]:
                tmax[i] = t
            i += 1
    return tmin, tmax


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
        order = np.argsort(s, kind="stable")
        lo_t, hi_t = _edge_crossings(np.ascontiguousarray(s[order]), self.s0, self.t0, self.s1, self.t1)
        tmin = np.empty_like(lo_t)
        tmax = np.empty_like(hi_t)
        tmin[order], tmax[order] = lo_t, hi_t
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
        w_fix = _deblur_neck(st, neck.s, neck.width, width, edge_blur_px)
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
    # solid and surface of revolution of the half-chord about the axis (the doublet as a body of revolution)
    sr = np.linspace(s_lo, s_hi, max(800, int(4 * length)))
    r = prof(sr) / 2.0
    r[0] = r[-1] = 0.0
    vol_rev = float(np.sum(np.pi * 0.5 * (r[1:] ** 2 + r[:-1] ** 2) * np.diff(sr)))
    area_rev = float(np.sum(np.pi * (r[1:] + r[:-1]) * np.hypot(np.diff(sr), np.diff(r))))
    d = derived_measures(length, width, contact, thresholds)
    return OutlineMeasures(volume_of_revolution=vol_rev * pixel_size ** 3,
                           area_of_revolution=area_rev * pixel_size ** 2,
                           length=length * pixel_size, width=width * pixel_size, contact=contact * pixel_size,
                           sin2_theta=d["sin2_theta"], fusion_angle_deg=d["fusion_angle_deg"],
                           aspect_ratio=d["aspect_ratio"], projected_area=area * pixel_size ** 2,
                           fusion_class=d["fusion_class"], has_waist=neck.has_waist, geometry=geometry)


def _fit_circle(p: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Least-squares (Kasa) circle through 2D points: centre and radius."""
    if len(p) < 6:
        return None
    A = np.column_stack([p[:, 0], p[:, 1], np.ones(len(p))])
    b = -(p[:, 0] ** 2 + p[:, 1] ** 2)
    (D, E, F), *_ = np.linalg.lstsq(A, b, rcond=None)
    c = np.array([-D / 2, -E / 2])
    r2 = c @ c - F
    return (c, float(np.sqrt(r2))) if r2 > 0 else None


def _lobe_circles_chord(pts: np.ndarray, s0: float, e: float, win: float) -> float | None:
    """Chord where circles fitted to each lobe's outline (``e`` to ``e + win`` from the neck) cross."""
    circles = []
    for side in (-1.0, 1.0):
        d = side * (pts[:, 0] - s0)
        fit = _fit_circle(pts[(d >= e) & (d <= e + win)])
        if fit is None:
            return None
        circles.append(fit)
    (c1, r1), (c2, r2) = circles
    dist = float(np.linalg.norm(c2 - c1))
    if not (abs(r1 - r2) < dist < r1 + r2):
        return None
    x = (dist * dist + r1 * r1 - r2 * r2) / (2 * dist)
    return 2.0 * float(np.sqrt(max(r1 * r1 - x * x, 0.0)))


def _deblur_neck(st: list[np.ndarray], s0: float, w0: float, width: float, blur: float) -> float | None:
    """Neck width with the blur-rounded tip of a cusped waist restored.

    Blur (the microscope's point-spread function, smoothing, pixel sampling) fills a cusped neck over about
    ``2 sigma`` along the axis.  Each lobe's outline next to the neck, outside ``e = 3 sigma + 1`` pixels and
    within ``max(6 sigma, 0.2 width)`` of it (both the upper and the lower arc), is fitted by a circle; the
    corrected neck is the chord where the two circles cross.  For a truncated-sphere doublet this is exact;
    for a smooth (U-shaped) waist the circles cross near the waist itself.  The correction is rejected (None)
    when the circles do not cross, when it would widen the neck or shrink it by more than half, or by more
    than blur can fill a cusp of that angle (``2 e / tan(theta)``).
    """
    e = 3.0 * max(blur, 0.0) + 1.0
    win = max(6.0 * blur, 0.35 * width, 6.0)
    pts = np.concatenate(st)
    w_new = _lobe_circles_chord(pts, s0, e, win)
    if w_new is None:
        return None
    # a narrow cusp (theta < 45 deg) is filled deeper than 3 sigma along the axis, by about 3 sigma / tan(theta):
    # fit again outside that
    sin_t = min(w_new / width, 0.999) if width > 0 else 0.0
    if sin_t > 0:
        cot = np.sqrt(1 - sin_t ** 2) / sin_t
        e_deep = min(e * cot, 0.25 * width)
        if e_deep > e:
            w_deep = _lobe_circles_chord(pts, s0, e_deep, win)
            if w_deep is not None:
                w_new = w_deep
    if not (0.2 * w0 <= w_new <= w0):
        return None
    # blur fills a cusp of half-angle theta by about 2 e / tan(theta) at most; a waist narrower than the
    # sampled one by more than that is a smooth (U-shaped) waist, which needs no correction
    sin_t = min(w_new / width, 0.999) if width > 0 else 0.0
    if sin_t <= 0 or w0 - w_new > 2.0 * e * np.sqrt(1 - sin_t ** 2) / sin_t:
        return None
    return w_new
