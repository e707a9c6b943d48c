"""The result of a run in one line: what ``spherofuse run`` and ``analyze`` say when they finish.

A lab user's first question after a run is "did they fuse, and how far?": the final centre distance (from
``metrics.csv``), the contact (neck) length, the fusion class and the volume of the construct (from the
morphology of the last frame, :func:`.morphology.analyze_run`, with its 3D measures).  The volume names its
source: the construct's surface mesh (``surfaces/construct_NNNNN.ply``) when one exists for that frame, else
the particles' kernel iso-surface.  Right after ``run`` there is usually no mesh yet, so a later ``analyze``
of the same frame, once ``surfaces`` has written one, can report a different volume; the label tells them apart.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import numpy as np


def _number(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def final_row(run_dir: str | os.PathLike) -> dict:
    """Morphology of the last frame of a run (3D measures only, no silhouette) plus the final centre distances.

    Returns a dict with the morphology columns of :func:`.morphology.analyze_frame` for the last frame, ``time``,
    ``frame``, ``n_spheroids`` and ``com_distance_<i>_<j>`` from the last row of ``metrics.csv`` (when written).
    """
    import pandas as pd

    from ..io import TrajectoryReader
    from .morphology import AnalyzeOptions, analyze_run

    run_dir = Path(run_dir)
    with TrajectoryReader(run_dir) as traj:
        n_spheroids = int(np.max(traj.spheroid)) + 1 if len(traj.spheroid) else 0
    df = analyze_run(run_dir, AnalyzeOptions(silhouette=False), frames=[-1])
    row = df.iloc[-1].to_dict()
    row["n_spheroids"] = n_spheroids
    metrics = run_dir / "metrics.csv"
    if metrics.exists():
        last = pd.read_csv(metrics).iloc[-1]
        row.update({k: float(v) for k, v in last.items() if str(k).startswith("com_distance_")})
    row["units"] = dict(df.attrs.get("units", {})) if hasattr(df, "attrs") else {}
    return row


def _length(row: dict, key: str, unit: str) -> str:
    if f"{key}_um" in row and np.isfinite(_number(row[f"{key}_um"])):
        return f"{_number(row[f'{key}_um']):.4g} µm"
    return f"{_number(row.get(key)):.4g} {unit}"


#: How the summary names ``morphology.analyze_frame``'s ``volume_source``.
VOLUME_SOURCES = {"mesh": "surface mesh", "particles": "particle iso-surface"}


def describe(row: dict, unit: str = "length units") -> str:
    """One sentence of the fusion state in ``row`` (see :func:`final_row` or a row of ``morphology.csv``).

    The volume is followed by its source in brackets (``VOLUME_SOURCES``) when the row names one.
    """
    n = int(row.get("n_spheroids", 2))
    volume = _number(row.get("volume"))
    if "volume_um3" in row and np.isfinite(_number(row["volume_um3"])):
        vol = f"volume {_number(row['volume_um3']):.4g} µm³"
    else:
        vol = f"volume {volume:.4g} {unit}³"
    source = VOLUME_SOURCES.get(str(row.get("volume_source", "")))
    if source:
        vol += f" ({source})"
    if n == 2 and "fusion_class" in row:
        parts = []
        if "com_distance_0_1_um" in row and np.isfinite(_number(row["com_distance_0_1_um"])):
            parts.append(f"centre distance {_number(row['com_distance_0_1_um']):.4g} µm")
        elif "com_distance_0_1" in row:
            parts.append(f"centre distance {_number(row['com_distance_0_1']):.4g} {unit}")
        parts.append(f"contact {_length(row, 'contact_length', unit)}")
        angle = _number(row.get("fusion_angle_deg"))
        if np.isfinite(angle):
            parts.append(f"fusion angle {angle:.1f}°")
        parts.append(f"fusion class {row['fusion_class'] or 'unknown'}")
        parts.append(vol)
        return ", ".join(parts)
    if n == 1:
        return f"one spheroid, {vol}"
    classes = Counter(str(row[k]) for k in row
                      if k.startswith("pair_") and k.endswith("_fusion_class") and "silhouette" not in k)
    touching = int(_number(row.get("n_touching_pairs", 0)) or 0)
    dists = [_number(v) for k, v in row.items() if k.startswith("com_distance_")]
    parts = [f"{n} spheroids", f"{_plural(touching, 'pair')} in contact"]
    fused = {c: k for c, k in classes.items() if c not in ("none", "")}
    if fused:
        parts.append("fused pairs: " + ", ".join(f"{k} {c}" for c, k in sorted(fused.items())))
    if dists:
        parts.append(f"closest centre distance {min(dists):.4g} {unit}")
    parts.append(vol)
    return ", ".join(parts)


def run_summary(run_dir: str | os.PathLike) -> str:
    """``"final state (frame F, time T): centre distance D, contact C, fusion class K, volume V (source)"``."""
    row = final_row(run_dir)
    when = f"time {_number(row['time']):.4g}"
    if "time_h" in row and np.isfinite(_number(row["time_h"])):  # a run in physical units: say the hours too
        when += f" = {_number(row['time_h']):.4g} h"
    return f"final state (frame {int(row['frame'])}, {when}): {describe(row)}"
