"""Writing a run folder (``docs/formats.md``): scenario.toml, trajectory.h5, metrics.csv, run.log.

:func:`run_simulation` drives a :class:`~spherofuse.simulation.Simulation` frame by frame and writes what it
produces; the stepping itself lives in the engine (this module only calls ``step``, ``check_stable``,
``fields`` and ``metrics``).
"""

from __future__ import annotations

import csv
import datetime as _dt
import os
import platform
import subprocess
import sys
import time as _time
from pathlib import Path

import numba
import numpy as np

from .. import __version__
from ..errors import SimulationUnstable
from .files import prepare_output_dir
from .trajectory import TrajectoryWriter


def git_commit() -> str:
    """The commit of the source tree this package runs from ("unknown" outside a git checkout)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5)
        if out.returncode != 0:
            return "unknown"
        commit = out.stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _physical_columns(row: dict, units: dict) -> dict:
    if units.get("system") != "physical":
        return row
    extra = {"time_h": row["time"] * units["time_h"]}
    for key, value in row.items():
        if key.startswith("com_distance_"):
            extra[f"{key}_um"] = value * units["length_um"]
    return {**row, **extra}


def run_simulation(sim, out, force: bool = False, progress: bool = True) -> Path:
    """Write the run folder of ``sim``: scenario.toml, trajectory.h5, metrics.csv, run.log."""
    from tqdm import tqdm

    sc = sim.scenario
    out = prepare_output_dir(out, force=force)
    solver = sc.solver
    frames = solver["frames"]
    per_frame = sim.state.steps_per_frame or solver["steps_per_frame"]  # a term may choose the step (tissue)
    units = sc.units
    commit = git_commit()
    (out / "scenario.toml").write_text(sc.to_toml(), encoding="utf-8")
    log_lines = [
        f"spherofuse {__version__} (commit {commit})",
        f"python {platform.python_version()} numpy {np.__version__} numba {numba.__version__}"
        f" threading {numba.threading_layer() if sim.threads > 1 else 'single thread'}",
        f"started {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}",
        f"command {' '.join(sys.argv)}",
        f"scenario {sc['name']}: {sim.n_spheroids} spheroids, {sim.n} particles, seed {sc.seed}",
        f"frames {frames} x {per_frame} steps, dt {sim.state.dt:g}, threads {sim.threads}",
        *sim.describe(),  # rest spacing, models, one line per active term
    ]
    attrs = {
        "spherofuse_version": __version__,
        "git_commit": commit,
        "seed": sc.seed,
        "scenario_toml": sc.to_toml(),
        "units": units,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    field_names = list(solver["fields"])
    writer = TrajectoryWriter(out / "trajectory.h5", spheroid=sim.spheroid, mass=sim.m, support_radius=sim.h,
                              rest_position=sim.x0, spheroids=sim.spheroid_table, attrs=attrs,
                              dtype=np.dtype(solver["precision"]), fields=field_names)
    partial = out / ".metrics.csv.partial"
    handle = partial.open("w", newline="", encoding="utf-8")
    table = None
    t0 = _time.perf_counter()
    failure = None
    bar = tqdm(total=frames, desc=f"run {sc['name']}", unit="frame", disable=not progress, file=sys.stderr,
               dynamic_ncols=True)
    try:
        for frame in range(frames + 1):
            if frame > 0:
                sim.step(per_frame)
            try:
                sim.check_stable(frame)
            except SimulationUnstable as exc:
                failure = exc
                break
            fields = sim.fields()
            row = _physical_columns({"frame": frame, **sim.metrics(fields.get("density"))}, units)
            if table is None:
                table = csv.DictWriter(handle, fieldnames=list(row))
                table.writeheader()
            table.writerow(row)
            handle.flush()
            writer.append(sim.time, sim.x, sim.v, {k: fields[k] for k in field_names},
                          link_pairs=sim.link_pairs, link_rest_length=sim.link_rest_length)
            if frame > 0:
                elapsed = _time.perf_counter() - t0
                bar.update(1)
                bar.set_postfix_str(f"t={sim.time:.3g} {sim.n * sim.steps_done / max(elapsed, 1e-9):.3g} "
                                    "particle-steps/s")
    finally:
        bar.close()
        writer.close()
        handle.close()
        os.replace(partial, out / "metrics.csv")
        wall = _time.perf_counter() - t0
        log_lines.append(f"wall time {wall:.3f} s, {sim.steps_done} steps, "
                         f"{sim.n * sim.steps_done / max(wall, 1e-9):.4g} particle-steps/s, "
                         f"pair-list builds {sim.pairs.builds if sim.pairs else 0}, collisions {sim.collision_count}")
        log_lines.append(f"frames written {writer.n_frames}")
        if failure is not None:
            log_lines.append(f"UNSTABLE: {failure}")
        (out / "run.log").write_text("\n".join(log_lines) + "\n", encoding="utf-8")
    if failure is not None:
        raise SimulationUnstable(f"{failure}; the {writer.n_frames} frames before it are kept in {out}")
    return out
