"""Named hydrogel presets of the medium model (see :mod:`spherofuse.forces.hydrogel`); pure Python, no Numba.

The paper (§4.2) uses four hydrogels: alginate/gelatin with 0, 1, 2 and 3 % silk ("hydrogel 1-4"), stiffer with
more silk.  It gives no rheology for them, so the values are in simulation units, calibrated against the default
doublet's attraction (net pull + Lennard-Jones force on a spheroid of radius 1: 0.17-0.22 force units, projected
area pi): over the default 500 frames the solid doublet's centre distance falls from 2.1 to 0.63 without gel and
to 0.66 / 0.69 / 0.90 / 1.23 in hydrogels 1-4.  Each preset is stiffer than the last in both viscosity and yield
stress.  Override with ``medium.viscosity`` and ``medium.yield_stress``.
"""

from __future__ import annotations

from ..errors import InputError

#: name -> (viscosity eta [stress x time], yield stress tau_y [stress]), simulation units.
PRESETS: dict[str, tuple[float, float]] = {
    "none": (0.0, 0.0),
    "alginate_gelatin": (0.05, 0.002),
    "alginate_gelatin_silk1": (0.1, 0.006),
    "alginate_gelatin_silk2": (0.2, 0.012),
    "alginate_gelatin_silk3": (0.4, 0.024),
}
#: the paper's numbering (§4.2: hydrogel 1-4)
ALIASES = {"hydrogel1": "alginate_gelatin", "hydrogel2": "alginate_gelatin_silk1",
           "hydrogel3": "alginate_gelatin_silk2", "hydrogel4": "alginate_gelatin_silk3"}
PRESET_NAMES = tuple(PRESETS) + tuple(ALIASES)


def resolve_medium(medium: dict) -> tuple[str, float, float]:
    """(canonical preset name, viscosity, yield stress) of a resolved ``[medium]`` table ("auto" = preset)."""
    name = medium.get("hydrogel", "none")
    canonical = ALIASES.get(name, name)
    if canonical not in PRESETS:
        raise InputError(f"medium.hydrogel: unknown hydrogel {name!r}; allowed: {', '.join(PRESET_NAMES)}")
    eta, tau = PRESETS[canonical]
    v = medium.get("viscosity", "auto")
    y = medium.get("yield_stress", "auto")
    return canonical, (eta if v == "auto" else float(v)), (tau if y == "auto" else float(y))
