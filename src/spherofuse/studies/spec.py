"""Study files: a base scenario, fixed overrides, axes and a sampling design, expanded into resolved points.

A study file (TOML) has the sections

``[study]``
    ``name``, ``description``, ``base`` (a scenario file, relative to the study file; default: an inline
    ``[scenario]`` table, else the default doublet), ``sampling`` (``factorial``, ``latin_hypercube``,
    ``sobol``, ``one_at_a_time``), ``samples`` (for the random designs), ``seed`` (of the design),
    ``replicates`` (runs per point, with scenario seeds ``base seed + 0, 1, ...``).
``[scenario]``
    An inline base scenario (the same tables as a scenario file).
``[fixed]``
    Dotted parameter paths set for every point, e.g. ``"solver.frames" = 100``.
``[[axes]]``
    ``parameter`` (a dotted path; ``*`` matches every index, e.g. ``spheroids.*.radius``) or ``parameters``
    (several paths set together, each value then a list with one entry per path); the levels as ``values``, as
    ``min``/``max``/``step`` (``include_max`` appends ``max`` when the step does not land on it), as
    ``min``/``max``/``num`` (evenly spaced), or as ``min``/``max`` alone (continuous: random designs only), with
    ``scale`` (``linear`` or ``log``), ``name`` (the column label) and ``labels`` (one per value).
``[outputs]``
    ``final`` (metrics.csv / morphology.csv columns reported at the end of each run; default every metrics.csv
    column), ``series`` and ``times`` (columns sampled at these times, linear interpolation on ``time_column``,
    default ``time``), ``morphology`` (run ``spherofuse analyze`` on each run and report its columns too),
    ``morphology_args`` (extra options of ``analyze``, e.g. ``["--every", "10", "--no-silhouette"]``).

Every point is resolved to a validated :class:`~spherofuse.scenario.Scenario` before anything runs, so a bad
axis or an invalid combination is an :class:`~spherofuse.errors.InputError` and nothing is started.
"""

from __future__ import annotations

import fnmatch
import itertools
import json
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..scenario import Scenario

SAMPLINGS = ("factorial", "latin_hypercube", "sobol", "one_at_a_time")
STUDY_KEYS = ("name", "description", "base", "sampling", "samples", "seed", "replicates")
AXIS_KEYS = ("parameter", "parameters", "values", "min", "max", "step", "num", "include_max", "scale", "name",
             "labels")
OUTPUT_KEYS = ("final", "series", "times", "time_column", "morphology", "morphology_args")
TOP_SECTIONS = ("study", "scenario", "fixed", "axes", "outputs", "sensitivity", "calibration", "parameters",
                "targets")


@dataclass
class Axis:
    """One dimension of a study: the parameter paths it sets and its levels (or continuous bounds)."""

    name: str
    paths: list[str]
    levels: list[Any] | None = None       # discrete levels (each a value, or a list per path when several)
    labels: list[str] | None = None
    lo: float | None = None
    hi: float | None = None
    scale: str = "linear"
    integer: bool = False                 # the parameter is an integer: round mapped values

    @property
    def discrete(self) -> bool:
        return self.levels is not None

    def from_unit(self, u: float) -> Any:
        """Map ``u`` in [0, 1] to a level (discrete: equal-probability bins) or a value (continuous)."""
        u = min(max(float(u), 0.0), 1.0)
        if self.discrete:
            return self.levels[min(int(u * len(self.levels)), len(self.levels) - 1)]
        if self.scale == "log":
            v = math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        else:
            v = self.lo + u * (self.hi - self.lo)
        return int(round(v)) if self.integer else v

    def overrides(self, value: Any) -> dict[str, Any]:
        """The dotted-path overrides that set this axis to ``value``."""
        if self._shared:
            return {p: value for p in self.paths}
        return dict(zip(self.paths, value, strict=True))

    _shared: bool = False                 # one value for every path (a wildcard parameter)

    def label_of(self, value: Any) -> Any:
        """The table entry for ``value``: its label, the number itself, or JSON text for vectors."""
        if self.labels is not None and self.levels is not None:
            for lab, lev in zip(self.labels, self.levels, strict=True):
                if lev == value:
                    return lab
        if isinstance(value, list | tuple):
            return json.dumps(value)
        return value


@dataclass
class Outputs:
    final: list[str] | None = None        # None: every metrics.csv column
    series: list[str] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    time_column: str = "time"
    morphology: bool = False
    morphology_args: list[str] = field(default_factory=list)


@dataclass
class Point:
    """One run of a study: design index, replicate, axis values, resolved scenario and its digest."""

    index: int
    replicate: int
    values: dict[str, Any]                # axis name -> value
    scenario: Scenario
    digest: str

    @property
    def seed(self) -> int:
        return self.scenario.seed


@dataclass
class Study:
    name: str
    description: str
    base: Scenario
    axes: list[Axis]
    sampling: str
    samples: int | None
    seed: int
    replicates: int
    outputs: Outputs
    raw: dict
    source: Path | None = None

    def design(self) -> list[dict[str, Any]]:
        """The axis values of every design point (before replicates), in a deterministic order."""
        return design_points(self.axes, self.sampling, self.samples, self.seed, self.base)

    def points(self, design: list[dict[str, Any]] | None = None) -> list[Point]:
        """Resolve every (design point, replicate) to a validated scenario; bad combinations are InputErrors."""
        design = self.design() if design is None else design
        return resolve_points(self.base, self.axes, design, self.replicates)


# ---- parsing ----------------------------------------------------------------------------------------------
def load_toml(path: str | Path, what: str = "study") -> dict:
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{what}: {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{what}: cannot read {path} ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None


def _check_keys(table: Any, allowed: tuple, where: str) -> dict:
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a table with keys {', '.join(allowed)}")
    for k in table:
        if k not in allowed:
            raise InputError(f"{where}.{k}: unknown key; allowed: {', '.join(allowed)}")
    return table


def load_base(raw: dict, section: dict, source: Path | None, where: str = "study") -> Scenario:
    """The base scenario: ``base`` file, inline ``[scenario]`` table, or the default doublet; plus ``[fixed]``."""
    if "base" in section and "scenario" in raw:
        raise InputError(f"{where}.base: give a base scenario file or an inline [scenario] table, not both")
    if "base" in section:
        if not isinstance(section["base"], str):
            raise InputError(f"{where}.base: expected the path of a scenario file")
        p = Path(section["base"])
        if not p.is_absolute() and source is not None:
            p = source.parent / p
        base = Scenario.from_toml(p)
    elif "scenario" in raw:
        base = Scenario.from_dict(raw["scenario"])
    else:
        base = Scenario.default()
    fixed = raw.get("fixed", {})
    if not isinstance(fixed, dict):
        raise InputError("fixed: expected a table of dotted parameter paths and values")
    flat = _flatten_fixed(fixed)
    if flat:
        overrides = {}
        for key, value in flat.items():
            for path in expand_parameter(base, key, "fixed"):
                overrides[path] = value
        base = base.with_overrides(overrides)
    return base


def _flatten_fixed(fixed: dict, prefix: str = "") -> dict:
    """``[fixed]`` may be written with quoted dotted keys or as nested tables: flatten both to dotted paths."""
    out = {}
    for k, v in fixed.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out.update(_flatten_fixed(v, key))
        else:
            out[key] = v
    return out


def expand_parameter(base: Scenario, pattern: str, where: str) -> list[str]:
    """Dotted paths matching ``pattern`` (``*`` matches one path component); unknown ones list the valid paths."""
    if not isinstance(pattern, str) or not pattern:
        raise InputError(f"{where}: expected a dotted parameter path such as materials.cells.youngs_modulus")
    valid = base.parameter_paths()
    if "*" in pattern:
        n = pattern.count(".")
        hits = [p for p in valid if p.count(".") == n and fnmatch.fnmatchcase(p, pattern)]
    else:
        hits = [pattern] if pattern in valid else []
    if not hits:
        raise InputError(f"{where}: {pattern}: no such parameter; valid: {', '.join(valid)}")
    return hits


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _grid(lo: float, hi: float, step: float, include_max: bool, where: str) -> list[float]:
    if step <= 0:
        raise InputError(f"{where}.step: must be > 0, got {step:g}")
    if hi < lo:
        raise InputError(f"{where}: empty range (max {hi:g} < min {lo:g})")
    n = int(math.floor((hi - lo) / step + 1e-9)) + 1
    vals = [round(lo + k * step, 12) for k in range(n)]
    if include_max and abs(vals[-1] - hi) > 1e-9 * max(1.0, abs(hi)):
        vals.append(hi)
    return vals


def parse_axis(table: Any, i: int, base: Scenario, continuous_ok: bool = True) -> Axis:
    where = f"axes.{i}"
    table = _check_keys(table, AXIS_KEYS, where)
    if ("parameter" in table) == ("parameters" in table):
        raise InputError(f"{where}: give exactly one of parameter (a dotted path) or parameters (a list of paths)")
    shared = False
    if "parameter" in table:
        paths = expand_parameter(base, table["parameter"], f"{where}.parameter")
        shared = True
        name = table.get("name", table["parameter"])
    else:
        plist = table["parameters"]
        if not isinstance(plist, list) or not plist:
            raise InputError(f"{where}.parameters: expected a non-empty list of dotted parameter paths")
        paths = [p for j, pat in enumerate(plist) for p in expand_parameter(base, pat, f"{where}.parameters.{j}")]
        if len(paths) != len(plist):
            raise InputError(f"{where}.parameters: wildcards are not allowed in a list of parameters")
        name = table.get("name", "+".join(paths))
    if not isinstance(name, str) or not name:
        raise InputError(f"{where}.name: expected a non-empty string")
    sample = base.get(paths[0])
    integer = isinstance(sample, int) and not isinstance(sample, bool)
    scale = table.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise InputError(f"{where}.scale: must be 'linear' or 'log', got {scale!r}")
    axis = Axis(name=name, paths=paths, scale=scale, integer=integer)
    axis._shared = shared
    if "values" in table:
        for k in ("min", "max", "step", "num", "include_max"):
            if k in table:
                raise InputError(f"{where}.{k}: not allowed together with values")
        vals = table["values"]
        if not isinstance(vals, list):
            raise InputError(f"{where}.values: expected a list")
        if not vals:
            raise InputError(f"{where}.values: empty list; give at least one value")
        if not shared:
            for j, v in enumerate(vals):
                if not isinstance(v, list) or len(v) != len(paths):
                    raise InputError(f"{where}.values.{j}: expected a list of {len(paths)} values, one per "
                                     f"parameter ({', '.join(paths)})")
        axis.levels = list(vals)
    else:
        if "min" not in table or "max" not in table:
            raise InputError(f"{where}: give values = [...], or min and max (with step or num, or alone for "
                             "continuous sampling)")
        if not shared:
            raise InputError(f"{where}: a range needs a single parameter (or a wildcard); use values for several")
        lo = _number(table["min"], f"{where}.min")
        hi = _number(table["max"], f"{where}.max")
        if hi < lo:
            raise InputError(f"{where}: empty range (max {hi:g} < min {lo:g})")
        if "step" in table and "num" in table:
            raise InputError(f"{where}: give step or num, not both")
        if scale == "log" and lo <= 0:
            raise InputError(f"{where}.min: a log scale needs min > 0, got {lo:g}")
        if "step" in table:
            axis.levels = _grid(lo, hi, _number(table["step"], f"{where}.step"), bool(table.get("include_max")),
                                where)
        elif "num" in table:
            num = table["num"]
            if isinstance(num, bool) or not isinstance(num, int) or num < 1:
                raise InputError(f"{where}.num: expected an integer >= 1, got {num!r}")
            if scale == "log":
                axis.levels = [float(v) for v in np.geomspace(lo, hi, num)]
            else:
                axis.levels = [float(v) for v in np.linspace(lo, hi, num)]
        else:
            if hi == lo:
                raise InputError(f"{where}: empty range (min = max = {lo:g}); widen it or use values")
            if not continuous_ok:
                raise InputError(f"{where}: a continuous range (min/max without step or num) needs "
                                 "sampling = latin_hypercube or sobol")
            axis.lo, axis.hi = lo, hi
        if axis.levels is not None and integer:
            axis.levels = [int(round(v)) for v in axis.levels]
    if "labels" in table:
        labs = table["labels"]
        if axis.levels is None or not isinstance(labs, list) or len(labs) != len(axis.levels):
            raise InputError(f"{where}.labels: expected one label per value ({len(axis.levels or [])})")
        axis.labels = [str(x) for x in labs]
    return axis


def parse_outputs(table: Any) -> Outputs:
    table = _check_keys(table if table is not None else {}, OUTPUT_KEYS, "outputs")
    out = Outputs()
    if "final" in table:
        if not isinstance(table["final"], list) or not all(isinstance(x, str) for x in table["final"]):
            raise InputError("outputs.final: expected a list of column names (of metrics.csv or morphology.csv)")
        out.final = list(table["final"])
    series = table.get("series", [])
    if not isinstance(series, list) or not all(isinstance(x, str) for x in series):
        raise InputError("outputs.series: expected a list of column names")
    out.series = list(series)
    times = table.get("times", [])
    if not isinstance(times, list):
        raise InputError("outputs.times: expected a list of times")
    out.times = [_number(t, f"outputs.times.{j}") for j, t in enumerate(times)]
    if out.series and not out.times:
        raise InputError("outputs.times: series need the times to sample them at, e.g. times = [10.0, 50.0]")
    out.time_column = table.get("time_column", "time")
    if out.time_column not in ("time", "time_h", "frame"):
        raise InputError(f"outputs.time_column: must be one of 'time', 'time_h', 'frame', got {out.time_column!r}")
    out.morphology = bool(table.get("morphology", False))
    margs = table.get("morphology_args", [])
    if not isinstance(margs, list) or not all(isinstance(x, str) for x in margs):
        raise InputError("outputs.morphology_args: expected a list of strings, e.g. [\"--every\", \"10\"]")
    out.morphology_args = list(margs)
    if out.morphology and not morphology_available():
        raise InputError("outputs.morphology: the analyze verb (spherofuse.analysis.cli) is not available in this "
                         "installation; set morphology = false")
    return out


def morphology_available() -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec("spherofuse.analysis.cli") is not None
    except (ImportError, ValueError):
        return False


def _int(section: dict, key: str, default: int | None, lo: int, where: str) -> int | None:
    v = section.get(key, default)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise InputError(f"{where}.{key}: expected an integer >= {lo}, got {v!r}")
    return v


def parse_study(raw: dict, source: Path | None = None) -> Study:
    """Validate a parsed study file (see the module docstring)."""
    if not isinstance(raw, dict):
        raise InputError("study: expected a TOML table at the top level")
    for k in raw:
        if k not in TOP_SECTIONS:
            raise InputError(f"{k}: unknown section; allowed: {', '.join(TOP_SECTIONS)}")
    section = _check_keys(raw.get("study", {}), STUDY_KEYS, "study")
    base = load_base(raw, section, source)
    sampling = section.get("sampling", "factorial")
    if sampling not in SAMPLINGS:
        raise InputError(f"study.sampling: unknown design {sampling!r}; allowed: {', '.join(SAMPLINGS)}")
    samples = _int(section, "samples", None, 1, "study")
    if sampling in ("latin_hypercube", "sobol") and samples is None:
        raise InputError(f"study.samples: sampling = {sampling} needs the number of samples")
    axes_raw = raw.get("axes", [])
    if not isinstance(axes_raw, list):
        raise InputError("axes: expected [[axes]] tables")
    continuous_ok = sampling in ("latin_hypercube", "sobol") or "sensitivity" in raw  # SALib samples them
    axes = [parse_axis(t, i, base, continuous_ok=continuous_ok) for i, t in enumerate(axes_raw)]
    names = [a.name for a in axes]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise InputError(f"axes: duplicate axis name {sorted(dup)[0]!r}; give each axis a distinct name")
    seen: dict[str, str] = {}
    for a in axes:
        for p in a.paths:
            if p in seen:
                raise InputError(f"axes: {p} is set by both axis {seen[p]!r} and axis {a.name!r}")
            seen[p] = a.name
    return Study(name=str(section.get("name", source.stem if source else "study")),
                 description=str(section.get("description", "")), base=base, axes=axes, sampling=sampling,
                 samples=samples, seed=_int(section, "seed", 1, 0, "study"),
                 replicates=_int(section, "replicates", 1, 1, "study"), outputs=parse_outputs(raw.get("outputs")),
                 raw=raw, source=source)


def load_study(path: str | Path) -> Study:
    path = Path(path)
    return parse_study(load_toml(path), source=path)


# ---- designs ----------------------------------------------------------------------------------------------
def design_points(axes: list[Axis], sampling: str, samples: int | None, seed: int, base: Scenario
                  ) -> list[dict[str, Any]]:
    """Axis values of each design point.

    ``factorial``: every combination of the levels; ``one_at_a_time``: the base scenario plus each level of one
    axis with the others at their base values (duplicates of the base dropped); ``latin_hypercube`` and
    ``sobol``: ``samples`` points of a scipy.stats.qmc design (seeded, scrambled) on the unit cube, mapped to
    each axis (continuous axes linearly or logarithmically, discrete ones to equal-probability bins of levels).
    """
    if not axes:
        return [{}]
    if sampling == "factorial":
        for a in axes:
            if not a.discrete:
                raise InputError(f"axes: {a.name}: factorial sampling needs levels (values, or min/max with step "
                                 "or num)")
        return [dict(zip([a.name for a in axes], combo, strict=True))
                for combo in itertools.product(*[a.levels for a in axes])]
    if sampling == "one_at_a_time":
        pts: list[dict[str, Any]] = [{}]
        for a in axes:
            base_value = [base.get(p) for p in a.paths]
            for lev in a.levels:
                if a.overrides(lev) == dict(zip(a.paths, base_value, strict=True)):
                    continue
                pts.append({a.name: lev})
        return pts
    from scipy.stats import qmc

    d = len(axes)
    if sampling == "latin_hypercube":
        u = qmc.LatinHypercube(d=d, seed=seed).random(samples)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # scipy: balance properties want a power of 2
            u = qmc.Sobol(d=d, scramble=True, seed=seed).random(samples)
    return unit_to_values(axes, u)


def unit_to_values(axes: list[Axis], u: np.ndarray) -> list[dict[str, Any]]:
    """Map rows of unit-cube samples (n, len(axes)) to axis values."""
    return [{a.name: a.from_unit(row[j]) for j, a in enumerate(axes)} for row in np.atleast_2d(u)]


def resolve_points(base: Scenario, axes: list[Axis], design: list[dict[str, Any]], replicates: int
                   ) -> list[Point]:
    by_name = {a.name: a for a in axes}
    points = []
    for index, values in enumerate(design):
        overrides: dict[str, Any] = {}
        for name, value in values.items():
            overrides.update(by_name[name].overrides(value))
        try:
            sc = base.with_overrides(overrides) if overrides else base
        except InputError as exc:
            shown = ", ".join(f"{k}={by_name[k].label_of(v)}" for k, v in values.items())
            raise InputError(f"point {index} ({shown}): {exc}") from None
        for r in range(replicates):
            scr = sc if replicates == 1 else sc.with_overrides({"seed": base.seed + r})
            points.append(Point(index=index, replicate=r, values=values, scenario=scr, digest=scr.digest()))
    return points
