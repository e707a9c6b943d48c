"""Reporting a calibration: how well each parameter is constrained, the trials table, calibration.json,
best_scenario.toml and fit.png."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from ...errors import InputError, SpherofuseError
from ..keys import plural
from ..spec import Axis
from ..table import read_record, run_tables
from .search import values_to_overrides
from .targets import Calibration, simulated_values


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
            sc = cal.base.with_overrides(values_to_overrides(cal.params, t.params))
            row["run_dir"] = f"runs/{sc.digest()}"
            rec = read_record(study_dir / row["run_dir"]) or {}
            row["error"] = rec.get("error")
        except InputError as exc:
            row["run_dir"], row["error"] = None, str(exc)
        rows.append(row)
    return pd.DataFrame(rows)


def write_report(study, study_dir: Path, cal: Calibration, elapsed: float, quiet: bool) -> dict:
    """Write trials.csv/.parquet, calibration.json, best_scenario.toml and fit.png; return the report dict."""
    from ...io.files import atomic_path
    from ..table import write_table

    df = trials_table(study, study_dir, cal)
    write_table(df, study_dir, "trials")
    try:
        best = study.best_value
    except ValueError:
        best = None
    if best is None:
        raise SpherofuseError(f"no trial succeeded (see {study_dir / 'trials.csv'}, column error)")
    bt = study.best_trial
    sc = cal.base.with_overrides(values_to_overrides(cal.params, bt.params))
    best_dir = study_dir / "runs" / sc.digest()
    sim = simulated_values(best_dir, cal.targets, cal.time_column)
    residuals = []
    for s, t in zip(sim, cal.targets, strict=True):
        for k, (v, y, sd) in enumerate(zip(s, t.values, t.sd, strict=True)):
            residuals.append({"target": t.label(k), "target_value": y, "sd": sd, "simulated": v,
                              "residual_sd": (v - y) / sd})
    n_values = len(residuals)
    report = {"name": cal.name, "trials": len(df), "complete": int((df.state == "COMPLETE").sum()),
              "failed": int((df.state == "FAIL").sum()),
              "sampler": cal.sampler, "best_trial": bt.number, "best_chi2": best,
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
                             f"{cal.delta_chi2:g}: {rng}, {plural(c['n_within'], 'trial')}{qs}: {c['verdict']}\n")
        sys.stderr.write(f"wrote {study_dir}/calibration.json, best_scenario.toml, trials.csv, fit.png\n")
    return report


def fit_plot(study_dir: Path, cal: Calibration, best_dir: Path, near_dirs: list[Path], path: Path) -> None:
    """Target (points with sd bars) against the best trial's simulation, with the near-best trials in grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ...io.files import atomic_path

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


