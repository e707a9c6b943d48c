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
    default ``time``), ``morphology`` (measure each run's morphology, as ``spherofuse analyze`` does, and report
    its columns too).
``[outputs.analyze]``
    Settings of the morphology (:data:`ANALYZE_KEYS`: ``every``, ``view``, ``silhouette``...).

Every table is validated with :class:`spherofuse.schema.Key` (:data:`STUDY_KEYS`, :data:`AXIS_KEYS`,
:data:`OUTPUT_KEYS`, :data:`ANALYZE_KEYS`), and every point is resolved to a validated
:class:`~spherofuse.scenario.Scenario` before anything runs, so a bad key, an invalid combination or a study
too large to run (more than :data:`~spherofuse.studies.keys.MAX_RUNS` runs) is an
:class:`~spherofuse.errors.InputError` and nothing is started.
"""

from __future__ import annotations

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
from ..overrides import expand_parameter
from ..scenario import Scenario
from ..schema import Key
from .keys import MAX_RUNS, MAX_SEED, MAX_SERIES_COLUMNS, check_run_count, check_table, plural

SAMPLINGS = ("factorial", "latin_hypercube", "sobol", "one_at_a_time")
TIME_COLUMNS = ("time", "time_h", "frame")
STUDY_KEYS = {
    "name": Key("str", None, doc="label of the study (default: the study file's name)"),
    "description": Key("str", "", doc="free text"),
    "base": Key("str", None, doc="base scenario file, relative to the study file (default: [scenario] or the "
                                 "default doublet)"),
    "sampling": Key("str", "factorial", choices=SAMPLINGS, doc="design of the points"),
    "samples": Key("int", None, lo=1, doc="points of a latin_hypercube or sobol design"),
    "seed": Key("int", 1, lo=0, hi=MAX_SEED, doc="seed of the design (not of the runs)"),
    "replicates": Key("int", 1, lo=1, doc="runs per point, with scenario seeds base seed + 0, 1, ..."),
}
#: The scalar keys of an ``[[axes]]`` table; ``parameter``, ``parameters``, ``values`` and ``labels`` are
#: structured and checked by :func:`parse_axis`.
AXIS_KEYS = {
    "min": Key("float", None, doc="lower end of a range"),
    "max": Key("float", None, doc="upper end of a range"),
    "step": Key("float", None, lo=0.0, lo_open=True, doc="spacing of the levels of a range"),
    "num": Key("int", None, lo=1, doc="number of evenly spaced levels of a range"),
    "include_max": Key("bool", False, doc="append max when the step misses it"),
    "scale": Key("str", "linear", choices=("linear", "log"), doc="spacing of num levels and of random samples"),
    "name": Key("str", None, doc="column label (default: the parameter path)"),
}
AXIS_STRUCTURED = ("parameter", "parameters", "values", "labels")
OUTPUT_KEYS = {
    "final": Key("str_list", None, doc="end-of-run columns (default: every metrics.csv [and morphology] column)"),
    "series": Key("str_list", [], doc="columns sampled at the times"),
    "time_column": Key("str", "time", choices=TIME_COLUMNS, doc="the clock of times"),
    "morphology": Key("bool", False, doc="measure each run's morphology (as spherofuse analyze does)"),
}
OUTPUT_STRUCTURED = ("times", "analyze")
#: Settings of the morphology of each run (the options of ``spherofuse analyze``, as study keys).
ANALYZE_KEYS = {
    "every": Key("int", 1, lo=1, doc="analyse every N-th frame"),
    "silhouette": Key("bool", True, doc="also measure the silhouette seen along view"),
    "silhouette_pixels": Key("int", 400, lo=32, hi=8192, doc="pixels across the silhouette's largest extent"),
    "particle_radius": Key("float", None, lo=0.0, lo_open=True, unit="length",
                           doc="ball radius of a particle (default: half the median spacing at rest)"),
    "radius_um": Key("float", None, lo=0.0, lo_open=True, unit="µm",
                     doc="spheroid radius in µm: adds µm columns for a run in simulation units"),
    "hours_per_time": Key("float", None, lo=0.0, lo_open=True, unit="h",
                          doc="hours per simulation time unit (default: the run's own, else 1)"),
}
ANALYZE_STRUCTURED = ("view", "thresholds")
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
    analyze: dict = field(default_factory=dict)   # validated ANALYZE_KEYS (+ view, thresholds) of the morphology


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
        raise InputError(f"{path}: not valid TOML ({' '.join(str(exc).split())})") from None
    except RecursionError:
        raise InputError(f"{path}: not valid TOML (nested too deeply)") from None


def load_base(raw: dict, section: dict, source: Path | None, where: str = "study") -> Scenario:
    """The base scenario: ``base`` file, inline ``[scenario]`` table, or the default doublet; plus ``[fixed]``.

    ``section`` is the validated ``[study]`` (or ``[calibration]``) table, whose ``base`` is None when absent.
    """
    if section.get("base") is not None and "scenario" in raw:
        raise InputError(f"{where}.base: give a base scenario file or an inline [scenario] table, not both")
    if section.get("base") is not None:
        p = Path(section["base"])
        if not p.is_absolute() and source is not None:
            p = source.parent / p
        if not p.is_file():
            raise InputError(f"{where}.base: {p} {'is not a file' if p.exists() else 'does not exist'}")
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


def _number(v: Any, where: str) -> float:
    return Key("float", None).coerce(where, v)


def _level_count(lo: float, hi: float, step: float) -> float:
    """Levels of the range [lo, hi] in steps of ``step`` (a float: may be astronomically large)."""
    return math.floor((hi - lo) / step + 1e-9) + 1


def _grid(lo: float, hi: float, step: float, include_max: bool) -> list[float]:
    n = int(_level_count(lo, hi, step))
    vals = [round(lo + k * step, 12) for k in range(n)]
    if include_max and abs(vals[-1] - hi) > 1e-9 * max(1.0, abs(hi)):
        vals.append(hi)
    return vals


def parse_axis(table: Any, i: int, base: Scenario, continuous_ok: bool = True, where: str | None = None) -> Axis:
    """Validate one ``[[axes]]`` table (``where``: its name in messages, default ``axes.<i>``)."""
    where = where or f"axes.{i}"
    given = table
    t = check_table(where, table, AXIS_KEYS, AXIS_STRUCTURED)
    if ("parameter" in t) == ("parameters" in t):
        raise InputError(f"{where}: give exactly one of parameter (a dotted path) or parameters (a list of paths)")
    shared = False
    if "parameter" in t:
        paths = expand_parameter(base, t["parameter"], f"{where}.parameter")
        shared = True
        name = t["name"] if t["name"] is not None else t["parameter"]
    else:
        plist = t["parameters"]
        if not isinstance(plist, list) or not plist:
            raise InputError(f"{where}.parameters: expected a non-empty list of dotted parameter paths")
        paths = [p for j, pat in enumerate(plist) for p in expand_parameter(base, pat, f"{where}.parameters.{j}")]
        if len(paths) != len(plist):
            raise InputError(f"{where}.parameters: wildcards are not allowed in a list of parameters")
        name = t["name"] if t["name"] is not None else "+".join(paths)
    if not name:
        raise InputError(f"{where}.name: expected a non-empty string")
    sample = base.get(paths[0])
    integer = isinstance(sample, int) and not isinstance(sample, bool)
    scale = t["scale"]
    axis = Axis(name=name, paths=paths, scale=scale, integer=integer)
    axis._shared = shared
    if "values" in t:
        for k in ("min", "max", "step", "num", "include_max"):
            if k in given:
                raise InputError(f"{where}.{k}: not allowed together with values")
        vals = t["values"]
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
        if t["min"] is None or t["max"] is None:
            raise InputError(f"{where}: give values = [...], or min and max (with step or num, or alone for "
                             "continuous sampling)")
        if not shared:
            raise InputError(f"{where}: a range needs a single parameter (or a wildcard); use values for several")
        lo, hi = t["min"], t["max"]
        if hi < lo:
            raise InputError(f"{where}: empty range (max {hi:g} < min {lo:g})")
        if t["step"] is not None and t["num"] is not None:
            raise InputError(f"{where}: give step or num, not both")
        if scale == "log" and lo <= 0:
            raise InputError(f"{where}.min: a log scale needs min > 0, got {lo:g}")
        if t["step"] is not None:
            n = _level_count(lo, hi, t["step"]) + bool(t["include_max"])
            if n > MAX_RUNS:
                raise InputError(f"{where}.step: {t['step']:g} over [{lo:g}, {hi:g}] makes {n:.4g} levels, more "
                                 f"than the {MAX_RUNS} runs allowed in one study; use a larger step")
            axis.levels = _grid(lo, hi, t["step"], t["include_max"])
        elif t["num"] is not None:
            num = t["num"]
            if num > MAX_RUNS:
                raise InputError(f"{where}.num: {num} levels, more than the {MAX_RUNS} runs allowed in one "
                                 "study; use fewer levels")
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
    if "labels" in t:
        labs = t["labels"]
        if axis.levels is None or not isinstance(labs, list) or len(labs) != len(axis.levels):
            raise InputError(f"{where}.labels: expected one label per value ({len(axis.levels or [])})")
        axis.labels = [str(x) for x in labs]
    return axis


def check_axis_values(axis: Axis, base: Scenario, where: str) -> None:
    """Refuse an axis whose values the scenario does not allow, before any run (a calibration samples them
    later, trial by trial): every level of a discrete axis; the ends and the middle of a continuous range
    (a boolean or choice key cannot take a range, and a bounded key's limits lie outside it or at an end)."""
    values = axis.levels if axis.discrete else [axis.from_unit(u) for u in (0.0, 0.5, 1.0)]
    for value in values:
        try:
            base.with_overrides(axis.overrides(value))
        except InputError as exc:
            span = "" if axis.discrete else f" (range {axis.lo:g} to {axis.hi:g})"
            raise InputError(f"{where}{span}: {exc}") from None


def parse_times(value: Any, where: str) -> list[float]:
    if not isinstance(value, list):
        raise InputError(f"{where}: expected a list of times")
    return [_number(t, f"{where}.{j}") for j, t in enumerate(value)]


def parse_analyze(table: Any, where: str) -> dict:
    """Validate the morphology settings (``[outputs.analyze]``, ``[calibration.analyze]``): :data:`ANALYZE_KEYS`,
    ``view`` (``"x"``, ``"y"``, ``"z"`` or a vector) and ``thresholds`` (three increasing sin²θ values in (0, 1])."""
    from ..analysis.profile import DEFAULT_THRESHOLDS

    a = check_table(where, table, ANALYZE_KEYS, ANALYZE_STRUCTURED)
    view = a.get("view", "z")
    named = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
    if isinstance(view, str) and view.lower() in named:
        a["view"] = named[view.lower()]
    else:
        vec = Key("vec3", None).coerce(f"{where}.view", view) if not isinstance(view, str) else None
        if vec is None or not math.hypot(*vec) > 0:
            raise InputError(f"{where}.view: got {view!r}; allowed: \"x\", \"y\", \"z\" or a non-zero list of 3 "
                             "numbers")
        norm = math.hypot(*vec)
        a["view"] = tuple(v / norm for v in vec)
    th = a.get("thresholds", list(DEFAULT_THRESHOLDS))
    ok = isinstance(th, list) and len(th) == 3 and all(
        isinstance(v, int | float) and not isinstance(v, bool) and 0.0 < v <= 1.0 for v in th)
    if not ok or not th[0] < th[1] < th[2]:
        raise InputError(f"{where}.thresholds: got {th!r}; allowed: three increasing sin²θ values in (0, 1] "
                         "(none|low|medium|complete), e.g. [0.02, 0.25, 0.75]")
    a["thresholds"] = tuple(float(v) for v in th)
    return a


def reject_morphology_args(table: dict, where: str) -> None:
    """``morphology_args`` (options of the analyze command line) became the table ``[<where>.analyze]``."""
    if "morphology_args" in table:
        raise InputError(f"{where}.morphology_args: replaced by the table [{where}.analyze] with keys "
                         f"{', '.join([*ANALYZE_KEYS, *ANALYZE_STRUCTURED])} (e.g. every = 10, silhouette = false)")


def parse_outputs(table: Any) -> Outputs:
    if isinstance(table, dict):
        reject_morphology_args(table, "outputs")
    t = check_table("outputs", table, OUTPUT_KEYS, OUTPUT_STRUCTURED)
    out = Outputs(final=t["final"], series=list(t["series"]), time_column=t["time_column"],
                  morphology=t["morphology"])
    out.times = parse_times(t.get("times", []), "outputs.times")
    if out.series and not out.times:
        raise InputError("outputs.times: series need the times to sample them at, e.g. times = [10.0, 50.0]")
    if len(out.series) * len(out.times) > MAX_SERIES_COLUMNS:
        raise InputError(f"outputs.times: {len(out.series)} series x {len(out.times)} times make "
                         f"{len(out.series) * len(out.times)} columns, more than the {MAX_SERIES_COLUMNS} allowed")
    if "analyze" in t and not out.morphology:
        raise InputError("outputs.analyze: settings of the morphology; set outputs.morphology = true to measure it")
    out.analyze = parse_analyze(t.get("analyze"), "outputs.analyze")
    return out


def morphology_available() -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec("spherofuse.analysis.morphology") is not None
    except (ImportError, ValueError):
        return False


def design_size(axes: list[Axis], sampling: str, samples: int | None) -> int:
    """The number of design points (before replicates), computed without building the design."""
    if not axes:
        return 1
    if sampling == "factorial":
        return math.prod(len(a.levels) if a.discrete else 1 for a in axes)
    if sampling == "one_at_a_time":
        return 1 + sum(len(a.levels) if a.discrete else 0 for a in axes)
    return int(samples or 0)


def bytes_per_point(base: Scenario) -> int:
    """A rough memory cost of one resolved point (its scenario and digest): ~3 times its JSON text."""
    return 3 * len(json.dumps(base.to_dict(), default=str)) + 500


def parse_study(raw: dict, source: Path | None = None) -> Study:
    """Validate a parsed study file (see the module docstring)."""
    if not isinstance(raw, dict):
        raise InputError("study: expected a TOML table at the top level")
    for k in raw:
        if k not in TOP_SECTIONS:
            raise InputError(f"{k}: unknown section; allowed: {', '.join(TOP_SECTIONS)}")
    section = check_table("study", raw.get("study"), STUDY_KEYS)
    base = load_base(raw, section, source)
    sampling = section["sampling"]
    samples = section["samples"]
    if sampling in ("latin_hypercube", "sobol") and samples is None:
        raise InputError(f"study.samples: sampling = {sampling} needs the number of samples")
    axes_raw = raw.get("axes", [])
    if not isinstance(axes_raw, list):
        raise InputError("axes: expected [[axes]] tables")
    sensitivity = "sensitivity" in raw
    continuous_ok = sampling in ("latin_hypercube", "sobol") or sensitivity  # SALib samples them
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
    replicates = section["replicates"]
    if not sensitivity:  # a sensitivity study's size is that of its SALib design (checked there)
        n = design_size(axes, sampling, samples)
        what = (f"{plural(n, 'design point')} ({sampling}) x {plural(replicates, 'replicate')}")
        check_run_count("study.samples" if sampling in ("latin_hypercube", "sobol") else
                        ("study.replicates" if n <= MAX_RUNS else "axes"), n * replicates, what,
                        bytes_per_point(base))
    return Study(name=section["name"] if section["name"] is not None else (source.stem if source else "study"),
                 description=section["description"], base=base, axes=axes, sampling=sampling,
                 samples=samples, seed=section["seed"], replicates=replicates,
                 outputs=parse_outputs(raw.get("outputs")), raw=raw, source=source)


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
