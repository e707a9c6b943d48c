"""Writing a run folder (``docs/formats.md``): scenario.toml, trajectory.h5, metrics.csv, run.log.

:func:`run_simulation` drives a :class:`~spherofuse.simulation.Simulation` frame by frame and writes what it
produces; the stepping itself lives in the engine (this module only calls ``step``, ``check_stable``,
``fields`` and ``metrics``).
"""

from __future__ import annotations

import contextlib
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

from .. import __version__, interrupt
from ..errors import SimulationUnstable, SpherofuseError
from .files import prepare_output_dir, settle_output_dir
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
    term_lines = sim.describe()  # first: a plug-in's describe() that fails does so before anything is written
    # results that force replaces are set aside until the run ends: a run that fails or is stopped puts them back
    out = prepare_output_dir(out, force=force, purpose="run", set_aside=True)
    try:
        out = _write_run(sim, out, progress, term_lines)
    except BaseException as exc:
        failed = settle_output_dir(out, succeeded=False)
        if failed is not None and isinstance(exc, SpherofuseError):
            raise type(exc)(str(exc).replace(f"kept in {out}", f"kept in {failed}").replace(
                "kept there", f"kept in {failed}") + f"; {out} holds its previous results again") from None
        if failed is not None:
            sys.stderr.write(f"note: {out} holds its previous results again; this run's frames are in {failed}\n")
        raise
    settle_output_dir(out, succeeded=True)
    return out


def _write_run(sim, out: Path, progress: bool, term_lines: list[str]) -> Path:
    """The body of :func:`run_simulation`, writing into the prepared folder ``out``."""
    from ..progress import progress_bar as tqdm

    sc = sim.scenario
    solver = sc.solver
    frames = solver["frames"]
    per_frame = solver["steps_per_frame"]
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
        (f"frames {frames} x {per_frame} steps" if sim.state.frame_time is None and solver["dt"] != "auto" else
         f"frames {frames} of time {sim.frame_time:.5g} each (steps_per_frame {per_frame} x the paper's step 0.01; "
         f"{round(sim.frame_time / sim.state.dt)} steps per frame at the start, following the stable step)"
         if sim.state.frame_time is None else
         f"frames {frames} of time {sim.state.frame_time:.5g} each (set by the model)")
        + f", dt {solver['dt']} ({sim.state.dt:.5g} at the start; stable step {sim.stable_dt()[0]:.5g}"
        + ("; auto takes half of it" if solver["dt"] == "auto" else "") + f"), threads {sim.threads}"
        + (f" ({sim.threads_capped} asked; NUMBA_NUM_THREADS = {numba.config.NUMBA_NUM_THREADS} allows no more)"
           if sim.threads_capped else ""),
        *term_lines,  # rest spacing, models, one line per active term
    ]
    attrs = {
        "spherofuse_version": __version__,
        "git_commit": commit,
        "seed": sc.seed,
        "scenario_toml": sc.to_toml(),
        "units": units,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    plugins = sim.plugin_files()
    if plugins:  # a re-run needs the same plug-in code: its files and their digests go with the results
        attrs["plugins"] = plugins
    field_names = list(solver["fields"])
    writer = TrajectoryWriter(out / "trajectory.h5", spheroid=sim.spheroid, mass=sim.m, support_radius=sim.h,
                              rest_position=sim.x0, spheroids=sim.spheroid_table, attrs=attrs,
                              dtype=np.dtype(solver["precision"]), fields=field_names)
    partial = out / ".metrics.csv.partial"
    handle = partial.open("w", newline="", encoding="utf-8")
    table = None
    t0 = _time.perf_counter()
    failure = None
    stop = _RunStop()
    frame_bytes = sim.n * (6 + len(field_names)) * np.dtype(solver["precision"]).itemsize
    if sim.threads_capped and progress:
        sys.stderr.write(f"note: solver.threads {sim.threads_capped} asked, {sim.threads} used "
                         f"(NUMBA_NUM_THREADS = {numba.config.NUMBA_NUM_THREADS} allows no more)\n")
    bar = tqdm(total=frames, desc=f"run {sc['name']}", unit="frame", disable=not progress, file=sys.stderr,
               dynamic_ncols=True)
    try:
        for frame in range(frames + 1):
            stop.frame = frame
            interrupt.check()  # a stop request swallowed inside h5py or Numba still ends the run here
            # overflow on the way to a blow-up is the guards' to report, in one line, not NumPy's warnings
            with np.errstate(over="ignore", invalid="ignore"):
                try:
                    if frame > 0:
                        sim.advance_frame()
                    sim.check_stable(frame)
                except SimulationUnstable as exc:
                    failure = exc
                    break
                fields = sim.fields()
                row = _physical_columns({"frame": frame, **sim.metrics(fields.get("density"))}, units)
            try:
                # room checked first: HDF5 leaves a file it failed to extend unreadable, so the run stops
                # while the trajectory is still whole
                stop.check_room(out, frame_bytes + 16 * len(sim.link_pairs))
                # a frame and its metrics row are written as one (Ctrl-C/SIGTERM wait until both are), the
                # frame first: even kill -9 between the two leaves no more metrics rows than frames
                with _signals_held():
                    writer.append(sim.time, sim.x, sim.v, {k: fields[k] for k in field_names},
                                  link_pairs=sim.link_pairs, link_rest_length=sim.link_rest_length)
                    if table is None:
                        table = csv.DictWriter(handle, fieldnames=list(row))
                        table.writeheader()
                    table.writerow(row)
                    handle.flush()
            except (OSError, RuntimeError) as exc:  # a full disk or a failing device: stop, keep what was flushed
                if isinstance(exc, RuntimeError) and "errno" not in str(exc):
                    raise
                stop.disk = exc
                break
            if frame > 0:
                elapsed = _time.perf_counter() - t0
                # the postfix without a redraw of its own: update() redraws as often as the bar allows (rarely
                # off a terminal, progress.py)
                bar.set_postfix_str(f"t={sim.time:.3g}, {sim.n * sim.steps_done / max(elapsed, 1e-9):.3g} "
                                    "particle-steps/s", refresh=False)
                bar.update(1)
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (the command line turns it into KeyboardInterrupt)
        stop.interrupted = True
        raise
    except SystemError:  # the stop raised inside a call from a Numba kernel's dispatcher: the same stop
        if not interrupt.requested():
            raise
        stop.interrupted = True
        raise KeyboardInterrupt from None
    finally:
        with _signals_held():  # a second Ctrl-C or SIGTERM must not cut the closing of the outputs short
            _finish_run(stop, bar, writer, handle, partial, out, sim, t0, log_lines, failure)
    if stop.disk is not None:
        raise SpherofuseError(f"writing {out} failed at frame {stop.frame} ({_os_reason(stop.disk)}); the "
                              f"{writer.n_frames} frames written before are kept there")
    if failure is not None:
        raise SimulationUnstable(f"{failure}; the {writer.n_frames} frames before it are kept in {out}")
    return out


def _finish_run(stop, bar, writer, handle, partial, out, sim, t0, log_lines, failure) -> None:
    """Close the trajectory and metrics and write run.log, saying how and where the run ended."""
    bar.close()
    stop.close_outputs(writer, handle, partial, out / "metrics.csv")
    wall = _time.perf_counter() - t0
    log_lines.append(f"wall time {wall:.3f} s, {sim.steps_done} steps, "
                     f"{sim.n * sim.steps_done / max(wall, 1e-9):.4g} particle-steps/s, "
                     f"pair-list builds {sim.pairs.builds if sim.pairs else 0}, collisions {sim.collision_count}")
    log_lines.append(f"frames written {writer.n_frames}")
    if sim.governor is not None:
        log_lines.append(sim.governor.summary())
    if failure is not None:
        log_lines.append(f"UNSTABLE: {failure}")
    log_lines.extend(stop.log_lines(writer.n_frames))
    stop.write_log(out / "run.log", log_lines)


@contextlib.contextmanager
def _signals_held():
    """Defer SIGINT and SIGTERM while the block runs (main thread only); a deferred one is re-raised after."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is signal.SIG_IGN:  # an ignored signal stays ignored
            continue
        previous[sig] = signal.signal(sig, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if caught:
        interrupt.request(caught[0])
        raise KeyboardInterrupt


def _os_reason(exc: BaseException) -> str:
    """The system's reason for a failed write, in words (h5py wraps ENOSPC in its own message)."""
    import errno

    strerror = getattr(exc, "strerror", None)
    text = f"{strerror or ''} {exc}".lower()
    if getattr(exc, "errno", None) == errno.ENOSPC or "no space" in text or "errno = 28" in text:
        return "no space left on the device"
    first = str(exc).strip().splitlines()
    return (strerror or (first[0] if first else type(exc).__name__))[:160]


class _RunStop:
    """Why and where a run stopped early (interrupted, disk full), and closing its outputs whatever happens.

    Every step of closing is tried on its own: a full disk may fail the metrics flush, the trajectory close or
    the log, and each failure must not hide the others' results (the frames already flushed stay readable).
    """

    def __init__(self):
        self.frame = 0
        self.interrupted = False
        self.disk: OSError | None = None

    #: Space kept free beside each frame for HDF5's metadata, the metrics row and run.log.
    RESERVE_BYTES = 256 * 1024

    def check_room(self, out: Path, frame_bytes: int) -> None:
        """Raise ENOSPC before a frame that might not fit (so the trajectory is never left half-extended)."""
        import errno

        try:
            st = os.statvfs(out)
        except (OSError, AttributeError):
            return
        if st.f_blocks == 0:  # a file system that reports no size (some network/FUSE ones): nothing to check
            return
        free = st.f_bavail * st.f_frsize
        if free < 2 * frame_bytes + self.RESERVE_BYTES:
            raise OSError(errno.ENOSPC, f"no space left on the device ({free / 1024:.0f} KiB free)", str(out))

    def close_outputs(self, writer, handle, partial: Path, final: Path) -> None:
        for close in (writer.close, handle.close):
            try:
                close()
            except (OSError, RuntimeError) as exc:
                self.disk = self.disk or exc
        try:
            os.replace(partial, final)
        except OSError as exc:
            self.disk = self.disk or exc

    def log_lines(self, n_frames: int) -> list[str]:
        lines = []
        if self.interrupted:
            lines.append(f"INTERRUPTED at frame {self.frame} (signal or Ctrl-C); {n_frames} frames kept")
        if self.disk is not None:
            lines.append(f"STOPPED at frame {self.frame}: writing failed ({_os_reason(self.disk)}); "
                         f"{n_frames} frames kept")
        return lines

    def write_log(self, path: Path, lines: list[str]) -> None:
        try:
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        except OSError as exc:  # no room even for the log: the error message says what was kept
            self.disk = self.disk or exc
