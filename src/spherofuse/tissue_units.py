"""Physical units of tissue scenarios (scenario level: no engine code).

A tissue run's simulation has the surface tension γ and viscosity η of its reference material (the first tissue
spheroid's) equal to 1 and lengths in simulation lengths L = ``[units] length_um`` µm, so its time unit is η L / γ
and its stress unit γ / L: the hours come from the constants, not from a free factor (docs/tissue.md).
"""

from __future__ import annotations

from .errors import InputError

SECONDS_PER_HOUR = 3600.0
#: the largest share G λ / η of a Maxwell element in a tissue's viscosity (the Newtonian rest damps the
#: particle-scale motion that the corrected-gradient stress does not see; docs/tissue.md)
MAX_ELEMENT_SHARE = 0.9


def tissue_materials(scenario) -> list[str]:
    """Names of the materials with ``model = "tissue"``."""
    return [name for name, mat in scenario.materials.items() if mat["model"] == "tissue"]


def reference_tissue(data: dict) -> tuple[dict, float] | None:
    """The first tissue spheroid's material table and radius (simulation lengths) of a resolved scenario dict."""
    for s in data["spheroids"]:
        mat = data["materials"][s["material"]]
        if mat["model"] == "tissue":
            return mat, s["radius"]
    return None


def derived_units(length_um: float, surface_tension_mn_m: float, viscosity_pa_s: float) -> dict:
    """The time and stress units of a tissue run: the simulation's γ and η of the reference material are 1.

    time unit = η L / γ (L = one simulation length in metres), stress unit = γ / L.
    """
    length_m = length_um * 1e-6
    gamma = surface_tension_mn_m * 1e-3
    return {"time_h": viscosity_pa_s * length_m / gamma / SECONDS_PER_HOUR, "stress_pa": gamma / length_m}


def check_tissue_material(path: str, given: dict, resolved: dict) -> None:
    """Raise :class:`InputError` unless a tissue material gives its physical constants."""
    for key, what in (("surface_tension", "mN/m; tissues 1-20, Foty et al. 1996"),
                      ("viscosity", "Pa s; tissues 1e5-1e6, Forgacs et al. 1998")):
        if key not in given or not resolved[key] > 0:
            raise InputError(f"{path}.{key}: required and > 0 for model 'tissue' ({what})")
    modulus, relaxation, yield_stress = (resolved[k] for k in ("shear_modulus", "relaxation_time", "yield_stress"))
    if relaxation > 0 and modulus == 0:
        raise InputError(f"{path}.relaxation_time: needs shear_modulus > 0 (the Maxwell element's modulus, Pa)")
    if modulus > 0 and relaxation == 0 and yield_stress == 0:
        raise InputError(f"{path}.shear_modulus: needs relaxation_time > 0 (a Maxwell tissue) or yield_stress > 0 "
                         "(an elastic solid below yield); without either the element relaxes at once")
    element_viscosity = modulus * relaxation * SECONDS_PER_HOUR
    if element_viscosity > MAX_ELEMENT_SHARE * resolved["viscosity"] * (1.0 + 1e-9):
        raise InputError(f"{path}.relaxation_time: shear_modulus x relaxation_time = {element_viscosity:.7g} Pa s "
                         f"must be at most {MAX_ELEMENT_SHARE:g} x viscosity ({resolved['viscosity']:.7g} Pa s): the "
                         "viscosity is the tissue's long-time viscosity, of which the Maxwell element carries G "
                         "lambda; the rest is Newtonian and damps the particle-scale motion")


__all__ = ["MAX_ELEMENT_SHARE", "SECONDS_PER_HOUR", "check_tissue_material", "derived_units", "reference_tissue",
           "tissue_materials"]
