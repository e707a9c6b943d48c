"""The fusion classification, defined once (``docs/morphology.md``, "Fusion classes").

A doublet's class comes from sin^2(theta) = (neck radius / current spheroid radius)^2 = (contact / width)^2
(paper §4.7, errata 9), measured by :mod:`spherofuse.analysis` on the 3D union of the particles (``spherofuse
analyze``) or on a micrograph's outline (``spherofuse measure``):

    none < 0.02 <= low < 0.25 <= medium < 0.75 <= complete        (half-angles 8.1, 30 and 60 degrees)

Pure Python: the engine, the analysis, the viewers and the studies may all import it.
"""

from __future__ import annotations

import math

#: Default fusion-class thresholds on sin^2(theta) (half-angles 8.1 deg, 30 deg, 60 deg).
DEFAULT_THRESHOLDS = (0.02, 0.25, 0.75)
#: The paper's categories, in increasing fusion.
FUSION_CLASSES = ("none", "low", "medium", "complete")


def fusion_class(sin2_theta: float, thresholds=DEFAULT_THRESHOLDS) -> str:
    """The fusion class (``none``, ``low``, ``medium`` or ``complete``) of sin^2(theta); "" when it is not finite."""
    if not math.isfinite(sin2_theta):
        return ""
    t0, t1, t2 = thresholds
    if sin2_theta < t0:
        return "none"
    if sin2_theta < t1:
        return "low"
    if sin2_theta < t2:
        return "medium"
    return "complete"


__all__ = ["DEFAULT_THRESHOLDS", "FUSION_CLASSES", "fusion_class"]
