"""Calibration search strategies on cheap analytic problems: fit quality and evaluations, a few seeds.

Compares, through :class:`spherofuse.studies.calibrate.search.Search` (the code ``spherofuse calibrate``
runs), on the same problems and budgets:

- ``tpe``: Optuna's TPE throughout (``refine = 0``);
- ``tpe+cma``: TPE, then the last 40 % of the trials with Optuna's CMA-ES from the best trial (the default);
- ``cmaes``: Optuna's CMA-ES throughout (``sampler = "cmaes"``);
- ``tpe+es``: TPE, then the hand-written (1+1)-ES with the 1/5 success rule that ``calibrate`` used before
  (kept here, and only here, as the reference it was replaced against).

The problems stand in for a simulated doublet (no simulation runs, so the whole benchmark takes seconds):
chi^2 of an exponential approach of two spheroids' centre distance against noise-free targets made with
known parameters, as ``examples/studies/calibrate_doublet.toml`` and the calibration test set it up:

- ``pull-1d``: the pull strength G in [0.01, 0.1] from the distance at 4 times, sd 0.002 (truth 0.05);
- ``doublet-2d``: G (log) and Young's modulus E in [0.5, 3.5], which slows the approach and shifts the end
  distance a little, from the distance at 4 times, sd 0.01 (truth G = 0.03, E = 1): a narrow curved valley;
- ``approach-4d``: rate (log), end distance, amplitude and drift of the approach from 10 times, sd 0.01.

Prints per problem, budget and method: the median and worst best chi^2 over the seeds (the minimum is 0), and
the median number of trials until chi^2 <= the number of target values (a fit within one sd per value on
average; "-" when not reached in a seed).

    .venv/bin/python benchmarks/bench_studies_calibrate_search.py [--seeds 5] [--budgets 24,60]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from spherofuse.studies.calibrate.search import Search, run_search
from spherofuse.studies.spec import Axis


def axis(name, lo, hi, scale="linear"):
    return Axis(name=name, paths=[name], lo=lo, hi=hi, scale=scale)


def approach(t, rate, end, amplitude, drift=0.0):
    return end + amplitude * np.exp(-rate * t) + drift * t


class Problem:
    def __init__(self, name, params, model, truth, times, sd):
        self.name, self.params, self.model, self.times, self.sd = name, params, model, np.asarray(times), sd
        self.target = model(self.times, **truth)

    @property
    def n_values(self) -> int:
        return len(self.times)

    def chi2(self, values: dict) -> float:
        return float(np.sum(((self.model(self.times, **values) - self.target) / self.sd) ** 2))


PROBLEMS = [
    Problem("pull-1d", [axis("G", 0.01, 0.1)],
            lambda t, G: approach(t, G, 0.6, 1.6), {"G": 0.05}, [5.0, 10.0, 25.0, 50.0], 0.002),
    Problem("doublet-2d", [axis("G", 0.01, 0.1, "log"), axis("E", 0.5, 3.5)],
            lambda t, G, E: approach(t, G / (0.6 + 0.4 * E), 0.55 + 0.05 * (E - 1.0), 1.65 - 0.05 * (E - 1.0)),
            {"G": 0.03, "E": 1.0}, [5.0, 10.0, 25.0, 50.0], 0.01),
    Problem("approach-4d", [axis("k", 0.01, 1.0, "log"), axis("a", 0.0, 1.0), axis("b", 0.5, 2.0),
                            axis("c", -0.01, 0.01)],
            lambda t, k, a, b, c: approach(t, k, a, b, c), {"k": 0.1, "a": 0.4, "b": 1.2, "c": 0.002},
            np.linspace(0.0, 50.0, 10), 0.01),
]


class OnePlusOneES(Search):
    """TPE, then the former hand-written refiner: Gaussian steps of sigma (normalised units, start 0.05) around
    the best trial, x2 after an improvement and x2^(-1/4) otherwise (the 1/5 success rule)."""

    def __init__(self, params, trials, sampler="tpe", seed=1, refine=0.4):
        super().__init__(params, trials, sampler, seed, refine=0.0)
        self.n_explore = max(1, int(round(trials * (1.0 - refine))))
        self.sigma = 0.05
        self.rng = np.random.default_rng(seed + 7919)
        self.origin = {}

    def _to_u(self, a, v):
        if a.scale == "log":
            return (math.log(v) - math.log(a.lo)) / (math.log(a.hi) - math.log(a.lo))
        return (v - a.lo) / (a.hi - a.lo)

    def ask(self):
        best = self.best_value
        refining = best is not None and len(self.study.trials) >= self.n_explore
        if refining:
            p = dict(self.study.best_params)
            for a in self.params:
                u = self._to_u(a, p[a.name]) + self.sigma * self.rng.standard_normal()
                u = abs(u) % 2.0
                u = 2.0 - u if u > 1.0 else u  # reflect into [0, 1]
                p[a.name] = min(max(a.from_unit(u), a.lo), a.hi)
            self.study.enqueue_trial(p)
        trial = self.study.ask(self.dists)
        if refining:
            self.origin[trial.number] = best
        return trial

    def tell(self, trial, value):
        super().tell(trial, value)
        if trial.number in self.origin:
            improved = value is not None and value < self.origin.pop(trial.number)
            self.sigma = min(0.3, max(1e-4, self.sigma * (2.0 if improved else 2.0 ** -0.25)))


METHODS = {
    "tpe": lambda p, n, s: Search(p, n, "tpe", s, refine=0.0),
    "tpe+cma": lambda p, n, s: Search(p, n, "tpe", s, refine=0.4),
    "cmaes": lambda p, n, s: Search(p, n, "cmaes", s),
    "tpe+es": lambda p, n, s: OnePlusOneES(p, n, "tpe", s, refine=0.4),
}


def evaluate(problem: Problem, method: str, budget: int, seed: int, parallel: int) -> tuple[float, int | None]:
    study = run_search(METHODS[method](problem.params, budget, seed), problem.chi2, budget, parallel)
    values = [t.value for t in study.trials if t.value is not None]
    reached = next((k + 1 for k, v in enumerate(values) if v <= problem.n_values), None)
    return min(values), reached


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budgets", default="24,60", help="trials per search, comma-separated")
    ap.add_argument("--parallel", type=int, default=2, help="trials in flight (as on 2 workers)")
    args = ap.parse_args()
    budgets = [int(b) for b in args.budgets.split(",")]
    t0 = time.perf_counter()
    print(f"{'problem':<12} {'trials':>6} {'method':<8} {'median chi2':>12} {'worst chi2':>12} "
          f"{'trials to chi2<=n':>18} (of {args.seeds} seeds, {args.parallel} in flight)")
    for problem in PROBLEMS:
        for budget in budgets:
            for method in METHODS:
                res = [evaluate(problem, method, budget, seed, args.parallel) for seed in range(1, args.seeds + 1)]
                best = [r[0] for r in res]
                reached = [r[1] for r in res if r[1] is not None]
                hit = f"{statistics.median(reached):.0f} ({len(reached)}/{len(res)})" if reached else "-"
                print(f"{problem.name:<12} {budget:>6} {method:<8} {statistics.median(best):>12.4g} "
                      f"{max(best):>12.4g} {hit:>18}")
    print(f"total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
