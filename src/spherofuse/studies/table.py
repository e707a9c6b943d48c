"""The results table of a study, assembled from what is on disk (run folders and their ``point.json``).

One row per (design point, replicate): ``point, replicate, seed, digest, status, error, wall_s, sim_s,
``sim_cpu_s, run_dir``,
one column per axis (its value, label, or JSON text for vectors), ``frames_done``, ``final_time``, then
``final_<column>`` for each end-of-run metric and ``<column>_at_<t>`` for each chosen time-series metric sampled
at time ``t`` (linear interpolation; NaN past the end of the run).  Columns come from ``metrics.csv`` and, where
present, ``morphology.csv`` (written by ``spherofuse analyze``).  Final values of a failed run are NaN (its last
frames are those just before the instability), ``frames_done`` says how far it got.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from .spec import Axis, Outputs, Point
from .worker import POINT_FILE

TIME_COLUMNS = ("frame", "time", "time_h")


def read_record(run_dir: Path) -> dict | None:
    """The ``point.json`` of a run folder, or None if the point has not finished."""
    try:
        return json.loads((run_dir / POINT_FILE).read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def read_columns(path: Path) -> dict[str, np.ndarray] | None:
    """A CSV table as a dict of arrays (float for numeric columns, object for text such as a fusion class);
    None if absent or empty."""
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (FileNotFoundError, pd.errors.EmptyDataError):
        return None
    out = {}
    for c in df.columns:
        if pd.api.types.is_numeric_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c]):
            out[c] = df[c].to_numpy(dtype=float)
        else:
            out[c] = df[c].to_numpy(dtype=object)
    return out


def run_tables(run_dir: Path) -> tuple[dict | None, dict | None]:
    """``metrics.csv`` and ``morphology.csv`` of a run folder (with a ``time`` column added where missing)."""
    metrics = read_columns(run_dir / "metrics.csv")
    morph = read_columns(run_dir / "morphology.csv")
    if morph is not None and metrics is not None and "frame" in morph and "frame" in metrics:
        for tc in ("time", "time_h"):
            if tc not in morph and tc in metrics and len(metrics["frame"]):
                morph[tc] = np.interp(morph["frame"], metrics["frame"], metrics[tc])
    return metrics, morph


def fmt_time(t: float) -> str:
    return f"{t:g}".replace("+", "")


def series_value(table: dict, column: str, time_column: str, t: float) -> float:
    if table is None or column not in table or time_column not in table or not len(table[time_column]):
        return math.nan
    if table[column].dtype == object:  # text (e.g. a fusion class): the value of the last frame at or before t
        k = int(np.searchsorted(table[time_column], t + 1e-12, side="right")) - 1
        return table[column][k] if 0 <= k < len(table[column]) and t <= table[time_column][-1] + 1e-9 else None
    tt = table[time_column]
    if t < tt[0] - 1e-12 or t > tt[-1] + 1e-9 * max(1.0, abs(tt[-1])):
        return math.nan
    return float(np.interp(t, tt, table[column]))


def point_row(point: Point, run_dir: Path, study_dir: Path, axes: list[Axis], outputs: Outputs,
              missing: set | None = None) -> dict:
    """One row of the results table, read from the point's run folder."""
    rec = read_record(run_dir) or {}
    status = rec.get("status", "pending")
    row = {"point": point.index, "replicate": point.replicate, "seed": point.seed, "digest": point.digest,
           "status": status, "error": rec.get("error"), "wall_s": rec.get("wall_s"), "sim_s": rec.get("sim_s"),
           "sim_cpu_s": rec.get("sim_cpu_s"),
           "run_dir": str(run_dir.relative_to(study_dir)) if run_dir.is_relative_to(study_dir) else str(run_dir)}
    for a in axes:
        if a.name in point.values:
            row[a.name] = a.label_of(point.values[a.name])
        else:  # one-at-a-time designs leave the other axes at their base values
            v = [point.scenario.get(p) for p in a.paths]
            row[a.name] = a.label_of(v[0] if a._shared else v)
    metrics, morph = run_tables(run_dir) if status != "pending" else (None, None)
    n = len(metrics["frame"]) if metrics and "frame" in metrics else 0
    row["frames_done"] = max(n - 1, 0) if n else 0
    row["final_time"] = float(metrics["time"][-1]) if n and "time" in metrics else math.nan
    ok = status == "ok"
    for col in final_columns(metrics, morph, outputs):
        src = metrics if metrics is not None and col in metrics else morph
        if src is None or col not in src or not len(src[col]):
            if missing is not None:
                missing.add(col)
            row[f"final_{col}"] = math.nan
        else:
            v = src[col][-1]
            row[f"final_{col}"] = (v if isinstance(v, str) else float(v)) if ok else math.nan
    for col in outputs.series:
        src = metrics if metrics is not None and col in metrics else morph
        if ok and missing is not None and (src is None or col not in src):
            missing.add(col)
        for t in outputs.times:
            row[f"{col}_at_{fmt_time(t)}"] = series_value(src, col, outputs.time_column, t) if ok else math.nan
    if "morphology_error" in rec and rec["morphology_error"]:
        row["morphology_error"] = rec["morphology_error"]
    return row


def final_columns(metrics: dict | None, morph: dict | None, outputs: Outputs) -> list[str]:
    if outputs.final is not None:
        return list(outputs.final)
    cols = [c for c in (metrics or {}) if c not in TIME_COLUMNS]
    cols += [c for c in (morph or {}) if c not in TIME_COLUMNS and c not in cols]
    return cols


def assemble(points: list[Point], run_dirs: list[Path], study_dir: Path, axes: list[Axis], outputs: Outputs,
             warn: bool = True):
    """The results table (a pandas DataFrame) of ``points``, read from their run folders."""
    import pandas as pd

    missing: set = set()
    rows = [point_row(p, d, study_dir, axes, outputs, missing) for p, d in zip(points, run_dirs, strict=True)]
    df = pd.DataFrame(rows)
    # the union of columns over runs: order as first seen, metrics absent from a run are NaN
    if warn and missing:
        sys.stderr.write(f"warning: output columns not found in some runs (their entries are empty): "
                         f"{', '.join(sorted(missing))}\n")
    return df


def write_table(df, study_dir: Path, stem: str = "results") -> tuple[Path, Path]:
    """Write ``stem``.parquet and ``stem``.csv atomically into ``study_dir``."""
    from ..io.files import atomic_path

    pq, csv = study_dir / f"{stem}.parquet", study_dir / f"{stem}.csv"
    with atomic_path(pq) as tmp:
        df.to_parquet(tmp, index=False)
    with atomic_path(csv) as tmp:
        df.to_csv(tmp, index=False)
    return pq, csv
