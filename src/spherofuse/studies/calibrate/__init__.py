"""``spherofuse calibrate``: find parameters whose runs reproduce a target (Optuna, trials in parallel on Dask).

A target file (TOML) has

``[calibration]``
    ``name``, ``base`` (scenario file; or an inline ``[scenario]``; default the default doublet), ``trials``
    (default 40), ``parallel`` (trials in flight; default the number of worker threads), ``sampler``
    (``cmaes``, the default: Optuna's CMA-ES; ``tpe``, ``random`` or ``qmc``), ``refine`` (with ``tpe``,
    ``random`` or ``qmc``: the fraction of the trials, default 0.4, that refine with CMA-ES warm-started from
    the exploration; 0 = the sampler throughout), ``seed``, ``time_column`` (``time``, ``time_h`` or ``frame``,
    for times of targets), ``delta_chi2`` (default 1, see below), ``morphology`` (measure each trial's
    morphology, as ``spherofuse analyze`` does, so targets may name morphology.csv columns).
``[calibration.analyze]``
    Settings of the morphology, as ``[outputs.analyze]`` of a study.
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

The work is split in three modules: :mod:`.targets` reads the target file and what a run gives for each
target, :mod:`.search` is the Optuna search (ask and tell, independent of where trials run), :mod:`.report`
writes the results.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from ...errors import InputError
from ..execute import Executor
from ..keys import plural
from ..spec import Point
from ..table import read_record
from ..worker import POINT_FILE, WorkerSettings
from .report import write_report
from .search import Search, values_to_overrides
from .targets import Calibration, Target, chi2_of, load_calibration, simulated_values

__all__ = ["Calibration", "Target", "chi2_of", "load_calibration", "run_calibration", "simulated_values"]


class _StudyFolder:
    """What :func:`spherofuse.studies.sweep.prepare_study_dir` writes beside a calibration's runs."""

    def __init__(self, cal: Calibration):
        self.source = cal.source
        self.name = cal.name
        self.base = cal.base


def run_calibration(target_path, out, *, trials: int | None = None, scheduler: str | None = None,
                    workers: int | None = None, in_process: bool = False, force: bool = False, quiet: bool = False):
    """Run the calibration and write its report; return the report dict (also ``calibration.json``).

    All input is checked first (target file, ``trials``, scheduler reachable), so bad input raises
    :class:`~spherofuse.errors.InputError` before anything is written or started.
    """
    from ...progress import progress_bar as tqdm
    from ..sweep import point_spec, prepare_study_dir

    cal = load_calibration(target_path, trials)
    settings = WorkerSettings(morphology=cal.morphology, analyze=dict(cal.analyze))
    executor = Executor(scheduler=scheduler, workers=workers, in_process=in_process,
                        settings=settings)  # reachability first
    study_dir = prepare_study_dir(out, force, _StudyFolder(cal))
    t0 = time.perf_counter()
    search = Search(cal.params, cal.trials, cal.sampler, cal.seed, cal.refine)
    restored = _restore(search, study_dir, cal)
    remaining = max(0, cal.trials - restored)
    failed = 0
    with (study_dir / "study.log").open("a", encoding="utf-8") as log:
        if remaining:
            with executor:
                parallel = cal.parallel or executor.slots
                if not quiet:
                    sys.stderr.write(f"calibration {cal.name}: {plural(cal.trials, 'trial')} ({restored} restored), "
                                     f"{parallel} in parallel on {executor.describe()}\n")
                bar = tqdm(total=remaining, desc=f"calibrate {cal.name}", unit="trial", disable=quiet,
                           file=sys.stderr, dynamic_ncols=True)
                asked = 0
                live: dict[int, object] = {}
                try:
                    while asked < remaining or executor.in_flight:
                        while asked < remaining and executor.in_flight < parallel:
                            trial = search.ask()
                            asked += 1
                            try:
                                sc = cal.base.with_overrides(values_to_overrides(cal.params, trial.params))
                            except InputError as exc:
                                search.tell(trial, None)
                                log.write(f"trial {trial.number} invalid scenario: {exc}\n")
                                failed += 1
                                bar.update(1)
                                continue
                            run_dir = study_dir / "runs" / sc.digest()
                            if read_record(run_dir) is not None:  # the same scenario ran before: reuse it
                                failed += _tell(search, trial, run_dir, cal, log)
                                bar.update(1)
                                continue
                            pt = Point(index=trial.number, replicate=0, values=dict(trial.params), scenario=sc,
                                       digest=sc.digest())
                            live[trial.number] = trial
                            executor.submit(point_spec(pt, run_dir))
                        if not executor.in_flight:
                            continue
                        spec, _ = executor.next_done()
                        trial = live.pop(spec["index"])
                        failed += _tell(search, trial, Path(spec["run_dir"]), cal, log)
                        bar.update(1)
                        best = search.best_value
                        bar.set_postfix_str(f"failed {failed} best chi2 {best:.4g}" if best is not None else
                                            f"failed {failed}")
                finally:
                    bar.close()
    return write_report(search.study, study_dir, cal, time.perf_counter() - t0, quiet)


def trial_chi2(run_dir: Path, cal: Calibration) -> tuple[float | None, str | None]:
    """The chi^2 of a finished trial's run folder, or (None, why it failed)."""
    rec = read_record(run_dir) or {}
    if rec.get("status") == "ok":
        value = chi2_of(simulated_values(run_dir, cal.targets, cal.time_column), cal.targets)
        if math.isfinite(value):
            return value, None
    return None, rec.get("error") or "the run ended before a target time"


def _tell(search: Search, trial, run_dir: Path, cal: Calibration, log) -> int:
    """Evaluate a finished trial from its run folder and tell the search; return 1 if it failed."""
    value, reason = trial_chi2(run_dir, cal)
    search.tell(trial, value)
    if value is not None:
        log.write(f"trial {trial.number} {run_dir.name} chi2 {value:.6g} {json.dumps(trial.params)}\n")
    else:
        log.write(f"trial {trial.number} {run_dir.name} failed: {reason}\n")
    log.flush()
    return int(value is None)


def _restore(search: Search, study_dir: Path, cal: Calibration) -> int:
    """Add the finished trials found on disk (matching this parameter space) to the search; return how many."""
    n = 0
    for d in sorted((study_dir / "runs").glob("*")):
        if not (d / POINT_FILE).exists():
            continue
        params = (read_record(d) or {}).get("params") or {}
        if not search.inside(params):
            continue
        try:
            sc = cal.base.with_overrides(values_to_overrides(cal.params, params))
        except (InputError, KeyError, TypeError, ValueError):
            continue
        if sc.digest() != d.name:  # the base or fixed values changed since: not a trial of this calibration
            continue
        search.restore(params, trial_chi2(d, cal)[0])
        n += 1
    return n
