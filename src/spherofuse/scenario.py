"""Scenario files (TOML): what to simulate, validated against a schema with documented defaults and units.

A scenario names spheroids (centre, radius, particle count, material), materials (model and parameters),
interactions between spheroids, the medium, the solver settings, optional physical units and a random seed.
:func:`Scenario.from_toml` validates a file; every invalid input raises :class:`~spherofuse.errors.InputError`
with a one-line message naming the key and the allowed values.  The resolved scenario (every default filled in)
is written beside results by :meth:`Scenario.to_toml`.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

from . import registry
from .errors import InputError
from .schema import Key, did_you_mean, markdown_table, resolve_table
from .tissue_units import check_tissue_material, derived_units, reference_tissue

MIN_PARTICLES = 20  # the MLS neighbourhoods need the 15 nearest neighbours (errata 8) and a full-rank moment matrix

TOP_KEYS = {
    "name": Key("str", "scenario", "", "Name of the scenario, shown in logs and reports."),
    "description": Key("str", "", "", "Free text describing the scenario."),
    "seed": Key("int", 1, "", "Random seed: sampling jitter and any random layout derive from it.", lo=0),
}

SOLVER_KEYS = {
    "dt": Key("float_or_auto", "auto", "time", "Time step of the semi-implicit Euler integrator (paper §2.3: 0.01); "
              "auto = the largest step below half the smallest stable step of the active terms (elastic wave, "
              "contact, Lennard-Jones, links, fluid) that divides the frame time steps_per_frame x 0.01 into "
              "whole steps, re-evaluated every frame. A dt above the stable step is refused.", lo=0.0, lo_open=True),
    "frames": Key("int", 500, "", "Number of output frames written after the initial one.", lo=1),
    "steps_per_frame": Key("int", 10, "", "Integration steps between two output frames at a given dt; with "
                           "dt = auto it sets the frame time, steps_per_frame x 0.01 (the paper's step), and the "
                           "steps per frame follow the stable step.", lo=1),
    "neighbor_skin": Key("float", 0.25, "1", "Verlet skin of the inter-spheroid pair list, as a fraction of the "
                         "interaction cutoff; the list is rebuilt when a particle has moved half of it.",
                         lo=0.0, lo_open=True, hi=2.0),
    "precision": Key("str", "float32", "", "Floating-point type of the stored frames (computation is float64).",
                     choices=("float32", "float64")),
    "fields": Key("str_list", ["density", "stress_norm", "plastic_strain", "volume_ratio"], "",
                  "Per-particle fields stored with every frame; the terms add theirs: tissue_stress (|tau_d| of a "
                  "tissue's elastic-viscoplastic element, simulation stress units: x units.stress_pa for Pa).",
                  choices=("density", "stress_norm", "plastic_strain", "volume_ratio")),
    "threads": Key("int", 0, "", "CPU threads of the Numba kernels; 0 = automatic (one below 4,000 particles, "
                   "where thread start-up costs more than it saves, else all cores); more than NUMBA_NUM_THREADS "
                   "allows are capped (run.log says so). With thread_policy = adaptive this is the most threads a "
                   "step uses.", lo=0),
    "thread_policy": Key("str", "adaptive", "", "adaptive = with more than one thread, time a few steps on fewer "
                         "threads now and then and step on the fastest count (on a shared machine more threads can "
                         "be slower; results are the same bits on any count); fixed = always step on threads.",
                         choices=("adaptive", "fixed")),
    "max_kinetic_energy": Key("float_or_auto", "auto", "energy",
                              "Stop as unstable when the kinetic energy exceeds this; auto = Young's modulus x "
                              "total volume (the energy of a unit strain everywhere).", lo=0.0, lo_open=True),
}

UNITS_KEYS = {
    "length_um": Key("float", None, "µm", "Micrometres per simulation length unit (1e-6 to 1e12: the derived "
                     "units of a tissue run stay finite).", lo=1e-6, hi=1e12),
    "time_h": Key("float", None, "h", "Hours per simulation time unit.", lo=0.0, lo_open=True),
    "stress_pa": Key("float", None, "Pa", "Pascals per simulation stress unit.", lo=0.0, lo_open=True),
}

SAMPLING_KEYS = {
    "support_scale": Key("float", 1.2, "1", "Support radius h_i = support_scale x the distance to the 15th nearest "
                         "neighbour at rest (errata 8). 1 is the paper's rule literally, which gives the 15th "
                         "neighbour zero poly6 weight; 1.2 keeps all 15 weighted.", lo=1.0, hi=2.0),
    "jitter": Key("float", 0.0, "1", "Random displacement of each sampled particle, as a fraction of the lattice "
                  "spacing (seeded); 0 gives the exact deterministic lattice.", lo=0.0, hi=0.3),
}

MATERIAL_KEYS = {
    "model": Key("str", "solid", "", "Continuum model: 'solid' (paper §2.1, MLS elastic-plastic with volume "
                 "conservation), 'fluid' (paper §2.2, SPH pressure + viscosity + elastic-plastic force over "
                 "neighbourhoods rebuilt every step; see docs/physics.md) or 'tissue' (an incompressible viscous "
                 "liquid with surface tension in physical units, touching spheroids one continuum; docs/tissue.md).",
                 choices=("solid", "fluid", "tissue")),
    "youngs_modulus": Key("float", 1.0, "stress", "Young's modulus E (paper table 1: 0.5-3.5; at most 1e12, "
                          "where the stable step of any run is far too small to finish).",
                          lo=0.0, hi=1e12, lo_open=True),
    "poisson_ratio": Key("float", 0.45, "1", "Poisson ratio nu (paper table 1: 0.35-0.49; errata 5).",
                         lo=-1.0, hi=0.5, lo_open=True, hi_open=True),
    "law": Key("str", "neo_hookean", "", "Solid model only: stress law. 'st_venant_kirchhoff' is the "
               "paper's (S = lambda tr E I + 2 mu E plus k_v (det F - 1) cof F; no barrier against collapse); "
               "'neo_hookean' is P = mu (F - F^-T) + (lambda + k_v) ln J F^-T, whose ln J term resists "
               "compression without bound (docs/solid-model.md).", choices=("neo_hookean", "st_venant_kirchhoff")),
    "volume_constant": Key("float", 1.4, "stress", "Volume constant k_v of the volume-conservation energy "
                           "k_v/2 (det F - 1)^2 per unit volume (paper eq. 4; table 1: 0.1-2). Solid model only: the "
                           "fluid model has no volume-conservation force (paper §2.3).", lo=0.0),
    "elastic_limit": Key("float", 0.02, "1", "Elastic limit gamma1: deviatoric elastic strain norm above which "
                         "plastic flow starts (algorithm 2, line 27).", lo=0.0),
    "plastic_limit": Key("float", 0.1, "1", "Plastic limit gamma2: largest norm of the plastic strain "
                         "(algorithm 2, line 29; table 1: 0-0.9).", lo=0.0),
    "hourglass": Key("float", 2.0, "1", "Solid model only: hourglass-control coefficient beta, the stiffness of "
                     "the penalty on the non-affine part of each pair's stretch (the residual of the MLS fit along the "
                     "current pair direction; Ganzenmüller 2015) in units of the P-wave modulus lambda + k_v + 2 mu, "
                     "less its plastic part, which flows like the plastic strain where the particle yields (yield "
                     "at the same stress, same creep and plastic limit), so below yield a plastic material is the "
                     "elastic one. 2 costs about twice the solid step. "
                     "0 switches it off (the MLS solid of the paper); 2 brings the breathing and torsional "
                     "frequencies of a free sphere within 3.5 % from 300 to 5,000 particles (docs/solid-model.md).",
                     lo=0.0),
    "creep_time": Key("float", 0.0, "time", "Time constant of plastic flow; 0 applies the full return of "
                      "algorithm 2 line 28 every step, tau > 0 the fraction 1 - exp(-dt/tau).", lo=0.0),
    "rest_density": Key("float", 1.0, "mass/length^3", "Rest density rho0; particle masses sum to rho0 x "
                        "spheroid volume (paper table 1: 0.1-2.5).", lo=0.0, lo_open=True),
    "stiffness": Key("float_or_auto", "auto", "stress/(mass/length^3)", "Fluid model only: stiffness k of the "
                     "equation of state p = k (rho - rho0) (eq. 8; paper table 1: 0.1-3); auto = the bulk modulus "
                     "of youngs_modulus and poisson_ratio over rho0, E / (3 (1 - 2 nu) rho0), ten times the shear "
                     "modulus at nu = 0.45.", lo=0.0, lo_open=True),
    "pressure_reference": Key("str", "free_surface", "", "Fluid model only: 'free_surface' (one rest density, "
                              "pressure clamped at zero where a kernel is cut by the surface) or 'own_rest' (each "
                              "particle's own rest density, the reference before issue 11).",
                              choices=("free_surface", "own_rest")),
    "plastic_law": Key("str", "maxwell", "", "Fluid model only: 'maxwell' (plastic flow without a cap, so steady "
                       "shear relaxes) or 'capped' (the paper's algorithm 2: plastic strain capped at "
                       "plastic_limit).", choices=("maxwell", "capped")),
    "viscosity": Key("float", 1.0, "stress time", "Fluid model: viscosity coefficient mu of eq. (16) "
                     "(paper table 1: 0.1-3). Tissue model: dynamic viscosity in Pa·s, required (tissues 1e5-1e6 "
                     "Pa·s, Forgacs et al. 1998).", lo=0.0),
    "surface_tension": Key("float", 0.0, "mN/m", "Tissue model only, required: tissue surface tension (1.6-20 "
                           "mN/m for chick embryonic tissues, Foty et al. 1996; ~6 mN/m S180 aggregates, Guevorkian "
                           "et al. 2010).", lo=0.0),
    "shear_modulus": Key("float", 0.0, "Pa", "Tissue model only, optional: shear modulus G of the tissue's "
                         "elastic-viscoplastic element (Saramito 2007; docs/tissue.md); with relaxation_time a "
                         "viscoelastic (Maxwell) tissue, elastic on times below it. Tissues: of order 1e2-1e3 Pa "
                         "(Guevorkian et al. 2010: E about 700 Pa for S180 aggregates). 0: none, or with a "
                         "yield_stress a numerical one, K/4 of tissue.density_tolerance's bulk modulus K (the "
                         "unyielded tissue strains 2 % x tau_y a0 / gamma at yield). At most 1e6 Pa "
                         "(stiffer, the elastic waves would make the step too small).", lo=0.0, hi=1e6),
    "relaxation_time": Key("float", 0.0, "h", "Tissue model only, with shear_modulus: Maxwell relaxation time "
                           "lambda; the element carries G lambda of the viscosity, which stays the tissue's long-time "
                           "viscosity (so G lambda is at most 0.9 of it). 0 with a yield_stress: perfectly plastic at "
                           "yield.", lo=0.0),
    "yield_stress": Key("float", 0.0, "Pa", "Tissue model only, optional: yield stress tau_y (von Mises, "
                        "sqrt(tau_d:tau_d/2); not the hydrogel's [medium] yield_stress); below it the tissue is an "
                        "elastic solid, above it flows with the viscosity: fusion slows and, with a Bingham number "
                        "tau_y a0 / gamma of about 2, stops short of a sphere (arrested coalescence, Ongenae et al. "
                        "2021; validation/tissue/results.md). "
                        "0: a liquid. At most 1e9 Pa.", lo=0.0, hi=1e9),
}

#: the material keys of the tissue model's elastic-viscoplastic element (other models refuse them)
TISSUE_ELEMENT_KEYS = ("shear_modulus", "relaxation_time", "yield_stress")

SPHEROID_KEYS = {
    "name": Key("str", "", "", "Optional label (default: spheroid<i>)."),
    "centre": Key("vec3", None, "length", "Centre of the spheroid."),
    "radius": Key("float", None, "length", "Radius of the spheroid.", lo=0.0, lo_open=True),
    "particles": Key("int", 100, "", f"Number of SPH particles (at least {MIN_PARTICLES}; paper: about 100).",
                     lo=MIN_PARTICLES),
    "material": Key("str", None, "", "Name of a table under [materials]."),
}

#: the core sections; the physical terms' tables ([medium], [interactions.*]) come from spherofuse.registry
SECTIONS = {
    "solver": SOLVER_KEYS,
    "sampling": SAMPLING_KEYS,
}


def default_dict() -> dict:
    """The default scenario: two equal solid spheroids (about 100 particles each) a small gap apart."""
    return {
        "name": "doublet",
        "description": "Default doublet: two equal solid spheroids fusing (paper figure 7 parameters).",
        "materials": {"cells": {"model": "solid", "youngs_modulus": 1.0, "poisson_ratio": 0.45,
                                "volume_constant": 1.4, "plastic_limit": 0.1}},
        "spheroids": [
            {"centre": [-1.05, 0.0, 0.0], "radius": 1.0, "particles": 100, "material": "cells"},
            {"centre": [1.05, 0.0, 0.0], "radius": 1.0, "particles": 100, "material": "cells"},
        ],
    }


def summarise_paths(paths: list[str], limit: int = 12) -> str:
    """At most ``limit`` of ``paths``, then how many more (a message stays one readable line)."""
    shown = ", ".join(paths[:limit])
    return shown + (f" ... and {len(paths) - limit} more" if len(paths) > limit else "")


class Scenario:
    """A validated scenario: a nested dict with every default filled in.

    Build one with :meth:`from_toml`, :meth:`from_dict` or :meth:`default`; derive variants with
    :meth:`with_overrides`.  ``Scenario.data`` is the resolved dict (treat it as read-only).
    """

    def __init__(self, data: dict):
        self.data = data

    # ---- construction -------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, raw: dict, base_dir: str | os.PathLike | None = None) -> Scenario:
        """Validate a plain dict (as parsed from TOML) and fill in defaults.

        ``base_dir``: the folder relative file names (a ``[layout]`` CSV) are read from (default: the current one).
        """
        return cls(resolve(raw, base_dir=base_dir))

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> Scenario:
        from .io.files import read_text_input  # refuses FIFOs, devices, folders and huge files unread

        path = Path(path)
        text = read_text_input(path, "scenario")
        return cls.from_toml_string(text, source=str(path), base_dir=path.parent)

    @classmethod
    def from_toml_string(cls, text: str, source: str = "scenario",
                         base_dir: str | os.PathLike | None = None) -> Scenario:
        from .io.files import parse_toml  # bounded nesting: no RecursionError

        return cls.from_dict(parse_toml(text, source), base_dir=base_dir)

    @classmethod
    def default(cls) -> Scenario:
        return cls.from_dict(default_dict())

    # ---- access ------------------------------------------------------------------------------------
    def __getitem__(self, key):
        return self.data[key]

    @property
    def seed(self) -> int:
        return self.data["seed"]

    @property
    def solver(self) -> dict:
        return self.data["solver"]

    @property
    def materials(self) -> dict:
        return self.data["materials"]

    @property
    def spheroids(self) -> list[dict]:
        return self.data["spheroids"]

    @property
    def interactions(self) -> dict:
        return self.data["interactions"]

    @property
    def medium(self) -> dict:
        return self.data["medium"]

    @property
    def units(self) -> dict:
        """``{"system": "simulation"}`` or ``{"system": "physical", "length_um", "time_h", "stress_pa"}``."""
        u = self.data.get("units")
        return {"system": "physical", **u} if u else {"system": "simulation"}

    def get(self, path: str) -> Any:
        """Value at a dotted path such as ``materials.cells.youngs_modulus`` or ``spheroids.0.radius``."""
        parts = self.path_parts(path)
        if parts is None:
            raise InputError(f"{path}: no such parameter; valid: {summarise_paths(self.parameter_paths())}")
        node: Any = self.data
        for part in parts:
            node = node[part]
        return node

    def path_parts(self, path: str) -> tuple | None:
        """The keys and indices a dotted ``path`` names, or None.  A name holding a ``.`` (``[materials."a.b"]``)
        is matched whole: at each level the longest key that fits is tried first."""
        def split(node, text):
            if isinstance(node, list):
                head, dot, rest = text.partition(".")
                if not (head.isdigit() and int(head) < len(node)):
                    return None
                sub = split(node[int(head)], rest) if dot else ()
                return None if sub is None else (int(head), *sub)
            if isinstance(node, dict):
                for key in sorted((k for k in node if isinstance(k, str) and (text == k or text.startswith(k + "."))),
                                  key=len, reverse=True):
                    if text == key:
                        return (key,)
                    sub = split(node[key], text[len(key) + 1:])
                    if sub is not None:
                        return (key, *sub)
            return None

        return split(self.data, path) if isinstance(path, str) and path else None

    def parameter_parts(self) -> list[tuple]:
        """:meth:`parameter_paths` as tuples of keys and indices (a name holding a ``.`` stays one part)."""
        out: list[tuple] = []

        def walk(prefix, node):
            if isinstance(node, dict):
                for k, v in node.items():
                    walk((*prefix, k), v)
            elif isinstance(node, list) and node and isinstance(node[0], dict):
                for i, v in enumerate(node):
                    walk((*prefix, i), v)
            else:
                out.append(prefix)

        walk((), self.data)
        return out

    def parameter_paths(self) -> list[str]:
        """Every dotted path holding a scalar or vector value (what a study may vary)."""
        out: list[str] = []

        def walk(prefix, node):
            if isinstance(node, dict):
                for k, v in node.items():
                    walk(f"{prefix}.{k}" if prefix else k, v)
            elif isinstance(node, list) and node and isinstance(node[0], dict):
                for i, v in enumerate(node):
                    walk(f"{prefix}.{i}", v)
            else:
                out.append(prefix)

        walk("", self.data)
        return out

    def with_overrides(self, overrides: dict[str, Any]) -> Scenario:
        """A new validated scenario with dotted-path values replaced (unknown paths are errors)."""
        raw = copy.deepcopy(self.data)
        valid = set(self.parameter_paths())
        for path, value in overrides.items():
            if path not in valid:
                raise InputError(f"{path}: no such parameter; valid: {summarise_paths(sorted(valid))}")
            parts = self.path_parts(path)
            if parts is None:
                raise InputError(f"{path}: no such parameter; valid: {summarise_paths(sorted(valid))}")
            node: Any = raw
            for part in parts[:-1]:
                node = node[part]
            node[parts[-1]] = value
        if _has_tissue(raw) and isinstance(raw.get("units"), dict):
            # a tissue run's time_h and stress_pa are derived from length_um, γ and η: re-derive them from the
            # new values (a resolved scenario holds the old ones), unless an override gives one to be checked
            for key in ("time_h", "stress_pa"):
                if f"units.{key}" not in overrides:
                    raw["units"].pop(key, None)
        if "layout" in raw:  # a layout regenerates its spheroids, unless a spheroid itself is overridden
            if any(p.startswith("spheroids.") for p in overrides):
                del raw["layout"]
            else:
                raw.pop("spheroids", None)
        return Scenario.from_dict(raw)

    def to_dict(self) -> dict:
        return copy.deepcopy(self.data)

    def to_toml(self) -> str:
        return to_toml(self.data)

    def digest(self) -> str:
        """A stable hash of the resolved scenario (keys sorted), e.g. to key study points."""
        return hashlib.sha256(json.dumps(self.data, sort_keys=True).encode()).hexdigest()[:16]

    def __repr__(self) -> str:
        return f"Scenario(name={self.data['name']!r}, spheroids={len(self.spheroids)})"


def _check_name(where: str, name: str, what: str) -> None:
    """Refuse a material or spheroid name that the run folder's files cannot hold (control characters, NUL
    among them: HDF5 attributes, CSV headers).  A ``.`` is fine: dotted paths match the longest name."""
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}: a {what} name must be non-empty text")
    bad = next((c for c in name if ord(c) < 32 or ord(c) == 127), None)
    if bad is not None:
        raise InputError(f"{where}: the {what} name holds the control character {bad!r}; allowed printable "
                         "characters only")


def resolve(raw: dict, base_dir: str | os.PathLike | None = None) -> dict:
    """Validate ``raw`` and return the resolved scenario dict (see :class:`Scenario`).

    A ``[layout]`` table (see :mod:`spherofuse.layouts`) expands into the ``spheroids`` list; the resolved dict
    keeps both (``[[spheroids]]`` given beside a layout must equal its expansion).  ``base_dir``: where a
    layout's relative CSV path is read from.
    """
    if not isinstance(raw, dict):
        raise InputError("scenario: expected a TOML table at the top level")
    term_tables = registry.tables()
    top_terms = [t for t in term_tables if "." not in t]
    top_allowed = list(TOP_KEYS) + ["solver", *top_terms, "sampling", "units", "materials", "spheroids",
                                    "interactions", "layout"]
    for name in raw:
        if name not in top_allowed:
            raise InputError(f"{name}: unknown key; {did_you_mean(name, top_allowed)}allowed top-level keys: "
                             f"{', '.join(top_allowed)}")
    out = resolve_table("", {k: v for k, v in raw.items() if k in TOP_KEYS}, TOP_KEYS)
    out["solver"] = resolve_table("solver", raw.get("solver"), solver_keys())
    for table in top_terms:  # e.g. [medium]; a plug-in's table only when given
        if table in raw or registry.is_builtin(term_tables[table]):
            out[table] = resolve_table(table, raw.get(table), term_tables[table].keys)
    out["sampling"] = resolve_table("sampling", raw.get("sampling"), SAMPLING_KEYS)
    tissue = _has_tissue(raw)
    if raw.get("units") is not None:
        out["units"] = resolve_table("units", raw["units"], TISSUE_UNITS_KEYS if tissue else UNITS_KEYS)
    elif tissue:
        raise InputError("units.length_um: required for model 'tissue' (its constants are physical: µm per "
                         "simulation length)")

    mats = raw.get("materials")
    if not isinstance(mats, dict) or not mats:
        raise InputError("materials: at least one material table is required, e.g. [materials.cells]")
    out["materials"] = {}
    for name, table in mats.items():
        _check_name(f"materials.{name!r}", name, "material")
        out["materials"][name] = resolve_table(f"materials.{name}", table, MATERIAL_KEYS)
        if out["materials"][name]["model"] == "tissue":
            check_tissue_material(f"materials.{name}", table, out["materials"][name])
        else:
            for key in TISSUE_ELEMENT_KEYS:
                if out["materials"][name][key] != 0.0:
                    raise InputError(f"materials.{name}.{key}: model 'tissue' only (this material's model is "
                                     f"{out['materials'][name]['model']!r}); remove it or set 0")

    sph = raw.get("spheroids")
    given = None
    length_um = out["units"]["length_um"] if "units" in out else None
    if raw.get("layout") is not None:  # [layout] -> spheroids (spherofuse.layouts)
        from .layouts import expand_layout

        out["layout"], generated = expand_layout(raw["layout"], seed=out["seed"], length_um=length_um,
                                                 base_dir=base_dir)
        given, sph = sph, generated
    elif isinstance(sph, list):  # [[spheroids]] may give cells instead of radius
        from .layouts import spheroid_cells_to_radius

        sph = [spheroid_cells_to_radius(i, t, length_um) for i, t in enumerate(sph)]
    if not isinstance(sph, list) or not sph:
        raise InputError("spheroids: at least one [[spheroids]] table (centre, radius, material) or a [layout] "
                         "table is required")
    out["spheroids"] = []
    for i, table in enumerate(sph):
        s = resolve_table(f"spheroids.{i}", table, SPHEROID_KEYS)
        if s["material"] not in out["materials"]:
            raise InputError(f"spheroids.{i}.material: unknown material {s['material']!r}; "
                             f"defined: {', '.join(out['materials'])}")
        if not s["name"]:
            s["name"] = f"spheroid{i}"
        _check_name(f"spheroids.{i}.name", s["name"], "spheroid")
        out["spheroids"].append(s)
    from .limits import check_scenario  # memory, disk, run time, lengths, seed (before any O(S^2) check)

    check_scenario(out)
    if given is not None and (not isinstance(given, list) or given != out["spheroids"]):
        raise InputError("spheroids: give [layout] or [[spheroids]], not both (a resolved scenario holds both "
                         "only while they agree; delete the [[spheroids]] tables to regenerate them)")
    _check_overlap(out["spheroids"])
    _check_spacings(out["spheroids"])
    if tissue:
        out["units"] = _tissue_units(out)
        _check_tissue_element_steps(out)
    if "tissue_stress" in out["solver"]["fields"] and not any(
            out["materials"][s["material"]]["model"] == "tissue" for s in out["spheroids"]):
        raise InputError("solver.fields: 'tissue_stress' is the stress of model 'tissue' and no spheroid is of a "
                         "tissue material; remove it")

    inter = raw.get("interactions", {})
    allowed = registry.interaction_names()
    if not isinstance(inter, dict):
        raise InputError(f"interactions: expected a table with {', '.join(allowed)}")
    for name in inter:
        if name not in allowed:
            raise InputError(f"interactions.{name}: unknown interaction; allowed: {', '.join(allowed)} (a plug-in's "
                             "table is known once the plug-in is loaded)")
    out["interactions"] = {}
    for name in allowed:  # a plug-in's table only when given: other scenarios resolve as without the plug-in
        term = term_tables[f"interactions.{name}"]
        if name in inter or registry.is_builtin(term):
            given = inter.get(name)
            if tissue and name in TISSUE_OFF_BY_DEFAULT and given is None:
                given = {"enabled": False}  # a tissue fuses by its surface tension alone
            out["interactions"][name] = resolve_table(f"interactions.{name}", given, term.keys)
    return out


#: [units] of a tissue run: time and stress follow from the materials' surface tension and viscosity
TISSUE_UNITS_KEYS = {
    "length_um": UNITS_KEYS["length_um"],
    "time_h": dataclasses.replace(UNITS_KEYS["time_h"], default=0.0, lo_open=False,
                                  doc="Tissue runs: derived (η L / γ of the first tissue spheroid's material)."),
    "stress_pa": dataclasses.replace(UNITS_KEYS["stress_pa"], default=0.0, lo_open=False,
                                     doc="Tissue runs: derived (γ / L)."),
}


#: interactions that a scenario with tissue materials switches off unless it gives their table
TISSUE_OFF_BY_DEFAULT = ("pull", "lennard_jones")


def _has_tissue(raw: dict) -> bool:
    mats = raw.get("materials")
    return isinstance(mats, dict) and any(isinstance(t, dict) and t.get("model") == "tissue" for t in mats.values())


def _tissue_units(out: dict) -> dict:
    """[units] of a tissue run with time_h and stress_pa derived; given values must agree (a resolved file)."""
    units = dict(out["units"])
    ref = reference_tissue(out)
    if ref is None:
        raise InputError("spheroids: model 'tissue' is used by a material but by no spheroid")
    mat, _ = ref
    derived = derived_units(units["length_um"], mat["surface_tension"], mat["viscosity"])
    for key, value in derived.items():
        given = units[key]
        if given and not math.isclose(given, value, rel_tol=1e-9):
            raise InputError(f"units.{key}: derived for model 'tissue' from length_um, surface_tension and "
                             f"viscosity ({value:.10g}); remove it (got {given:g})")
        units[key] = value
    return units


def _check_tissue_element_steps(out: dict) -> None:
    """Refuse an elastic-viscoplastic tissue element whose step limit η_s / G would need more steps than a run may
    take (limits.MAX_STEPS, MAX_PARTICLE_STEPS): the limit is in simulation units, G / stress_pa against
    (η - G λ) / η_ref, so it depends on the units as well as on the modulus in Pa."""
    from .limits import DT_SAFETY, MAX_PARTICLE_STEPS, MAX_STEPS
    from .tissue_units import SECONDS_PER_HOUR

    ref_mat, ref_radius = reference_tissue(out)
    units = out["units"]
    duration = out["tissue"]["duration"] * ref_radius  # simulation time: τ of the reference spheroid is its radius
    n = sum(s["particles"] for s in out["spheroids"])
    for name in sorted({s["material"] for s in out["spheroids"]}):
        mat = out["materials"][name]
        modulus = mat["shear_modulus"] if mat["model"] == "tissue" else 0.0
        if not modulus:  # no element, or a yield stress on the numerical K/4 (within the equation of state's step)
            continue
        newtonian = (mat["viscosity"] - modulus * mat["relaxation_time"] * SECONDS_PER_HOUR) / ref_mat["viscosity"]
        step = DT_SAFETY * newtonian / (modulus / units["stress_pa"])  # the step of "auto" at η_s / G
        steps = duration / step if step > 0 else math.inf
        if steps > MAX_STEPS or n * steps > MAX_PARTICLE_STEPS:
            raise InputError(f"materials.{name}.shear_modulus: {modulus:g} Pa is {modulus / units['stress_pa']:.3g} "
                             f"surface-tension stresses γ/L here; its stable step would need {steps:.3g} steps for "
                             f"tissue.duration ({n * steps:.3g} particle-steps); allowed at most {MAX_STEPS:.3g} "
                             f"steps and {MAX_PARTICLE_STEPS:.3g} particle-steps: lower the modulus")


def solver_keys() -> dict[str, Key]:
    """The ``[solver]`` keys; ``fields`` also accepts the per-particle fields of the registered terms."""
    extra = tuple(f for cls in registry.terms() for f in cls.field_names if f not in SOLVER_KEYS["fields"].choices)
    if not extra:
        return SOLVER_KEYS
    fields = dataclasses.replace(SOLVER_KEYS["fields"], choices=SOLVER_KEYS["fields"].choices + extra)
    return {**SOLVER_KEYS, "fields": fields}


def _check_overlap(spheroids: list[dict]) -> None:
    from .layouts import first_overlap  # a k-d tree: thousands of spheroids are checked in milliseconds

    hit = first_overlap(spheroids)  # touching (gap 0) is allowed up to rounding
    if hit is not None:
        j, i, d = hit
        a, b = spheroids[i], spheroids[j]
        raise InputError(f"spheroids.{i}.centre: spheroid {i} ({a['name']}) overlaps spheroid {j} "
                         f"({b['name']}) (centre distance "
                         f"{d:g} < sum of radii {a['radius'] + b['radius']:g}); move them apart")


#: most ratio of two spheroids' particle spacings: the interactions' "auto" lengths (Lennard-Jones sigma, the
#: contact kernel, links) come from one spacing, the median; far from it a spheroid's particles sit inside the
#: others' Lennard-Jones core (a 100x finer spheroid made the forces diverge at the automatic step)
MAX_SPACING_RATIO = 4.0


def _check_spacings(spheroids: list[dict]) -> None:
    # the spacing of n particles in a ball of radius r scales as r / n^(1/3)
    spacing = [s["radius"] / s["particles"] ** (1.0 / 3.0) for s in spheroids]
    fine = min(range(len(spacing)), key=spacing.__getitem__)
    coarse = max(range(len(spacing)), key=spacing.__getitem__)
    ratio = spacing[coarse] / spacing[fine]
    if ratio > MAX_SPACING_RATIO:
        a, b = spheroids[fine], spheroids[coarse]
        more = math.ceil(b["particles"] * (ratio / MAX_SPACING_RATIO) ** 3)
        raise InputError(f"spheroids.{coarse}.particles: spheroid {fine} (radius {a['radius']:g}, {a['particles']} "
                         f"particles) is sampled {ratio:.3g}x finer than spheroid {coarse} (radius {b['radius']:g}, "
                         f"{b['particles']} particles); allowed within {MAX_SPACING_RATIO:g}x, as the interactions "
                         f"take one spacing: give spheroid {coarse} at least {more:,} particles"
                         + (f" or spheroid {fine} fewer" if a["particles"] > MIN_PARTICLES else
                            f" (spheroid {fine} has the fewest allowed, {MIN_PARTICLES})"))


# ---- TOML writing ---------------------------------------------------------------------------------------
def to_toml(data: dict) -> str:
    """Serialise a resolved scenario dict to TOML text (tomli-w: any material or spheroid name is quoted as
    TOML needs, so the text parses back to the same dict)."""
    import tomli_w

    return tomli_w.dumps(data)


# ---- reference page --------------------------------------------------------------------------------------
#: the core tables of the reference page, in order (the terms' tables follow, from the registry)
CORE_TABLES = (
    ("top level", TOP_KEYS),
    ("[solver]", SOLVER_KEYS),
    ("[units] (optional: give all three to report outputs in physical units)", UNITS_KEYS),
    ("[sampling]", SAMPLING_KEYS),
    ("[materials.NAME]", MATERIAL_KEYS),
    ("[[spheroids]]", SPHEROID_KEYS),
)


def reference_markdown(include_plugins: bool = False) -> str:
    """The scenario reference page (``docs/scenario-reference.md``): the core tables, then the table of every
    registered term (built-in only, unless ``include_plugins``), each generated from its keys."""
    lines = ["# Scenario file reference", "",
             "Generated from the schema (`src/spherofuse/scenario.py` and the terms registered in",
             "`src/spherofuse/registry.py`) by `python -m spherofuse.scenario`; a test checks that this page is",
             "current. Units are simulation units unless the table says otherwise (`length`, `time`, `stress`,",
             "`mass`; `1` = dimensionless).", ""]
    for title, table in CORE_TABLES:
        lines += [f"## {title}", "", *markdown_table(table), ""]
    for cls in registry.terms():
        if cls.table is None or (not registry.is_builtin(cls) and not include_plugins):
            continue
        title = cls.title or f"[{cls.table}]"
        doc = " ".join((cls.__doc__ or "").split())
        lines += [f"## {title}", "", f"Term `{cls.name}`: {doc}", "", *markdown_table(cls.keys), ""]
    lines += ["## [layout]", "",
              "Arrangements of many spheroids: see the generated key reference in `docs/layouts.md`.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    import sys as _sys

    _sys.stdout.write(reference_markdown())
