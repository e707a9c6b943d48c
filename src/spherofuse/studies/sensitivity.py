"""``spherofuse sensitivity``: Sobol or Morris indices (SALib) of each axis on each output, with a bar plot.

The study file is a sweep study whose axes give bounds (``min``/``max``, optionally ``scale = "log"``) or levels;
a ``[sensitivity]`` table chooses the method:

``method``
    ``sobol`` (Saltelli/Jansen estimators of first-order ``S1`` and total ``ST`` indices, SALib's
    ``sample.sobol`` + ``analyze.sobol``; ``samples`` = N base samples, N (d + 2) runs, N (2 d + 2) with
    ``second_order = true``) or ``morris`` (elementary effects: ``mu_star``, ``sigma``; ``samples`` = N
    trajectories, N (d + 1) runs, ``levels`` grid levels).
``samples``, ``seed``, ``second_order``, ``levels``
``outputs``
    Columns of the results table to analyse (e.g. ``final_com_distance_0_1``, ``com_distance_0_1_at_25``);
    default every ``final_*`` and ``*_at_*`` column that varies.

Samples are drawn on the unit cube and mapped to each axis exactly as the sweep designs do (linear or log for
bounds, equal-probability bins for levels), so indices refer to uniform (log-uniform) input distributions over
the stated ranges; Morris effects are per unit of the normalised range, comparable across parameters.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError, SpherofuseError
from ..schema import Key
from .keys import MAX_SEED, check_run_count, check_table, plural
from .spec import bytes_per_point, load_toml, parse_study, resolve_points, unit_to_values
from .sweep import result_columns, run_sweep

SENS_KEYS = {
    "method": Key("str", "sobol", choices=("sobol", "morris"), doc="Sobol indices or Morris elementary effects"),
    "samples": Key("int", 16, lo=2, doc="Sobol base samples N (N (d + 2) runs) or Morris trajectories"),
    "seed": Key("int", 1, lo=0, hi=MAX_SEED, doc="seed of the SALib sample"),
    "second_order": Key("bool", False, doc="Sobol second-order indices (N (2 d + 2) runs)"),
    "levels": Key("int", 4, lo=2, hi=1000, doc="Morris grid levels"),
    "outputs": Key("str_list", None, doc="results-table columns to analyse (default: every varying one)"),
}


def sensitivity_settings(raw: dict, method: str | None, samples: int | None) -> dict:
    """The validated ``[sensitivity]`` table; ``method`` and ``samples``, when given, replace its values."""
    table = raw.get("sensitivity", {})
    if isinstance(table, dict):
        table = {**table, **({"method": method} if method is not None else {}),
                 **({"samples": samples} if samples is not None else {})}
    s = check_table("sensitivity", table, SENS_KEYS)
    if s["outputs"] is not None and not s["outputs"]:
        raise InputError("sensitivity.outputs: got []; allowed: a non-empty list of results-table columns")
    return s


def design_runs(method: str, d: int, settings: dict) -> tuple[int, str]:
    """Runs of a SALib design of ``d`` parameters (before replicates) and how they come about."""
    n = settings["samples"]
    if method == "sobol":
        per = 2 * d + 2 if settings["second_order"] else d + 2
        return n * per, f"{n} Sobol base samples x {per} ({'2 d + 2' if settings['second_order'] else 'd + 2'})"
    return n * (d + 1), f"{plural(n, 'Morris trajectory', 'Morris trajectories')} x {d + 1} (d + 1)"


def check_outputs(study, points, outputs: list[str]) -> None:
    """Refuse output names that are not columns of the results table, before any point runs."""
    known = result_columns(study, points, morphology=False)
    if known is None:
        return
    unknown = [c for c in outputs if c not in known]
    if unknown and study.outputs.morphology and study.outputs.final is None:
        known = result_columns(study, points)  # measures the morphology of a one-step probe run
        unknown = [c for c in outputs if c not in known]
    if unknown:
        measured = sorted(c for c in known if c.startswith("final_") or "_at_" in c)
        raise InputError(f"sensitivity.outputs: {unknown[0]}: not a column of the results table; available: "
                         f"{', '.join(measured)}")


def sample_unit(method: str, d: int, settings: dict) -> np.ndarray:
    """SALib samples on the unit cube [0, 1]^d."""
    problem = {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}
    if method == "sobol":
        from SALib.sample import sobol

        return sobol.sample(problem, settings["samples"], calc_second_order=settings["second_order"],
                            seed=settings["seed"])
    from SALib.sample import morris

    return morris.sample(problem, settings["samples"], num_levels=settings["levels"], seed=settings["seed"])


def analyse(method: str, names: list[str], x: np.ndarray, y: np.ndarray, settings: dict) -> list[dict]:
    """Indices of one output: one dict per parameter."""
    d = len(names)
    problem = {"num_vars": d, "names": names, "bounds": [[0.0, 1.0]] * d}
    if method == "sobol":
        from SALib.analyze import sobol

        r = sobol.analyze(problem, y, calc_second_order=settings["second_order"], seed=settings["seed"])
        return [{"parameter": n, "S1": r["S1"][i], "S1_conf": r["S1_conf"][i], "ST": r["ST"][i],
                 "ST_conf": r["ST_conf"][i]} for i, n in enumerate(names)]
    from SALib.analyze import morris

    r = morris.analyze(problem, x, y, num_levels=settings["levels"], seed=settings["seed"])
    return [{"parameter": n, "mu": r["mu"][i], "mu_star": r["mu_star"][i], "sigma": r["sigma"][i],
             "mu_star_conf": r["mu_star_conf"][i]} for i, n in enumerate(names)]


def run_sensitivity(study_path, out, *, method: str | None = None, samples: int | None = None,
                    scheduler: str | None = None, workers: int | None = None, in_process: bool = False,
                    force: bool = False, quiet: bool = False):
    """Sample, run (as a restartable sweep into ``out``), analyse; write sensitivity.csv and sensitivity.png."""
    import pandas as pd

    study_path = Path(study_path)
    raw = load_toml(study_path)
    settings = sensitivity_settings(raw, method, samples)
    study = parse_study({**raw, "sensitivity": raw.get("sensitivity", {})}, source=study_path)
    if len(study.axes) < 2 and settings["method"] == "sobol":
        raise InputError("axes: Sobol indices need at least 2 axes")
    if not study.axes:
        raise InputError("axes: a sensitivity study needs at least 1 axis")
    names = [a.name for a in study.axes]
    runs, how = design_runs(settings["method"], len(names), settings)
    check_run_count("sensitivity.samples", runs * study.replicates,
                    f"{how} x {plural(study.replicates, 'replicate')}", bytes_per_point(study.base))
    x = sample_unit(settings["method"], len(names), settings)
    design = unit_to_values(study.axes, x)
    points = resolve_points(study.base, study.axes, design, study.replicates)
    if settings["outputs"] is not None:
        check_outputs(study, points, settings["outputs"])
    df, summary = run_sweep(study, out, scheduler=scheduler, workers=workers, in_process=in_process, force=force,
                            quiet=quiet, points=points, desc=f"sensitivity {study.name}")
    study_dir = Path(out)
    outputs = settings["outputs"]
    if outputs is None:
        cand = [c for c in df.columns if c.startswith("final_") or "_at_" in c]
        outputs = [c for c in cand if c not in ("final_time",) and pd.api.types.is_numeric_dtype(df[c])
                   and np.nanstd(df[c].to_numpy(float)) > 0]
    else:
        for c in outputs:
            if c not in df.columns:
                raise InputError(f"sensitivity.outputs: {c}: not a column of the results table; available: "
                                 f"{', '.join(c for c in df.columns if c.startswith('final_') or '_at_' in c)}")
    if not outputs:
        raise SpherofuseError(f"no output varies over the study (see {study_dir / 'results.csv'})")
    means = df.groupby("point")[outputs].mean(numeric_only=True).reindex(range(len(design)))
    failed = int(means.isna().any(axis=1).sum())
    keep = np.ones(len(design), dtype=bool)
    if failed:
        if settings["method"] == "sobol":
            raise SpherofuseError(f"{failed} of {plural(len(design), 'sample point')} failed (see the error column of "
                                  f"{study_dir / 'results.csv'}); Sobol indices need every point: narrow the ranges "
                                  "or use method = morris (which drops incomplete trajectories)")
        d1 = len(names) + 1
        bad_traj = means.isna().any(axis=1).to_numpy().reshape(-1, d1).any(axis=1)
        if (~bad_traj).sum() < 2:
            raise SpherofuseError(f"{plural(failed, 'sample point')} failed; fewer than 2 complete Morris "
                                  "trajectories left")
        keep = np.repeat(~bad_traj, d1)
        if not quiet:
            sys.stderr.write(f"note: {plural(int(bad_traj.sum()), 'Morris trajectory', 'Morris trajectories')} dropped "
                             "(a point failed)\n")
    rows = []
    for col in outputs:
        y = means[col].to_numpy(float)[keep]
        for r in analyse(settings["method"], names, x[keep], y, settings):
            rows.append({"output": col, **r})
    table = pd.DataFrame(rows)
    from ..io.files import atomic_path

    with atomic_path(study_dir / "sensitivity.csv") as tmp:
        table.to_csv(tmp, index=False)
    bar_plot(table, settings["method"], study_dir / "sensitivity.png", title=f"{study.name}: {settings['method']}")
    if not quiet:
        key = "ST" if settings["method"] == "sobol" else "mu_star"
        for col in outputs:
            sub = table[table.output == col].sort_values(key, ascending=False)
            rank = ", ".join(f"{p} {v:.3g}" for p, v in zip(sub.parameter, sub[key], strict=True))
            sys.stdout.write(f"{col}: {key} {rank}\n")
        sys.stderr.write(f"wrote {study_dir / 'sensitivity.csv'} and {study_dir / 'sensitivity.png'}\n")
    return table


def bar_plot(table, method: str, path: Path, title: str = "") -> None:
    """Grouped bars per output: S1 and ST (Sobol) or mu_star and sigma (Morris), with confidence bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io.files import atomic_path

    outputs = list(dict.fromkeys(table.output))
    n = len(outputs)
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
    for k, col in enumerate(outputs):
        ax = axes[k // ncol][k % ncol]
        sub = table[table.output == col]
        pos = np.arange(len(sub))
        if method == "sobol":
            ax.bar(pos - 0.2, sub.S1, 0.4, yerr=sub.S1_conf, label="S1 (first order)", capsize=2)
            ax.bar(pos + 0.2, sub.ST, 0.4, yerr=sub.ST_conf, label="ST (total)", capsize=2)
            ax.set_ylabel("Sobol index")
        else:
            ax.bar(pos - 0.2, sub.mu_star, 0.4, yerr=sub.mu_star_conf, label="mu* (mean |effect|)", capsize=2)
            ax.bar(pos + 0.2, sub.sigma, 0.4, label="sigma (interaction / non-linearity)")
            ax.set_ylabel("elementary effect")
        ax.set_xticks(pos)
        ax.set_xticklabels([p.split(".")[-1] for p in sub.parameter], rotation=30, ha="right", fontsize=8)
        ax.set_title(col, fontsize=9)
        ax.axhline(0, color="k", lw=0.5)
        if k == 0:
            ax.legend(fontsize=7)
    for k in range(n, nrow * ncol):
        axes[k // ncol][k % ncol].axis("off")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
