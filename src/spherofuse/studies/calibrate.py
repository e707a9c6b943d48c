"""``spherofuse calibrate``: find parameters whose runs reproduce a target (Optuna, trials in parallel on Dask).

A target file (TOML) has

``[calibration]``
    ``name``, ``base`` (scenario file; or an inline ``[scenario]``; default the default doublet), ``trials``
    (default 40), ``parallel`` (trials in flight; default the number of worker threads), ``sampler`` (``tpe``,
    the default, ``random`` or ``qmc``), ``seed``, ``time_column`` (``time`` or ``time_h``, for times of targets),
    ``delta_chi2`` (default 1, see below), ``refine`` (fraction of the trials spent refining locally around the
    best after the global search, default 0.4: Gaussian steps in normalised parameters with the 1/5 success
    rule; 0 = Optuna's sampler throughout), ``morphology`` (run ``spherofuse analyze`` on each trial so targets
    may name morphology.csv columns), ``morphology_args`` (extra options of ``analyze``).
``[fixed]``
    As in a study.
``[[parameters]]``
    What to fit: ``parameter`` (dotted path, ``*`` allowed), ``min``, ``max``, optional ``scale = "log"``,
    ``name``; or ``values`` (a categorical choice).
``[[targets]]``
    ``metric`` (a metrics.csv or morphology.csv column) and either ``times`` + ``values`` (measurements at given
    times), ``final`` (a value at the end of the run: a desired final shape) or ``file`` (a CSV with columns
    ``time``, ``value`` and optionally ``sd``); ``sd`` (scalar or one per value; default 5 % of each value's
    magnitude) weighs each residual.

The objective of a trial is chi^2 = sum over every target value of ((simulated - target) / sd)^2.  A trial whose
run fails (unstable) or ends before a target time is a failed trial.  How well a parameter is constrained: the
range of its values over the trials with chi^2 <= chi^2_best + ``delta_chi2`` (with ``sd`` the measurement
standard deviations, delta_chi2 = 1 bounds the 68 % profile-likelihood interval of one parameter, as sampled by
the trials), given also as a fraction of the search range: below 0.25 "well constrained", below 0.75 "partly
constrained", else "unconstrained" (fewer than 3 trials in the region: "too few trials near the best").

Trials are keyed by the digest of their resolved scenario in ``DIR/runs/``; rerunning into the same folder
restores the finished trials into the Optuna study and runs only the remaining ones.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, SpherofuseError
from .execute import Executor
from .spec import Axis, _check_keys, expand_parameter, load_base, load_toml, parse_axis
from .sweep import prepare_study_dir
from .table import fmt_time, read_record, run_tables, series_value
from .worker import POINT_FILE

CAL_KEYS = ("name", "description", "base", "trials", "parallel", "sampler", "seed", "time_column", "delta_chi2",
            "morphology", "morphology_args", "refine")
TARGET_KEYS = ("metric", "times", "values", "final", "file", "sd")
TOP = ("calibration", "scenario", "fixed", "parameters", "targets")
SAMPLERS = ("tpe", "random", "qmc")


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
    morphology_args: list
    refine: float
    source: Path
    raw: dict

    @property
    def study_name(self) -> str:  # for prepare_study_dir
        return self.name


def _floats(v, where: str) -> list[float]:
    vals = v if isinstance(v, list) else [v]
    out = []
    for j, x in enumerate(vals):
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise InputError(f"{where}.{j}: expected a finite number, got {x!r}")
        out.append(float(x))
    return out


def parse_target(t, i: int, source: Path) -> Target:
    where = f"targets.{i}"
    t = _check_keys(t, TARGET_KEYS, where)
    if not isinstance(t.get("metric"), str) or not t["metric"]:
        raise InputError(f"{where}.metric: expected a column name of metrics.csv or morphology.csv")
    kinds = [k for k in ("times", "final", "file") if k in t]
    if len(kinds) != 1:
        raise InputError(f"{where}: give exactly one of times (+ values), final, or file")
    sd = None
    if "file" in t:
        import pandas as pd

        p = Path(t["file"])
        p = p if p.is_absolute() else source.parent / p
        try:
            df = pd.read_csv(p)
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise InputError(f"{where}.file: cannot read {p} ({exc})") from None
        for c in ("time", "value"):
            if c not in df.columns:
                raise InputError(f"{where}.file: {p} lacks the column {c!r} (needs time, value, optional sd)")
        times = _floats(df["time"].tolist(), f"{where}.file.time")
        values = _floats(df["value"].tolist(), f"{where}.file.value")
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
        values = _floats(t["final"], f"{where}.final")[:1]
    if "sd" in t:
        sd = _floats(t["sd"], f"{where}.sd")
        if len(sd) == 1:
            sd = sd * len(values)
    if sd is None:
        sd = [0.05 * abs(v) if v != 0 else 0.05 for v in values]
    if len(sd) != len(values):
        raise InputError(f"{where}.sd: expected one value or {len(values)}, got {len(sd)}")
    if any(s <= 0 for s in sd):
        raise InputError(f"{where}.sd: standard deviations must be > 0")
    return Target(metric=t["metric"], times=times, values=values, sd=sd)


def load_calibration(path, trials: int | None = None) -> Calibration:
    path = Path(path)
    raw = load_toml(path, "target")
    for k in raw:
        if k not in TOP:
            raise InputError(f"{k}: unknown section; allowed: {', '.join(TOP)}")
    c = _check_keys(raw.get("calibration", {}), CAL_KEYS, "calibration")
    base = load_base(raw, c, path, "calibration")
    plist = raw.get("parameters", [])
    if not isinstance(plist, list) or not plist:
        raise InputError("parameters: give at least one [[parameters]] table (parameter, min, max)")
    params = []
    for i, t in enumerate(plist):
        try:
            a = parse_axis(t, i, base, continuous_ok=True)
        except InputError as exc:
            raise InputError(str(exc).replace("axes.", "parameters.", 1)) from None
        if a.discrete and a.lo is None and "values" not in t:
            raise InputError(f"parameters.{i}: give min and max (a continuous range) or values (choices)")
        params.append(a)
    tl = raw.get("targets", [])
    if not isinstance(tl, list) or not tl:
        raise InputError("targets: give at least one [[targets]] table (metric with times and values, or final)")
    targets = [parse_target(t, i, path) for i, t in enumerate(tl)]
    n = trials if trials is not None else c.get("trials", 40)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"calibration.trials: expected an integer >= 1, got {n!r}")
    par = c.get("parallel")
    if par is not None and (isinstance(par, bool) or not isinstance(par, int) or par < 1):
        raise InputError(f"calibration.parallel: expected an integer >= 1, got {par!r}")
    sampler = c.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        raise InputError(f"calibration.sampler: unknown sampler {sampler!r}; allowed: {', '.join(SAMPLERS)}")
    tc = c.get("time_column", "time")
    if tc not in ("time", "time_h", "frame"):
        raise InputError(f"calibration.time_column: must be one of 'time', 'time_h', 'frame', got {tc!r}")
    d = c.get("delta_chi2", 1.0)
    if isinstance(d, bool) or not isinstance(d, int | float) or d <= 0:
        raise InputError(f"calibration.delta_chi2: expected a number > 0, got {d!r}")
    refine = c.get("refine", 0.4)
    if isinstance(refine, bool) or not isinstance(refine, int | float) or not 0 <= refine < 1:
        raise InputError(f"calibration.refine: expected a fraction in [0, 1), got {refine!r}")
    seed = c.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"calibration.seed: expected an integer >= 0, got {seed!r}")
    morph = bool(c.get("morphology", False))
    margs = c.get("morphology_args", [])
    if not isinstance(margs, list) or not all(isinstance(x, str) for x in margs):
        raise InputError("calibration.morphology_args: expected a list of strings, e.g. [\"--every\", \"10\"]")
    if morph:
        from .spec import morphology_available

        if not morphology_available():
            raise InputError("calibration.morphology: the analyze verb is not available in this installation")
    if not morph:
        _check_metric_names(base, targets, tc)
    return Calibration(name=str(c.get("name", path.stem)), base=base, params=params, targets=targets, trials=n,
                       parallel=par, sampler=sampler, seed=seed, time_column=tc, delta_chi2=float(d),
                       morphology=morph, morphology_args=list(margs), refine=float(refine), source=path,
                       raw=raw)


def _check_metric_names(base, targets: list[Target], time_column: str) -> None:
    from .spec import Study
    from .sweep import known_metric_columns

    known = known_metric_columns(Study(name="", description="", base=base, axes=[], sampling="factorial",
                                       samples=None, seed=0, replicates=1, outputs=None, raw={}))
    for i, t in enumerate(targets):
        if t.metric not in known:
            raise InputError(f"targets.{i}.metric: {t.metric}: not a metrics.csv column; available: "
                             f"{', '.join(sorted(known))} (or set calibration.morphology = true)")
    if time_column not in known:
        raise InputError(f"calibration.time_column: {time_column} is not a metrics.csv column here")


# ---- objective -----------------------------------------------------------------------------------------
def simulated_values(run_dir: Path, targets: list[Target], time_column: str) -> list[list[float]]:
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
    total = 0.0
    for s, t in zip(sim, targets, strict=True):
        for v, y, sd in zip(s, t.values, t.sd, strict=True):
            if not math.isfinite(v):
                return math.nan
            total += ((v - y) / sd) ** 2
    return total


# ---- the search ----------------------------------------------------------------------------------------
def _distributions(params: list[Axis]) -> dict:
    import optuna

    d = {}
    for a in params:
        if a.discrete:
            d[a.name] = optuna.distributions.CategoricalDistribution(
                [json.dumps(v) if isinstance(v, list) else v for v in a.levels])
        elif a.integer:
            d[a.name] = optuna.distributions.IntDistribution(int(math.ceil(a.lo)), int(math.floor(a.hi)),
                                                             log=a.scale == "log")
        else:
            d[a.name] = optuna.distributions.FloatDistribution(a.lo, a.hi, log=a.scale == "log")
    return d


def _sampler(name: str, seed: int):
    import optuna

    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "qmc":
        return optuna.samplers.QMCSampler(seed=seed, scramble=True)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=8)


def _overrides(cal: Calibration, values: dict) -> dict:
    o = {}
    for a in cal.params:
        v = values[a.name]
        if isinstance(v, str) and a.discrete and v.startswith("["):
            v = json.loads(v)
        o.update(a.overrides(v))
    return o


def run_calibration(target_path, out, *, trials: int | None = None, scheduler: str | None = None,
                    workers: int | None = None, in_process: bool = False, force: bool = False, quiet: bool = False):
    """Run the calibration and write its report; return the report dict (also ``calibration.json``)."""
    import optuna
    from tqdm import tqdm

    from .spec import Point
    from .sweep import point_spec

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    cal = load_calibration(target_path, trials)
    dists = _distributions(cal.params)
    executor = Executor(scheduler=scheduler, workers=workers, in_process=in_process)  # reachability first
    prep = _PrepStudy(cal)
    study_dir = prepare_study_dir(out, force, prep)
    t0 = time.perf_counter()
    study = optuna.create_study(direction="minimize", sampler=_sampler(cal.sampler, cal.seed))
    restored = _restore(study, study_dir, cal, dists)
    remaining = max(0, cal.trials - restored)
    log = (study_dir / "study.log").open("a", encoding="utf-8")
    failed = 0
    if remaining:
        with executor:
            parallel = cal.parallel or executor.slots
            if not quiet:
                sys.stderr.write(f"calibration {cal.name}: {cal.trials} trials ({restored} restored), "
                                 f"{parallel} in parallel on {executor.describe()}\n")
            bar = tqdm(total=remaining, desc=f"calibrate {cal.name}", unit="trial", disable=quiet, file=sys.stderr,
                       dynamic_ncols=True)
            asked = 0
            live: dict[int, object] = {}
            refiner = _Refiner(cal)
            n_explore = max(1, int(round(cal.trials * (1.0 - cal.refine))))
            try:
                while asked < remaining or executor.in_flight:
                    while asked < remaining and executor.in_flight < parallel:
                        best_now = _best_value(study)
                        refining = (refiner.params and best_now is not None
                                    and len(study.trials) >= n_explore)
                        if refining:
                            study.enqueue_trial(refiner.propose(study.best_params))
                        trial = study.ask(dists)
                        if refining:
                            refiner.origin[trial.number] = best_now
                        asked += 1
                        try:
                            sc = cal.base.with_overrides(_overrides(cal, trial.params))
                        except InputError as exc:
                            study.tell(trial, state=optuna.trial.TrialState.FAIL)
                            log.write(f"trial {trial.number} invalid scenario: {exc}\n")
                            failed += 1
                            bar.update(1)
                            continue
                        run_dir = study_dir / "runs" / sc.digest()
                        if read_record(run_dir) is not None:  # the same scenario ran before: reuse it
                            failed += _tell(study, trial, run_dir, cal, log)
                            bar.update(1)
                            continue
                        pt = Point(index=trial.number, replicate=0, values=dict(trial.params), scenario=sc,
                                   digest=sc.digest())
                        spec = point_spec(pt, run_dir, cal.morphology, cal.morphology_args)
                        spec["trial"] = trial.number
                        live[trial.number] = trial
                        executor.submit(spec)
                    if not executor.in_flight:
                        continue
                    spec, rec = executor.next_done()
                    trial = live.pop(spec["index"])
                    failed += _tell(study, trial, Path(spec["run_dir"]), cal, log)
                    if trial.number in refiner.origin:
                        v = study.trials[trial.number].value
                        refiner.update(v is not None and v < refiner.origin.pop(trial.number))
                    bar.update(1)
                    best = _best_value(study)
                    bar.set_postfix_str(f"failed {failed} best chi2 {best:.4g}" if best is not None else
                                        f"failed {failed}")
            finally:
                bar.close()
    log.close()
    report = write_report(study, study_dir, cal, dists, time.perf_counter() - t0, quiet)
    return report


class _PrepStudy:
    """The bits of a study that :func:`prepare_study_dir` writes (the target file and the base scenario)."""

    def __init__(self, cal: Calibration):
        self.source = cal.source
        self.name = cal.name
        self.base = cal.base


def _best_value(study) -> float | None:
    try:
        return study.best_value
    except ValueError:
        return None


def _tell(study, trial, run_dir: Path, cal: Calibration, log) -> int:
    """Evaluate a finished trial from its run folder and tell Optuna; return 1 if it failed."""
    import optuna

    rec = read_record(run_dir) or {}
    value = math.nan
    if rec.get("status") == "ok":
        value = chi2_of(simulated_values(run_dir, cal.targets, cal.time_column), cal.targets)
    if math.isfinite(value):
        study.tell(trial, value)
        log.write(f"trial {trial.number} {run_dir.name} chi2 {value:.6g} {json.dumps(trial.params)}\n")
        log.flush()
        return 0
    study.tell(trial, state=optuna.trial.TrialState.FAIL)
    reason = rec.get("error") or "the run ended before a target time"
    log.write(f"trial {trial.number} {run_dir.name} failed: {reason}\n")
    log.flush()
    return 1


def _inside(dist, value) -> bool:
    """Whether ``value`` lies in an Optuna distribution (a restored trial must belong to this search space)."""
    if hasattr(dist, "choices"):
        return value in dist.choices
    return isinstance(value, int | float) and dist.low <= value <= dist.high


def _restore(study, study_dir: Path, cal: Calibration, dists: dict) -> int:
    """Add the finished trials found on disk (matching this parameter space) to ``study``; return how many."""
    import optuna

    n = 0
    for d in sorted((study_dir / "runs").glob("*")):
        if not (d / POINT_FILE).exists():
            continue
        rec = read_record(d)
        params = (rec or {}).get("params") or {}
        if set(params) != set(dists):
            continue
        try:
            sc = cal.base.with_overrides(_overrides(cal, params))
        except (InputError, KeyError, TypeError, ValueError):
            continue
        if sc.digest() != d.name:  # the base or fixed values changed since: not a trial of this calibration
            continue
        if not all(_inside(dists[k], params[k]) for k in dists):
            continue
        value = chi2_of(simulated_values(d, cal.targets, cal.time_column), cal.targets) \
            if rec.get("status") == "ok" else math.nan
        if math.isfinite(value):
            study.add_trial(optuna.trial.create_trial(params=params, distributions=dists, value=value))
        else:
            study.add_trial(optuna.trial.create_trial(params=params, distributions=dists,
                                                      state=optuna.trial.TrialState.FAIL))
        n += 1
    return n


# ---- report ---------------------------------------------------------------------------------------------
def constraints(trials_df, cal: Calibration, best_chi2: float) -> dict:
    """Per parameter: the interval of values over trials within delta_chi2 of the best, and a verdict."""
    ok = trials_df[trials_df.state == "COMPLETE"]
    near = ok[ok.chi2 <= best_chi2 + cal.delta_chi2]
    out = {}
    for a in cal.params:
        col = f"param_{a.name}"
        if a.discrete:
            vals = sorted({str(v) for v in near[col]})
            out[a.name] = {"values_within": vals, "n_within": int(len(near)),
                           "verdict": "well constrained" if len(vals) == 1 and len(near) >= 3 else
                           ("too few trials near the best" if len(near) < 3 else "partly constrained")}
            continue
        v = near[col].to_numpy(float)
        lo, hi = float(v.min()), float(v.max())
        if a.scale == "log":
            frac = (math.log(hi) - math.log(lo)) / (math.log(a.hi) - math.log(a.lo))
        else:
            frac = (hi - lo) / (a.hi - a.lo)
        if len(near) < 3:
            verdict = "too few trials near the best"
        elif frac < 0.25:
            verdict = "well constrained"
        elif frac < 0.75:
            verdict = "partly constrained"
        else:
            verdict = "unconstrained"
        out[a.name] = {"low": lo, "high": hi, "fraction_of_range": frac, "n_within": int(len(near)),
                       "verdict": verdict}
    return out


def _to_u(a: Axis, v):
    """A continuous parameter's value(s) normalised to its search range (log axes on a log scale)."""
    v = np.asarray(v, float)
    if a.scale == "log":
        return (np.log(v) - math.log(a.lo)) / (math.log(a.hi) - math.log(a.lo))
    return (v - a.lo) / (a.hi - a.lo)


class _Refiner:
    """Local refinement after the global search: Gaussian steps of size sigma (normalised units) around the best
    trial (sigma starts at 0.05), adapted by the 1/5 success rule (x2 on an improvement, x2^(-1/4) otherwise)."""

    def __init__(self, cal: Calibration):
        self.params = [a for a in cal.params if not a.discrete]
        self.sigma = 0.05
        self.rng = np.random.default_rng(cal.seed + 7919)
        self.origin: dict[int, float] = {}  # trial number -> best chi2 when it was proposed

    def propose(self, best_params: dict) -> dict:
        p = dict(best_params)
        for a in self.params:
            u = float(_to_u(a, best_params[a.name])) + self.sigma * self.rng.standard_normal()
            u = abs(u) % 2.0
            u = 2.0 - u if u > 1.0 else u  # reflect into [0, 1]
            v = a.from_unit(u)
            p[a.name] = min(max(v, a.lo), a.hi) if not a.integer else min(max(v, math.ceil(a.lo)), math.floor(a.hi))
        return p

    def update(self, improved: bool) -> None:
        self.sigma = min(0.3, max(1e-4, self.sigma * (2.0 if improved else 2.0 ** -0.25)))


def quadratic_fit(trials_df, cal: Calibration) -> dict | None:
    """Fit chi^2 ~ c + (u - u0)^T A (u - u0) to the best trials (u: parameters normalised to [0, 1], log ones on
    a log axis); with A positive definite, the 1-sigma covariance is A^-1 (delta chi^2 = 1).  None if the fit is
    not possible (categorical parameters, too few trials) or A is not positive definite (a flat direction)."""
    if any(a.discrete for a in cal.params):
        return None
    ok = trials_df[trials_df.state == "COMPLETE"].sort_values("chi2")
    d = len(cal.params)
    nq = (d + 1) * (d + 2) // 2
    m = min(len(ok), max(3 * nq, 10))
    if m < nq + 2:
        return None
    ok = ok.iloc[:m]

    u = np.column_stack([_to_u(a, ok[f"param_{a.name}"]) for a in cal.params])
    y = ok.chi2.to_numpy(float)
    cols = [np.ones(m)] + [u[:, i] for i in range(d)]
    pairs = [(i, j) for i in range(d) for j in range(i, d)]
    cols += [u[:, i] * u[:, j] for i, j in pairs]
    # weighted least squares, weights 1 / (1 + chi2 - chi2_best): the fit follows the trials near the minimum,
    # where chi^2 is closest to quadratic, rather than the far ones, whose chi^2 is large
    wt = 1.0 / (1.0 + y - y[0])
    design = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(design * wt[:, None], y * wt, rcond=None)
    b = coef[1:1 + d]
    a_mat = np.zeros((d, d))
    for k, (i, j) in enumerate(pairs):
        c = coef[1 + d + k]
        if i == j:
            a_mat[i, i] = c
        else:
            a_mat[i, j] = a_mat[j, i] = c / 2
    w = np.linalg.eigvalsh(a_mat)
    if not np.all(w > 0):
        return None
    u0 = np.linalg.solve(2 * a_mat, -b)
    cov = np.linalg.inv(a_mat)
    # trust the fit only where it describes the trials: a good fit (weighted R^2 >= 0.9), a minimum inside the search
    # box and not below zero by more than the noise of the fit, near the best trials
    pred = design @ coef
    ybar = float(np.sum(wt * y) / np.sum(wt))
    r2 = 1.0 - float(np.sum(wt * (y - pred) ** 2)) / max(float(np.sum(wt * (y - ybar) ** 2)), 1e-300)
    chi2_min = float(coef[0] + b @ u0 / 2)
    rms = math.sqrt(float(np.sum(wt * (y - pred) ** 2) / np.sum(wt)))
    if r2 < 0.9 or np.any(u0 < -0.05) or np.any(u0 > 1.05) or chi2_min < -max(1.0, 2 * rms) \
            or float(np.max(np.abs(u0 - u[0]))) > 0.25:
        return None
    out = {}
    for i, a in enumerate(cal.params):
        su = math.sqrt(cov[i, i])
        if a.scale == "log":
            centre = math.exp(math.log(a.lo) + u0[i] * (math.log(a.hi) - math.log(a.lo)))
            sd = centre * su * (math.log(a.hi) - math.log(a.lo))
        else:
            centre = a.lo + u0[i] * (a.hi - a.lo)
            sd = su * (a.hi - a.lo)
        out[a.name] = {"centre": centre, "sd": sd, "fraction_of_range": 2 * su, "inside": bool(0 <= u0[i] <= 1)}
    return out


def trials_table(study, study_dir: Path, cal: Calibration):
    import pandas as pd

    rows = []
    for t in study.trials:
        row = {"trial": t.number, "state": t.state.name, "chi2": t.value if t.value is not None else math.nan}
        for a in cal.params:
            row[f"param_{a.name}"] = t.params.get(a.name)
        try:
            sc = cal.base.with_overrides(_overrides(cal, t.params))
            row["run_dir"] = f"runs/{sc.digest()}"
            rec = read_record(study_dir / row["run_dir"]) or {}
            row["error"] = rec.get("error")
        except InputError as exc:
            row["run_dir"], row["error"] = None, str(exc)
        rows.append(row)
    return pd.DataFrame(rows)


def write_report(study, study_dir: Path, cal: Calibration, dists: dict, elapsed: float, quiet: bool) -> dict:
    from ..io.files import atomic_path
    from .table import write_table

    df = trials_table(study, study_dir, cal)
    write_table(df, study_dir, "trials")
    best = _best_value(study)
    if best is None:
        raise SpherofuseError(f"no trial succeeded (see {study_dir / 'trials.csv'}, column error)")
    bt = study.best_trial
    sc = cal.base.with_overrides(_overrides(cal, bt.params))
    best_dir = study_dir / "runs" / sc.digest()
    sim = simulated_values(best_dir, cal.targets, cal.time_column)
    residuals = []
    for s, t in zip(sim, cal.targets, strict=True):
        for k, (v, y, sd) in enumerate(zip(s, t.values, t.sd, strict=True)):
            residuals.append({"target": t.label(k), "target_value": y, "sd": sd, "simulated": v,
                              "residual_sd": (v - y) / sd})
    n_values = len(residuals)
    report = {"name": cal.name, "trials": len(df), "complete": int((df.state == "COMPLETE").sum()),
              "failed": int((df.state == "FAIL").sum()), "best_trial": bt.number, "best_chi2": best,
              "best_chi2_per_value": best / n_values, "best_parameters": dict(bt.params),
              "best_run_dir": str(best_dir.relative_to(study_dir)), "residuals": residuals,
              "constraints": constraints(df, cal, best), "delta_chi2": cal.delta_chi2, "elapsed_s": elapsed}
    quad = quadratic_fit(df, cal)
    for name, c in report["constraints"].items():
        if quad is not None:
            c["quadratic"] = quad[name]
            frac = quad[name]["fraction_of_range"]
            c["verdict"] = ("well constrained" if frac < 0.25 else "partly constrained" if frac < 0.75
                            else "unconstrained")
        elif c.get("verdict") == "too few trials near the best":
            pass
    with atomic_path(study_dir / "calibration.json") as tmp:
        tmp.write_text(json.dumps(report, indent=1, default=str), encoding="utf-8")
    with atomic_path(study_dir / "best_scenario.toml") as tmp:
        tmp.write_text(sc.to_toml(), encoding="utf-8")
    near = df[(df.state == "COMPLETE") & (df.chi2 <= best + cal.delta_chi2)]
    fit_plot(study_dir, cal, best_dir, [study_dir / r for r in near.run_dir if r], study_dir / "fit.png")
    if not quiet:
        sys.stdout.write(f"best trial {bt.number}: chi2 {best:.4g} ({best / n_values:.3g} per target value)\n")
        for name, v in bt.params.items():
            c = report["constraints"][name]
            rng = (f"[{c['low']:.4g}, {c['high']:.4g}] ({100 * c['fraction_of_range']:.0f} % of the range)"
                   if "low" in c else ", ".join(c["values_within"]))
            q = c.get("quadratic")
            qs = f"; quadratic fit {q['centre']:.5g} +- {q['sd']:.3g}" if q else ""
            sys.stdout.write(f"  {name} = {v if isinstance(v, str) else f'{v:.6g}'}: within delta chi2 "
                             f"{cal.delta_chi2:g}: {rng}, {c['n_within']} trials{qs}: {c['verdict']}\n")
        sys.stderr.write(f"wrote {study_dir}/calibration.json, best_scenario.toml, trials.csv, fit.png\n")
    return report


def fit_plot(study_dir: Path, cal: Calibration, best_dir: Path, near_dirs: list[Path], path: Path) -> None:
    """Target (points with sd bars) against the best trial's simulation, with the near-best trials in grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io.files import atomic_path

    n = len(cal.targets)
    fig, axes = plt.subplots(1, n, figsize=(4.5 * n, 3.4), squeeze=False)
    for k, t in enumerate(cal.targets):
        ax = axes[0][k]
        if t.times is None:
            for j, d in enumerate(near_dirs[:50]):
                v = simulated_values(d, [t], cal.time_column)[0][0]
                ax.plot([1], [v], "o", color="0.75", ms=4, label="near-best trials" if j == 0 else None)
            v = simulated_values(best_dir, [t], cal.time_column)[0][0]
            ax.errorbar([0], t.values, yerr=t.sd, fmt="s", color="k", capsize=3, label="target")
            ax.plot([1], [v], "o", color="C3", label="best simulation")
            ax.set_xticks([0, 1])
            ax.set_xticklabels(["target", "simulated"])
            ax.set_xlim(-0.6, 1.6)
        else:
            for j, d in enumerate(near_dirs[:50]):
                m, _ = run_tables(d)
                if m is not None and t.metric in m:
                    ax.plot(m[cal.time_column], m[t.metric], color="0.8", lw=0.8,
                            label="near-best trials" if j == 0 else None)
            metrics, morph = run_tables(best_dir)
            src = metrics if metrics is not None and t.metric in metrics else morph
            if src is not None and t.metric in src:
                ax.plot(src[cal.time_column], src[t.metric], color="C3", label="best simulation")
            ax.errorbar(t.times, t.values, yerr=t.sd, fmt="o", color="k", capsize=3, label="target")
            ax.set_xlabel(cal.time_column)
        ax.set_ylabel(t.metric)
        ax.set_title(t.metric, fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(f"calibration {cal.name}")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


__all__ = ["load_calibration", "run_calibration", "chi2_of", "simulated_values", "expand_parameter"]
