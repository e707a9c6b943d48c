"""Width profiles along a doublet's axis, the neck (waist) finder, and the fusion classes.

Shared by the 3D measures (:mod:`.shape3d`) and the 2D outline measures (:mod:`.outline`), so that a
simulated construct and a microscope image are measured with the same definitions (paper §4.7, after
Susienka et al. 2016; errata 9):

- *length*: extent along the doublet axis;
- *width*: largest extent perpendicular to it;
- *contact (neck) length*: the width of the deepest waist of the profile ``w(s)`` (the chord in 2D, the
  cross-section diameter in 3D) between the two lobes;
- ``sin2_theta = (neck radius / current spheroid radius)^2`` with neck radius = contact / 2 and current
  spheroid radius ``a`` = width / 2 (errata 9).  For a truncated-sphere doublet of radius ``a`` and half-angle
  ``theta``: length = 2a(1 + cos theta), width = 2a (theta <= 90 deg), contact = 2a sin theta, so
  ``sin2_theta = sin(theta)^2`` exactly;
- *fusion angle*: ``theta = arcsin(sqrt(sin2_theta))`` in degrees.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..fusion import DEFAULT_THRESHOLDS, FUSION_CLASSES, fusion_class  # noqa: F401 (the one definition)


def parse_thresholds(text: str | tuple | list | None) -> tuple[float, float, float]:
    """Parse ``"0.02,0.25,0.75"`` into three increasing sin^2(theta) thresholds in (0, 1].

    Raises
    ------
    InputError
        Unless there are exactly three increasing numbers in (0, 1].
    """
    if text is None:
        return DEFAULT_THRESHOLDS
    if isinstance(text, str):
        parts = [p for p in text.replace(";", ",").split(",") if p.strip()]
        try:
            values = tuple(float(p) for p in parts)
        except ValueError:
            raise InputError(f"thresholds: {str(text)[:40]!r} is not three numbers like 0.02,0.25,0.75") from None
    else:
        values = tuple(float(v) for v in text)
    if len(values) != 3 or not all(0.0 < v <= 1.0 for v in values) or not (values[0] < values[1] < values[2]):
        raise InputError(f"thresholds: {str(text)[:40]!r} must be three increasing sin^2(theta) values in (0, 1], "
                         "e.g. 0.02,0.25,0.75 (none|low|medium|complete)")
    return values  # type: ignore[return-value]


@dataclass
class Neck:
    """Where and how wide the waist of a width profile is.

    Attributes
    ----------
    s : axis coordinate of the neck (nan when the profile has no waist)
    width : profile width at the neck (the contact length); equals the largest width when there is no waist
    has_waist : whether a waist deeper than the tolerance was found
    """

    s: float
    width: float
    has_waist: bool


def deepest_valley(w: np.ndarray) -> tuple[int, float]:
    """Index and depth of the deepest valley of a sampled profile.

    The depth at sample ``k`` is ``min(max(w[:k+1]), max(w[k:])) - w[k]``: how far ``w`` dips below the
    lower of the two highest points on either side.  Tips of the profile have depth 0.
    """
    w = np.asarray(w, dtype=np.float64)
    left = np.maximum.accumulate(w)
    right = np.maximum.accumulate(w[::-1])[::-1]
    depth = np.minimum(left, right) - w
    k = int(np.argmax(depth))
    return k, float(depth[k])


def find_neck(profile: Callable[[np.ndarray], np.ndarray], s_lo: float, s_hi: float, *,
              n_samples: int = 400, tolerance: float = 0.01, refine: int = 5,
              candidates: Callable[[float, float], np.ndarray] | None = None) -> Neck:
    """Find the contact (neck) width of a doublet from its width profile ``w(s)``.

    Parameters
    ----------
    profile : vectorised function ``s -> w(s)``
    s_lo, s_hi : axis range of the shape
    n_samples : coarse samples
    tolerance : a valley shallower than ``tolerance * max(w)`` is no waist (complete fusion): the contact
        length is then the largest width (sin^2(theta) = 1)
    refine : zoom iterations (x10 each) around the coarse minimum, for V-shaped (cusped) necks
    candidates : optional ``(a, b) -> s values`` where the profile may have its minimum in [a, b] (the
        vertices of a polygon, whose chord profile is piecewise linear); they are evaluated too
    """
    if not s_hi > s_lo:
        return Neck(float("nan"), 0.0, False)
    margin = (s_hi - s_lo) * 1e-6
    s = np.linspace(s_lo + margin, s_hi - margin, n_samples)
    w = profile(s)
    k, depth = deepest_valley(w)
    wmax = float(np.max(w)) if len(w) else 0.0
    if depth <= tolerance * wmax:
        return Neck(float("nan"), wmax, False)
    best_s, best_w = float(s[k]), float(w[k])
    step = s[1] - s[0]
    for _ in range(refine):
        a, b = best_s - step, best_s + step
        ss = np.linspace(a, b, 21)
        if candidates is not None:
            ss = np.concatenate([ss, candidates(a, b)])
        ww = profile(ss)
        j = int(np.argmin(ww))
        if ww[j] <= best_w:
            best_s, best_w = float(ss[j]), float(ww[j])
        step /= 10.0
    return Neck(best_s, max(best_w, 0.0), True)


def derived_measures(length: float, width: float, contact: float, thresholds=DEFAULT_THRESHOLDS) -> dict:
    """sin^2(theta), fusion angle, aspect ratio and fusion class from length, width and contact (errata 9)."""
    if width > 0:
        sin2 = min((contact / width) ** 2, 1.0)     # (neck radius / current spheroid radius)^2, errata 9
        angle = float(np.degrees(np.arcsin(np.sqrt(sin2))))
        aspect = length / width
    else:
        sin2, angle, aspect = float("nan"), float("nan"), float("nan")
    return {"sin2_theta": sin2, "fusion_angle_deg": angle, "aspect_ratio": aspect,
            "fusion_class": fusion_class(sin2, thresholds)}
