"""Calibrate a tissue's visco-capillary velocity γ/η from a measured doublet time series, by rescaling one run.

A tissue doublet is creeping flow (docs/tissue.md): its simulation has γ = η = 1 of the reference material and
lengths in L = ``[units] length_um`` µm, so the simulation is the same for any γ and η and only its hours
change, ``time_h = η L / γ``.  The shape at hour t of a doublet of radius a therefore depends on t γ / (η a)
alone.  A run made with velocity v_run = γ/η and radius a_run predicts, for a tissue of velocity v and
radius a (same geometry, lengths scaled by a / a_run),

    y(t) = y_run(t · (v / v_run) · (a_run / a)),      lengths: × a / a_run,

exactly (Stokes flow has no other time scale; the numerical inertia is set by an Ohnesorge number in
simulation units and scales along).  One simulation is thus enough: the fit is a one-dimensional least squares
over the factor k = (v / v_run)(a_run / a), not a search over runs (``run_calibration``'s Optuna search would
spend a simulation per trial on the same curve).  γ and η separately cannot be learned from kinetics alone;
with a yield stress they could (the Bingham number τ_y a / γ changes the shape), and a Maxwell element adds the
time λ (the Deborah number λ γ / (η a) changes the curve): one run's time cannot be rescaled then, so such a run
is refused here; ``spherofuse calibrate TARGET.toml`` with ``[[parameters]]`` on the material's
``surface_tension``, ``viscosity`` and ``yield_stress`` searches them by running each trial.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from ...errors import InputError

#: metrics a measured doublet can be compared on: column of the measured CSV -> (morphology.csv column, kind)
METRICS = {
    "fusion_angle_deg": ("fusion_angle_deg", "dimensionless"),
    "sin2_theta": ("sin2_theta", "dimensionless"),
    "contact_length_um": ("contact_length", "length"),
    "doublet_length_um": ("doublet_length", "length"),
    "doublet_width_um": ("doublet_width", "length"),
    "aspect_ratio": ("aspect_ratio", "dimensionless"),
}
#: the silhouette of the run is what a microscope sees (``spherofuse measure`` measures a silhouette)
SILHOUETTE = "silhouette_"
M_PER_UM = 1e-6
S_PER_H = 3600.0


#: χ² per degree of freedom above which calibrate warns that the fit is poor (with the errors given, a
#: model that follows the data gives about 1; 4 is a two-sigma-per-point misfit on average)
CHI2_PER_DOF_WARN = 4.0

def read_measured(path, metric: str | None) -> tuple[str, np.ndarray, np.ndarray, np.ndarray | None]:
    """The measured series of a CSV with ``time_h`` and a metric column (e.g. ``spherofuse measure`` output).

    Rows with a ``status`` other than ``ok`` and rows without a finite value are skipped; an ``sd`` column
    (same units as the metric) gives the measurement standard deviations.

    Returns
    -------
    metric, time_h, values, sd (None without an ``sd`` column)
    """
    import pandas as pd

    from ...io.files import input_file

    path = input_file(path, "measured")
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise InputError(f"measured: cannot read {path} as CSV ({exc})") from None
    if "time_h" not in df.columns:
        raise InputError(f"measured: {path} has no time_h column (hours since contact)")
    if metric is None:
        metric = next((m for m in METRICS if m in df.columns), None)
        if metric is None:
            raise InputError(f"measured: {path} has none of the columns {', '.join(METRICS)}")
    elif metric not in METRICS:
        raise InputError(f"metric: {metric!r} is not one of {', '.join(METRICS)}")
    elif metric not in df.columns:
        raise InputError(f"metric: {path} has no {metric} column")
    if "status" in df.columns:
        df = df[df["status"].astype(str) == "ok"]
    t = pd.to_numeric(df["time_h"], errors="coerce").to_numpy(float)
    y = pd.to_numeric(df[metric], errors="coerce").to_numpy(float)
    sd = pd.to_numeric(df["sd"], errors="coerce").to_numpy(float) if "sd" in df.columns else None
    keep = np.isfinite(t) & np.isfinite(y) & (t >= 0)
    if sd is not None:
        keep &= np.isfinite(sd) & (sd > 0)
    if keep.sum() < 2:
        raise InputError(f"measured: {path} has fewer than 2 usable rows of time_h and {metric}")
    if len(np.unique(t[keep])) < keep.sum():
        raise InputError(f"measured: {path} has several rows at one time_h (several doublets?); keep one "
                         "doublet's series")
    order = np.argsort(t[keep])
    return metric, t[keep][order], y[keep][order], (sd[keep][order] if sd is not None else None)


def run_curve(run_dir, metric: str, silhouette: bool = True):
    """The run's curve of ``metric`` against hours, and its reference tissue's γ (mN/m), η (Pa s), radius (µm).

    The morphology is read from ``morphology.csv`` (written by ``spherofuse analyze``), measured here when
    the folder has none.
    """
    import pandas as pd

    from ...scenario import Scenario
    from ...tissue_units import reference_tissue

    run_dir = Path(run_dir)
    if not (run_dir / "scenario.toml").is_file():
        raise InputError(f"run: {run_dir} is not a run folder (no scenario.toml)")
    sc = Scenario.from_toml(run_dir / "scenario.toml")
    ref = reference_tissue(sc.data)
    if ref is None:
        raise InputError(f"run: {run_dir} is not a tissue run (no spheroid of a material with model = 'tissue')")
    mat, radius = ref
    if len(sc.spheroids) != 2:
        raise InputError(f"run: {run_dir} has {len(sc.spheroids)} spheroids; calibration needs a doublet (2)")
    used = [sc.materials[s["material"]] for s in sc.spheroids if sc.materials[s["material"]]["model"] == "tissue"]
    element = [k for m in used for k in ("yield_stress", "shear_modulus") if m.get(k, 0.0) > 0]
    if element:
        raise InputError(f"run: its tissue has a {element[0].replace('_', ' ')}; γ and η then act separately and "
                         "cannot be calibrated by rescaling one run's time (calibrate a TARGET.toml whose "
                         "[[parameters]] search them: docs/studies.md)")
    path = run_dir / "morphology.csv"
    if path.is_file():
        df = pd.read_csv(path)
    else:
        from ...analysis.morphology import analyze_run

        df = analyze_run(run_dir)
    column, kind = METRICS[metric]
    if silhouette and SILHOUETTE + column in df.columns:
        column = SILHOUETTE + column
    if "time_h" not in df.columns or column not in df.columns:
        raise InputError(f"run: {run_dir}/morphology.csv has no time_h or {column} column")
    t = df["time_h"].to_numpy(float)
    y = df[column].to_numpy(float)
    if kind == "length":
        y = y * sc.units["length_um"]
    keep = np.isfinite(t) & np.isfinite(y)
    order = np.argsort(t[keep])
    radius_um = radius * sc.units["length_um"]
    return t[keep][order], y[keep][order], kind, float(mat["surface_tension"]), float(mat["viscosity"]), \
        float(radius_um), sc, column


def _chi2(k: float, t_run, y_run, t, y, sd, length_scale) -> float:
    pred = np.interp(t * k, t_run, y_run) * length_scale
    return float(np.sum(((pred - y) / sd) ** 2))


def fit_rescaling(t_run, y_run, t, y, sd, length_scale: float = 1.0, k_min: float | None = None):
    """Least-squares factor k with y(t) ≈ length_scale · y_run(k t); returns (k, chi2, (k_lo, k_hi)).

    k ranges over [k_max / 1e4, k_max], k_max = last run time / last measured time (the run must cover the
    measurements); a log grid of 4,000 points is refined by a bounded scalar minimisation. (k_lo, k_hi) bounds
    χ² ≤ χ²_min + 1 on the grid (the 68 % interval when ``sd`` are the measurements' standard deviations).
    """
    from scipy.optimize import minimize_scalar

    k_max = float(t_run[-1]) / float(t[-1]) if t[-1] > 0 else math.inf
    if not math.isfinite(k_max) or k_max <= 0:
        raise InputError("measured: the last time_h must be > 0")
    k_min = k_min if k_min is not None else k_max * 1e-4
    grid = np.geomspace(k_min, k_max, 4000)
    chi = np.array([_chi2(k, t_run, y_run, t, y, sd, length_scale) for k in grid])
    i = int(np.argmin(chi))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = minimize_scalar(lambda lk: _chi2(math.exp(lk), t_run, y_run, t, y, sd, length_scale),
                          bounds=(math.log(lo), math.log(hi)), method="bounded", options={"xatol": 1e-9})
    k, best = (math.exp(res.x), float(res.fun)) if res.fun <= chi[i] else (float(grid[i]), float(chi[i]))
    inside = grid[chi <= best + 1.0]
    return k, best, (float(inside.min()), float(inside.max())) if len(inside) else (k, k)


def calibrate_tissue(run_dir, measured, out, *, metric: str | None = None, radius_um: float | None = None,
                     surface_tension: float | None = None, viscosity: float | None = None,
                     silhouette: bool = True, force: bool = False, quiet: bool = False) -> dict:
    """Fit γ/η of a tissue to a measured doublet time series by rescaling the time of one tissue run.

    Parameters
    ----------
    run_dir : run folder of a tissue doublet (e.g. ``examples/sintering_doublet.toml``), run past the last
        measured time once rescaled
    measured : CSV with ``time_h`` (hours since contact) and a metric column (:data:`METRICS`), optionally
        ``sd`` and ``status`` (``spherofuse measure`` writes such a table)
    out : folder for ``calibration.json``, ``best_scenario.toml`` and ``fit.png``
    metric : the measured column to fit (default: the first of :data:`METRICS` the CSV has)
    radius_um : the measured spheroids' radius in µm (default: the run's)
    surface_tension, viscosity : one known constant (mN/m or Pa s) turns the fitted γ/η into the other
    silhouette : compare with the run's silhouette measures (what a microscope sees) when it has them

    Returns
    -------
    The report (also written as ``calibration.json``).
    """
    from ...io.files import atomic_path, prepare_output_dir

    if surface_tension is not None and viscosity is not None:
        raise InputError("surface_tension, viscosity (--surface-tension, --viscosity): give at most one (the "
                         "kinetics fix only their ratio)")
    for name, value in (("radius_um", radius_um), ("surface_tension", surface_tension), ("viscosity", viscosity)):
        if value is not None and not (math.isfinite(value) and value > 0):
            flag = "--" + name.replace("_", "-")
            raise InputError(f"{name} ({flag}): must be a finite number > 0 (got {value})")
    metric, t, y, sd = read_measured(measured, metric)
    t_run, y_run, kind, gamma_run, eta_run, a_run, sc, column = run_curve(run_dir, metric, silhouette)
    a = radius_um if radius_um is not None else a_run
    length_scale = a / a_run if kind == "length" else 1.0
    if len(t_run) < 2 or not t_run[-1] > 0:
        raise InputError(f"run: {run_dir} has fewer than 2 analysed frames after contact")
    sd_given = sd is not None
    weights = sd if sd_given else np.ones_like(y)
    k, chi2, (k_lo, k_hi) = fit_rescaling(t_run, y_run, t, y, weights, length_scale)
    if not sd_given:  # unit weights: the residual scatter is the measurement error (n - 1 degrees of freedom)
        scatter = math.sqrt(chi2 / max(len(t) - 1, 1)) or 1e-12
        k, chi2, (k_lo, k_hi) = fit_rescaling(t_run, y_run, t, y, np.full_like(y, scatter), length_scale)
    out = prepare_output_dir(out, force, inputs=[run_dir, measured], purpose="calibrate")
    v_run = gamma_run * 1e-3 / eta_run                       # m/s (γ in mN/m, η in Pa s)
    ratio = k * a / a_run                                    # v / v_run
    v = v_run * ratio
    to_um_h = 1.0 / M_PER_UM * S_PER_H

    def constants(r: float) -> dict:
        vv = v_run * r
        d = {"gamma_over_eta_m_per_s": vv, "gamma_over_eta_um_per_h": vv * to_um_h,
             "tau_h": a * M_PER_UM / vv / S_PER_H}
        if surface_tension is not None:
            d["viscosity_pa_s"] = surface_tension * 1e-3 / vv
        if viscosity is not None:
            d["surface_tension_mn_m"] = viscosity * vv * 1e3
        return d

    best = constants(ratio)
    at_edge = k >= t_run[-1] / t[-1] * 0.999
    pred = np.interp(t * k, t_run, y_run) * length_scale
    report = {
        "method": "time rescaling of one tissue run (Stokes flow: time scales as η a / γ)",
        "run": str(Path(run_dir).resolve()), "measured": str(Path(measured).resolve()),
        "metric": metric, "run_column": column, "points": int(len(t)),
        "sd": "given" if sd_given else "unit weights scaled to the residual scatter",
        "radius_um": a, "run_radius_um": a_run,
        "run_surface_tension_mn_m": gamma_run, "run_viscosity_pa_s": eta_run,
        "time_factor": k, "chi2": chi2,
        "best": best,
        "interval_68": {"low": constants(k_lo * a / a_run), "high": constants(k_hi * a / a_run)},
        "residuals": [{"time_h": float(ti), "measured": float(yi), "simulated": float(pi)}
                      for ti, yi, pi in zip(t, y, pred, strict=True)],
        "warnings": [],
    }
    if at_edge:
        report["warnings"].append("the best factor is at the run's end: run the doublet longer (its last frame "
                                  "limits the fit); the interval does not hold")
    dof = max(len(t) - 1, 1)
    if sd_given and chi2 / dof > CHI2_PER_DOF_WARN:
        # with given errors, chi2/dof >> 1 means the model's curve cannot follow the data: the interval is
        # then a statement about a wrong model, not about the constants
        report["warnings"].append(f"poor fit: χ² = {chi2:.3g} over {dof} degrees of freedom (> {CHI2_PER_DOF_WARN:g} "
                                  "per degree): the run's curve does not follow the data, so the 68 % interval is "
                                  "too narrow; look at fit.png (another metric, e.g. doublet_length_um, may fit)")
    # the calibrated tissue as a scenario: keep γ (or the given one), set η = γ / v
    g_new = surface_tension if surface_tension is not None else (
        viscosity * v * 1e3 if viscosity is not None else gamma_run)
    eta_new = g_new * 1e-3 / v
    mat_name = next(s["material"] for s in sc.spheroids if sc.materials[s["material"]]["model"] == "tissue")
    overrides = {f"materials.{mat_name}.surface_tension": g_new, f"materials.{mat_name}.viscosity": eta_new}
    if radius_um is not None:
        overrides["units.length_um"] = sc.units["length_um"] * a / a_run
    best_sc = sc.with_overrides(overrides)
    with atomic_path(out / "best_scenario.toml") as tmp:
        tmp.write_text(best_sc.to_toml(), encoding="utf-8")
    with atomic_path(out / "calibration.json") as tmp:
        tmp.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    _plot(out / "fit.png", t, y, sd, t_run / k, y_run * length_scale, metric, best)
    if not quiet:
        sys.stderr.write(f"γ/η = {best['gamma_over_eta_um_per_h']:.4g} µm/h ({best['gamma_over_eta_m_per_s']:.4g} "
                         f"m/s; 68 %: {report['interval_68']['low']['gamma_over_eta_um_per_h']:.4g}-"
                         f"{report['interval_68']['high']['gamma_over_eta_um_per_h']:.4g}), τ = "
                         f"{best['tau_h']:.4g} h, χ² = {chi2:.3g} over {len(t)} points; wrote {out}/"
                         "calibration.json, best_scenario.toml, fit.png\n")
        for key, name in (("viscosity_pa_s", "η"), ("surface_tension_mn_m", "γ")):
            if key in best:
                sys.stderr.write(f"{name} = {best[key]:.4g} {'Pa·s' if key.startswith('visc') else 'mN/m'}\n")
    for w in report["warnings"]:  # said even with -q: a result not to be trusted as it stands
        sys.stderr.write(f"warning: {w}\n")
    return report


def _plot(path: Path, t, y, sd, t_sim, y_sim, metric: str, best: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ...io.files import atomic_path

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    shown = t_sim <= 1.2 * t[-1]
    ax.plot(t_sim[shown], y_sim[shown], "-", label=f"simulation rescaled: γ/η = "
                                                   f"{best['gamma_over_eta_um_per_h']:.3g} µm/h")
    ax.errorbar(t, y, yerr=sd, fmt="o", ms=4, label="measured")
    ax.set_xlabel("time (h)")
    ax.set_ylabel(metric)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)


__all__ = ["METRICS", "calibrate_tissue", "fit_rescaling", "read_measured", "run_curve"]
