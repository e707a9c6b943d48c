"""Reading a calibration: the target file (:func:`load_calibration`) and what a trial's run gives for each
target (:func:`simulated_values`, :func:`chi2_of`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...errors import InputError
from ...schema import Key
from ..keys import MAX_SEED, MAX_TRIALS, check_table
from ..spec import (
    TIME_COLUMNS,
    Axis,
    check_axis_values,
    load_base,
    load_toml,
    parse_analyze,
    parse_axis,
    reject_morphology_args,
)
from ..table import fmt_time, run_tables, series_value

SAMPLERS = ("tpe", "random", "qmc", "cmaes")
CAL_KEYS = {
    "name": Key("str", None, doc="label of the calibration (default: the target file's name)"),
    "description": Key("str", "", doc="free text"),
    "base": Key("str", None, doc="base scenario file, relative to the target file"),
    "trials": Key("int", 40, lo=1, doc="trials in all"),
    "parallel": Key("int", None, lo=1, hi=4096, doc="trials in flight (default: the workers' threads)"),
    "sampler": Key("str", "cmaes", choices=SAMPLERS, doc="Optuna sampler (cmaes: CMA-ES throughout)"),
    "seed": Key("int", 1, lo=0, hi=MAX_SEED, doc="seed of the samplers"),
    "time_column": Key("str", "time", choices=TIME_COLUMNS, doc="the clock of the targets' times"),
    "delta_chi2": Key("float", 1.0, lo=0.0, lo_open=True, doc="chi^2 above the best that bounds the intervals"),
    "morphology": Key("bool", False, doc="measure each trial's morphology so targets may name its columns"),
    "refine": Key("float", 0.4, lo=0.0, hi=1.0, hi_open=True,
                  doc="tpe, random, qmc: fraction of the trials refining with CMA-ES"),
}
CAL_STRUCTURED = ("analyze",)
TARGET_KEYS = {
    "metric": Key("str", None, doc="a metrics.csv or morphology.csv column"),
    "final": Key("float", None, doc="the value at the end of the run"),
    "file": Key("str", None, doc="a CSV with columns time, value[, sd]"),
}
TARGET_STRUCTURED = ("times", "values", "sd")
TOP = ("calibration", "scenario", "fixed", "parameters", "targets")


@dataclass
class Target:
    metric: str
    times: list[float] | None      # None: the final value
    values: list[float]
    sd: list[float]

    def label(self, k: int) -> str:
        return f"{self.metric}@{'final' if self.times is None else fmt_time(self.times[k])}"


@dataclass
class Calibration:
    name: str
    base: object
    params: list[Axis]
    targets: list[Target]
    trials: int
    parallel: int | None
    sampler: str
    seed: int
    time_column: str
    delta_chi2: float
    morphology: bool
    analyze: dict
    refine: float
    source: Path
    raw: dict


def _floats(v: Any, where: str) -> list[float]:
    number = Key("float", None)
    vals = v if isinstance(v, list) else [v]
    return [number.coerce(f"{where}.{j}", x) for j, x in enumerate(vals)]


def parse_target(t: Any, i: int, source: Path) -> Target:
    where = f"targets.{i}"
    t = check_table(where, t, TARGET_KEYS, TARGET_STRUCTURED)
    if not t["metric"]:
        raise InputError(f"{where}.metric: expected a column name of metrics.csv or morphology.csv")
    kinds = [k for k in ("times", "final", "file") if t.get(k) is not None]
    if len(kinds) != 1:
        raise InputError(f"{where}: give exactly one of times (+ values), final, or file")
    sd = None
    if t["file"] is not None:
        import pandas as pd

        p = Path(t["file"])
        p = p if p.is_absolute() else source.parent / p
        if not p.is_file():
            raise InputError(f"{where}.file: {p} is not a file")
        try:
            df = pd.read_csv(p)
        except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise InputError(f"{where}.file: cannot read {p} ({' '.join(str(exc).split())})") from None
        for c in ("time", "value"):
            if c not in df.columns:
                raise InputError(f"{where}.file: {p} lacks the column {c!r} (needs time, value, optional sd)")
        times = _floats(df["time"].tolist(), f"{where}.file.time")
        values = _floats(df["value"].tolist(), f"{where}.file.value")
        if not times:
            raise InputError(f"{where}.file: {p} holds no rows")
        if "sd" in df.columns:
            sd = _floats(df["sd"].tolist(), f"{where}.file.sd")
    elif "times" in t:
        times = _floats(t["times"], f"{where}.times")
        if "values" not in t:
            raise InputError(f"{where}.values: times need values (one per time)")
        values = _floats(t["values"], f"{where}.values")
        if len(values) != len(times) or not times:
            raise InputError(f"{where}.values: expected {len(times)} values, one per time, got {len(values)}")
    else:
        if "values" in t:
            raise InputError(f"{where}.values: not allowed with final")
        times = None
        values = [t["final"]]
    if "sd" in t:
        sd = _floats(t["sd"], f"{where}.sd")
        if len(sd) == 1:
            sd = sd * len(values)
    if sd is None:
        sd = [0.05 * abs(v) if v != 0 else 0.05 for v in values]
    if len(sd) != len(values):
        raise InputError(f"{where}.sd: expected one value or {len(values)}, got {len(sd)}")
    if any(s <= 0 for s in sd):
        raise InputError(f"{where}.sd: got {min(sd)!r}; allowed: standard deviations > 0")
    return Target(metric=t["metric"], times=times, values=values, sd=sd)


def load_calibration(path, trials: int | None = None) -> Calibration:
    """Validate a target file (see :mod:`spherofuse.studies.calibrate`); ``trials`` replaces its trials."""
    path = Path(path)
    raw = load_toml(path, "target")
    for k in raw:
        if k not in TOP:
            raise InputError(f"{k}: unknown section; allowed: {', '.join(TOP)}")
    given = raw.get("calibration", {})
    if isinstance(given, dict):
        reject_morphology_args(given, "calibration")
        if trials is not None:
            given = {**given, "trials": trials}
    c = check_table("calibration", given, CAL_KEYS, CAL_STRUCTURED)
    if c["trials"] > MAX_TRIALS:
        raise InputError(f"calibration.trials: {c['trials']} trials, more than the {MAX_TRIALS} allowed (Optuna "
                         f"keeps every trial in memory and its samplers slow down with their number)")
    base = load_base(raw, c, path, "calibration")
    plist = raw.get("parameters", [])
    if not isinstance(plist, list) or not plist:
        raise InputError("parameters: give at least one [[parameters]] table (parameter, min, max)")
    params = []
    for i, t in enumerate(plist):
        a = parse_axis(t, i, base, continuous_ok=True, where=f"parameters.{i}")
        if a.discrete and "values" not in t:
            raise InputError(f"parameters.{i}: give min and max (a continuous range) or values (choices)")
        check_axis_values(a, base, f"parameters.{i}")
        params.append(a)
    tl = raw.get("targets", [])
    if not isinstance(tl, list) or not tl:
        raise InputError("targets: give at least one [[targets]] table (metric with times and values, or final)")
    targets = [parse_target(t, i, path) for i, t in enumerate(tl)]
    if "analyze" in c and not c["morphology"]:
        raise InputError("calibration.analyze: settings of the morphology; set calibration.morphology = true")
    analyze = parse_analyze(c.get("analyze"), "calibration.analyze")
    if not c["morphology"]:
        _check_metric_names(base, targets, c["time_column"])
    return Calibration(name=c["name"] if c["name"] is not None else path.stem, base=base, params=params,
                       targets=targets, trials=c["trials"], parallel=c["parallel"], sampler=c["sampler"],
                       seed=c["seed"], time_column=c["time_column"], delta_chi2=c["delta_chi2"],
                       morphology=c["morphology"], analyze=analyze, refine=c["refine"], source=path, raw=raw)


def _check_metric_names(base, targets: list[Target], time_column: str) -> None:
    from ..spec import Outputs, Study
    from ..sweep import known_metric_columns

    known = known_metric_columns(Study(name="", description="", base=base, axes=[], sampling="factorial",
                                       samples=None, seed=0, replicates=1, outputs=Outputs(), raw={}))
    for i, t in enumerate(targets):
        if t.metric not in known:
            raise InputError(f"targets.{i}.metric: {t.metric}: not a metrics.csv column; available: "
                             f"{', '.join(sorted(known))} (or set calibration.morphology = true)")
    if time_column not in known:
        raise InputError(f"calibration.time_column: {time_column} is not a metrics.csv column here")


# ---- what a trial gives ---------------------------------------------------------------------------------
def simulated_values(run_dir: Path, targets: list[Target], time_column: str) -> list[list[float]]:
    """The simulated value of every target value, read from a trial's run folder (NaN where missing)."""
    metrics, morph = run_tables(run_dir)
    out = []
    for t in targets:
        src = metrics if metrics is not None and t.metric in metrics else morph
        if t.times is None:
            ok = src is not None and t.metric in src and len(src[t.metric])
            out.append([float(src[t.metric][-1]) if ok else math.nan])
        else:
            out.append([series_value(src, t.metric, time_column, tt) for tt in t.times])
    return out


def chi2_of(sim: list[list[float]], targets: list[Target]) -> float:
    """chi^2 = sum of ((simulated - target) / sd)^2 over every target value; NaN if one is missing."""
    total = 0.0
    for s, t in zip(sim, targets, strict=True):
        for v, y, sd in zip(s, t.values, t.sd, strict=True):
            if not math.isfinite(v):
                return math.nan
            total += ((v - y) / sd) ** 2
    return total
