"""Optimising a calibration: the Optuna search (explore, then refine with CMA-ES) independent of how trials run.

:class:`Search` is driven by ask-and-tell: ``ask()`` a trial, run it anywhere, ``tell()`` its chi^2 (or None for
a failed trial).
``sampler = "cmaes"`` (the default) is Optuna's :class:`~optuna.samplers.CmaEsSampler` throughout.  With
``tpe``, ``random`` or ``qmc``, the first ``1 - refine`` of the trials explore with that sampler and the rest
refine with CMA-ES warm-started from the exploration's trials (Optuna's ``source_trials``: mean, step and
covariance from the best of them).  ``benchmarks/bench_studies_calibrate_search.py`` compares these on cheap
analytic problems with the hand-written (1+1)-ES refiner they replaced: CMA-ES throughout gives the lowest
median chi^2 in 5 of its 6 problem-and-budget cases (docs/studies.md has the table).
"""

from __future__ import annotations

import json
import math
from typing import Any

from ..spec import Axis

#: Random trials before TPE models the objective.
TPE_STARTUP_TRIALS = 8


def distributions(params: list[Axis]) -> dict:
    """The Optuna distribution of each parameter (categorical for values, int for integer parameters)."""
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


def explore_sampler(name: str, seed: int):
    """The Optuna sampler of the exploration: ``tpe``, ``random``, ``qmc`` or ``cmaes``."""
    import optuna

    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "qmc":
        return optuna.samplers.QMCSampler(seed=seed, scramble=True)
    if name == "cmaes":  # categorical parameters, which CMA-ES cannot sample, are left to TPE
        return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=1,
                                            independent_sampler=explore_sampler("tpe", seed))
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, n_startup_trials=TPE_STARTUP_TRIALS)


def values_to_overrides(params: list[Axis], values: dict) -> dict:
    """The scenario overrides of a trial's parameter values (categorical vectors travel as JSON text)."""
    o = {}
    for a in params:
        v = values[a.name]
        if isinstance(v, str) and a.discrete and v.startswith("["):
            v = json.loads(v)
        o.update(a.overrides(v))
    return o


class Search:
    """Ask-and-tell search over ``params`` for ``trials`` trials (see the module docstring).

    Parameters
    ----------
    params : the calibrated parameters
    trials : the budget, in trials
    sampler : the exploration's sampler (:func:`explore_sampler`)
    seed : seed of every sampler
    refine : with ``tpe``, ``random`` or ``qmc``: the fraction of the budget refining with CMA-ES (0: the
        sampler throughout)
    """

    def __init__(self, params: list[Axis], trials: int, sampler: str = "cmaes", seed: int = 1,
                 refine: float = 0.4):
        import optuna

        optuna.logging.set_verbosity(optuna.logging.ERROR)
        self.params = params
        self.dists = distributions(params)
        self.seed = seed
        self.sampler = sampler
        self.study = optuna.create_study(direction="minimize", sampler=explore_sampler(sampler, seed))
        continuous = any(not a.discrete for a in params)
        self.n_explore = trials if (refine <= 0 or not continuous or sampler == "cmaes") else \
            max(1, int(round(trials * (1.0 - refine))))
        self.refining = False

    # ---- state -----------------------------------------------------------------------------------------
    @property
    def best_value(self) -> float | None:
        try:
            return self.study.best_value
        except ValueError:
            return None

    def inside(self, params: dict) -> bool:
        """Whether a restored trial's parameters belong to this search space."""
        if set(params) != set(self.dists):
            return False
        for k, dist in self.dists.items():
            v = params[k]
            if hasattr(dist, "choices"):
                if v not in dist.choices:
                    return False
            elif not (isinstance(v, int | float) and dist.low <= v <= dist.high):
                return False
        return True

    def restore(self, params: dict, value: float | None) -> None:
        """Add a finished trial (from an earlier run of the same calibration); ``value`` None: it failed."""
        import optuna

        if value is not None and math.isfinite(value):
            self.study.add_trial(optuna.trial.create_trial(params=params, distributions=self.dists, value=value))
        else:
            self.study.add_trial(optuna.trial.create_trial(params=params, distributions=self.dists,
                                                           state=optuna.trial.TrialState.FAIL))

    # ---- ask and tell ----------------------------------------------------------------------------------
    def ask(self):
        """The next trial (an :class:`optuna.Trial`; its ``params`` are the values to run)."""
        if not self.refining and len(self.study.trials) >= self.n_explore and self.best_value is not None:
            self.study.sampler = self._refiner()
            self.refining = True
        return self.study.ask(self.dists)

    def tell(self, trial, value: float | None) -> None:
        """The chi^2 of a finished trial; None or NaN: the trial failed."""
        import optuna

        if value is not None and math.isfinite(value):
            self.study.tell(trial, value)
        else:
            self.study.tell(trial, state=optuna.trial.TrialState.FAIL)

    def _refiner(self):
        """CMA-ES warm-started from the trials so far (categorical parameters: the exploration's sampler)."""
        import warnings

        import optuna

        done = [t for t in self.study.trials if t.state == optuna.trial.TrialState.COMPLETE]
        with warnings.catch_warnings():  # source_trials is marked experimental; its result is tested here
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.CmaEsSampler(source_trials=done, seed=self.seed + 7919, n_startup_trials=0,
                                                independent_sampler=explore_sampler(self.sampler, self.seed + 1))


def run_search(search: Search, objective, trials: int, parallel: int = 1) -> Any:
    """Drive ``search`` with a function ``objective(params) -> chi^2 or None`` (``parallel`` trials asked before
    the oldest is told, as on a cluster); return the Optuna study.  For benchmarks and tests."""
    import collections

    live: collections.deque = collections.deque()
    asked = 0
    while asked < trials or live:
        while asked < trials and len(live) < parallel:
            live.append(search.ask())
            asked += 1
        trial = live.popleft()
        search.tell(trial, objective(trial.params))
    return search.study
