"""What runs on a worker: one study point into its run folder, and a JIT warm-up.

A point is finished when its run folder holds ``point.json`` (written last, atomically): the status (``ok`` or
``failed``), the error, the wall time and the point's parameters.  Everything the results table needs is read
back from the folder, so a worker that dies loses at most the point it was running.
"""

from __future__ import annotations

import json
import os
import socket
import tempfile
import time
from pathlib import Path

POINT_FILE = "point.json"


def write_json_atomic(path: Path, data: dict) -> None:
    """Write ``data`` as JSON to ``path`` through a temporary name (a reader never sees half a file)."""
    from ..io.files import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=str), encoding="utf-8")


def run_point(spec: dict) -> dict:
    """Run one study point.

    Parameters
    ----------
    spec : dict
        ``digest``, ``scenario`` (the resolved scenario dict), ``run_dir``, ``params`` (the point's axis values,
        JSON-able), ``index``, ``replicate``, ``morphology`` (run ``spherofuse analyze`` on the run folder, with
        the options ``morphology_args``).

    Returns
    -------
    dict
        The record also written to ``run_dir/point.json``.  Failures (an unstable run, any exception) are
        recorded there with their message, never raised: the study goes on.
    """
    from ..errors import SimulationUnstable
    from ..scenario import Scenario
    from ..simulation import run_scenario

    run_dir = Path(spec["run_dir"])
    t0 = time.perf_counter()
    record = {"digest": spec["digest"], "index": spec.get("index"), "replicate": spec.get("replicate"),
              "params": spec.get("params", {}), "host": socket.gethostname(), "pid": os.getpid(),
              "started": time.time(), "status": "ok", "error": None}
    sim_s = sim_cpu = None
    t_sim, c_sim = t0, time.process_time()
    try:
        sc = Scenario.from_dict(spec["scenario"])
        if sc.digest() != spec["digest"]:
            raise RuntimeError(f"scenario digest {sc.digest()} differs from the study's {spec['digest']} "
                               "(different spherofuse versions on the workers?)")
        t_sim, c_sim = time.perf_counter(), time.process_time()
        run_scenario(sc, run_dir, force=True, progress=False)
        sim_s, sim_cpu = time.perf_counter() - t_sim, time.process_time() - c_sim
        if spec.get("morphology"):
            record["morphology_error"] = _analyze(run_dir, spec.get("morphology_args") or [])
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
    return record


def _analyze(run_dir: Path, extra: list[str]) -> str | None:
    """Run ``spherofuse analyze RUN_DIR`` (writes morphology.csv); return an error message or None."""
    import contextlib
    import io

    from ..cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            status = main(["analyze", str(run_dir), "-q", *extra])
        except SystemExit as exc:  # argparse usage errors
            status = exc.code
    if status != 0:
        return err.getvalue().strip().splitlines()[-1] if err.getvalue().strip() else f"exit status {status}"
    return None


def warm_up() -> float:
    """Compile (or load from the on-disk cache) the Numba kernels by running a tiny doublet; return seconds."""
    from ..scenario import Scenario
    from ..simulation import run_scenario

    t0 = time.perf_counter()
    sc = Scenario.default().with_overrides({"spheroids.0.particles": 20, "spheroids.1.particles": 20,
                                            "solver.frames": 1, "solver.steps_per_frame": 2})
    with tempfile.TemporaryDirectory(prefix="spherofuse-warm-") as tmp:
        run_scenario(sc, Path(tmp) / "run", force=True, progress=False)
    return time.perf_counter() - t0
