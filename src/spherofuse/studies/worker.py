"""What runs on a worker: one study point into its run folder, and a JIT warm-up.

A point is finished when its run folder holds ``point.json`` (written last, atomically): the status (``ok`` or
``failed``), the error, the wall time and the point's parameters.  Everything the results table needs is read
back from the folder, so a worker that dies loses at most the point it was running.

Everything a worker needs besides the point itself travels in one :class:`WorkerSettings`, given to the
:class:`~spherofuse.studies.execute.Executor` once and passed with every task and to the warm-up, so that a
new setting (e.g. code a worker must load before it can read a scenario) has one place to go.
"""

from __future__ import annotations

import json
import os
import socket
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

POINT_FILE = "point.json"
MORPHOLOGY_FILE = "morphology.csv"


@dataclass(frozen=True)
class WorkerSettings:
    """What every point of a study needs on its worker, besides the point's own scenario.

    Attributes
    ----------
    morphology : measure each run's morphology into ``morphology.csv`` (what ``spherofuse analyze`` writes)
    analyze : the validated morphology settings (:data:`spherofuse.studies.spec.ANALYZE_KEYS` plus ``view``
        and ``thresholds``); empty: the defaults of ``analyze``
    plugins : plug-in files (``--plugin``) each worker loads before it reads a scenario; default: the files
        loaded in the process that makes the settings (registration is per process, so a worker must load them
        itself)
    """

    morphology: bool = False
    analyze: dict = field(default_factory=dict)
    plugins: tuple[str, ...] = field(default_factory=lambda: _loaded_plugin_files())

    def load_plugins(self) -> None:
        """Load :attr:`plugins` in this process (a file already loaded is not loaded again)."""
        if self.plugins:
            from ..plugins import load_plugins

            load_plugins(self.plugins)

    def analyze_options(self):
        """The :class:`spherofuse.analysis.morphology.AnalyzeOptions` of these settings."""
        from ..analysis.morphology import AnalyzeOptions

        return AnalyzeOptions(**self.analyze)


def _loaded_plugin_files() -> tuple[str, ...]:
    from ..plugins import loaded_plugins

    return tuple(loaded_plugins())


def write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary name (a reader never sees half a file)."""
    from ..io.files import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=str), encoding="utf-8")


def run_point(spec: dict, settings: WorkerSettings | None = None) -> dict:
    """Run one study point.

    Parameters
    ----------
    spec : dict
        ``digest``, ``scenario`` (the resolved scenario dict), ``run_dir``, ``params`` (the point's axis values,
        JSON-able), ``index``, ``replicate``.
    settings : what every point of the study needs (default: no morphology)

    Returns
    -------
    dict
        The record also written to ``run_dir/point.json``.  Failures (an unstable run, any exception) are
        recorded there with their message, never raised: the study goes on.
    """
    from ..errors import SimulationUnstable
    from ..scenario import Scenario
    from ..simulation import Simulation

    settings = settings or WorkerSettings()
    run_dir = Path(spec["run_dir"])
    t0 = time.perf_counter()
    record = {"digest": spec["digest"], "index": spec.get("index"), "replicate": spec.get("replicate"),
              "params": spec.get("params", {}), "host": socket.gethostname(), "pid": os.getpid(),
              "started": time.time(), "status": "ok", "error": None}
    sim_s = sim_cpu = None
    t_sim, c_sim = t0, time.process_time()
    try:
        settings.load_plugins()
        sc = Scenario.from_dict(spec["scenario"])
        if sc.digest() != spec["digest"]:
            raise RuntimeError(f"scenario digest {sc.digest()} differs from the study's {spec['digest']} "
                               "(different spherofuse versions on the workers?)")
        t_sim, c_sim = time.perf_counter(), time.process_time()
        Simulation(sc).run(run_dir, force=True, progress=False)
        sim_s, sim_cpu = time.perf_counter() - t_sim, time.process_time() - c_sim
        if settings.morphology:
            record["morphology_error"] = measure_morphology(run_dir, settings)
    except SimulationUnstable as exc:
        sim_s, sim_cpu = time.perf_counter() - t_sim, time.process_time() - c_sim
        record.update(status="failed", error=f"SimulationUnstable: {exc}".replace(str(run_dir), "its run folder"))
    except Exception as exc:  # noqa: BLE001 - every failure of a point is recorded, the study goes on
        record.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    record["wall_s"] = time.perf_counter() - t0
    record["sim_s"] = sim_s
    record["sim_cpu_s"] = sim_cpu  # CPU seconds of this process: the run's cost whatever else loads the machine
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(run_dir / POINT_FILE, record)
    from ..io.files import record_prepared

    record_prepared()  # the point's run folder is spherofuse's (a worker never reaches the CLI's own record)
    return record


def measure_morphology(run_dir: Path, settings: WorkerSettings) -> str | None:
    """Write ``run_dir/morphology.csv`` as ``spherofuse analyze`` does; return an error message or None.

    The table and its number format are those of ``analyze`` (a test compares the two files byte for byte).
    """
    from ..analysis.morphology import analyze_run
    from ..errors import InputError
    from ..io.files import atomic_path

    try:
        df = analyze_run(run_dir, settings.analyze_options(), progress=False)
    except InputError as exc:
        return str(exc).replace(str(run_dir), "its run folder")
    with atomic_path(run_dir / MORPHOLOGY_FILE) as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    return None


def warm_up(settings: WorkerSettings | None = None) -> float:
    """Compile (or load from the on-disk cache) the Numba kernels by running a tiny doublet; return seconds."""
    from ..scenario import Scenario
    from ..simulation import Simulation

    t0 = time.perf_counter()
    if settings is not None:
        settings.load_plugins()
    sc = Scenario.default().with_overrides({"spheroids.0.particles": 20, "spheroids.1.particles": 20,
                                            "solver.frames": 1, "solver.steps_per_frame": 2})
    with tempfile.TemporaryDirectory(prefix="spherofuse-warm-") as tmp:
        Simulation(sc).run(Path(tmp) / "run", force=True, progress=False)
    return time.perf_counter() - t0
