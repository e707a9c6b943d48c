"""Faults of the machine: unwritable outputs (a read-only folder, ``/proc``), a disk that fills during a run,
signals and ``kill -9``.  These go through the real entry point in a subprocess where a crash, a traceback
or a signal is what is tested."""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fault_tools import TINY_SCENARIO, assert_one_line, entry_point_env, run_entry_point

from spherofuse.io import TrajectoryReader

IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


def _scenario(tmp_path, frames: int, steps: int = 1) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(TINY_SCENARIO.replace("frames = 3\nsteps_per_frame = 2", f"frames = {frames}\n"
                                                                       f"steps_per_frame = {steps}"))
    return p


@contextlib.contextmanager
def _mount(target: Path, options: str, source: str = "tmpfs", fstype: str | None = "tmpfs"):
    """Mount (as root) or skip; always unmounted afterwards."""
    target.mkdir(parents=True, exist_ok=True)
    cmd = ["mount"] + (["-t", fstype] if fstype else []) + ["-o", options, source, str(target)]
    try:
        done = subprocess.run(cmd, capture_output=True, timeout=20)
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(f"cannot mount here ({exc})")
    if done.returncode != 0:
        pytest.skip(f"mounting is not permitted here ({done.stderr.decode(errors='replace').strip()[:100]})")
    try:
        yield target
    finally:
        subprocess.run(["umount", "-l", str(target)], capture_output=True, timeout=20)


@contextlib.contextmanager
def read_only_folder(tmp_path):
    """A folder no write into succeeds: a read-only bind mount as root, else a folder without write permission."""
    folder = tmp_path / "ro"
    folder.mkdir()
    (folder / "keep.txt").write_text("x")
    if IS_ROOT:
        with _mount(folder, "bind", source=str(folder), fstype=None):
            done = subprocess.run(["mount", "-o", "remount,ro,bind", str(folder)], capture_output=True)
            if done.returncode != 0:
                pytest.skip("cannot remount read-only here")
            yield folder
    else:
        folder.chmod(0o555)
        try:
            yield folder
        finally:
            folder.chmod(0o755)


def test_read_only_output_folder_is_one_line(verb, synthetic_run, tmp_path):
    scen = _scenario(tmp_path, 2)
    with read_only_folder(tmp_path) as ro:
        for argv in (["run", scen, "--out", ro / "run", "-q"],
                     ["render", synthetic_run, "--out", ro / "render", "-q", "--no-video", "--size", "64x64"],
                     ["report", synthetic_run, "--out", ro / "r.html", "-q"],
                     ["analyze", synthetic_run, "--out", ro / "m", "-q"]):
            line = verb.refused(argv, watch=[ro, synthetic_run])
            assert str(ro) in line and ("Read-only" in line or "ermission" in line), line


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="no /proc here")
def test_proc_output_is_one_line(verb, synthetic_run, tmp_path):
    scen = _scenario(tmp_path, 2)
    for argv in (["run", scen, "--out", "/proc/spherofuse-x", "-q"],
                 ["plot", synthetic_run, "--out", "/proc/spherofuse-x", "-q"],
                 ["report", synthetic_run, "--out", "/proc/spherofuse-x/r.html", "-q"]):
        assert "/proc/spherofuse-x" in verb.refused(argv, watch=[synthetic_run])


@pytest.mark.skipif(not IS_ROOT, reason="mounting a tiny tmpfs needs root")
def test_full_disk_stops_the_run_cleanly(tmp_path):
    scen = _scenario(tmp_path, 5000)
    with _mount(tmp_path / "tiny", "size=400k") as tiny:
        out = tiny / "run"
        proc = run_entry_point(["run", scen, "--out", out, "-q"], timeout=240)
        line = assert_one_line(proc, 1)
        assert "no space left" in line and "kept" in line and str(out) in line
        with TrajectoryReader(out) as r:
            n = r.n_frames
            assert 0 < n < 5001 and np.isfinite(r.positions(n - 1)).all()
        log = (out / "run.log").read_text()
        assert f"STOPPED at frame {n}" in log
        rows = (out / "metrics.csv").read_text().strip().splitlines()
        assert len(rows) - 1 == n


def _start_run(tmp_path, frames=100000):
    scen = _scenario(tmp_path, frames)
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "spherofuse", "run", str(scen), "--out", str(out), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=entry_point_env())
    return proc, out


def _wait_for_frames(proc, out, at_least: int, timeout: float = 120) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        partial = out / ".metrics.csv.partial"
        if partial.exists() and partial.read_text().count("\n") > at_least + 1:
            return
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("the run wrote no frames in time")


def _metrics_rows(out: Path) -> int:
    for name in ("metrics.csv", ".metrics.csv.partial"):
        p = out / name
        if p.exists():
            lines = [ln for ln in p.read_text().splitlines() if ln.strip()]
            return max(len(lines) - 1, 0)
    return 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_stops_the_run_like_ctrl_c(tmp_path, sig):
    if sig == signal.SIGINT and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        pytest.skip("SIGINT is ignored in this (background) process group, and so in the child")
    proc, out = _start_run(tmp_path)
    try:
        _wait_for_frames(proc, out, 3)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig and "Traceback" not in err and err.strip().endswith("interrupted"), err[-2000:]
    log = (out / "run.log").read_text()
    assert "INTERRUPTED at frame" in log, log
    with TrajectoryReader(out) as r:
        n = r.n_frames
    assert n >= 3 and f"frames written {n}" in log, (n, log)
    assert (out / "metrics.csv").exists() and _metrics_rows(out) <= n, (n, _metrics_rows(out))


def test_kill_9_at_random_moments_keeps_every_flushed_frame(tmp_path):
    """Three runs at once, each killed at its own random moment: every frame the file counts is readable."""
    rng = random.Random(13)
    runs = []
    for k in range(3):
        d = tmp_path / f"k{k}"
        d.mkdir()
        runs.append(_start_run(d))
    try:
        for proc, out in runs:
            _wait_for_frames(proc, out, 1)
        for proc, _ in runs:
            time.sleep(rng.uniform(0.0, 0.5))
            proc.send_signal(signal.SIGKILL)
        for proc, _ in runs:
            proc.communicate(timeout=30)
    finally:
        for proc, _ in runs:
            if proc.poll() is None:
                proc.kill()
    for _, out in runs:
        with TrajectoryReader(out) as r:
            n = r.n_frames
            assert n >= 1
            for f in range(n):
                assert np.isfinite(r.positions(f)).all()
        assert _metrics_rows(out) <= n


def test_a_stop_that_numba_turns_into_system_error_is_still_a_clean_stop(tmp_path, monkeypatch, capsys):
    # SIGTERM raised while Numba's dispatcher calls back into Python surfaces as SystemError ("returned a result
    # with an exception set"): with a stop requested that is the stop (one line, 128 + signal), without one a bug
    from spherofuse import interrupt
    from spherofuse.cli import main as cli_main
    from spherofuse.simulation import Simulation

    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)

    def stopped(self, *args, **kwargs):
        interrupt.request(signal.SIGTERM)
        raise SystemError("CPUDispatcher(<function _kernel_contacts>) returned a result with an exception set")

    monkeypatch.setattr(Simulation, "run", stopped)
    capsys.readouterr()
    assert cli_main(["run", str(scen), "--out", str(tmp_path / "r"), "-q"]) == 128 + signal.SIGTERM
    assert capsys.readouterr().err == "spherofuse run: interrupted\n"

    def crashed(self, *args, **kwargs):
        raise SystemError("a real bug")

    monkeypatch.setattr(Simulation, "run", crashed)
    with pytest.raises(SystemError, match="a real bug"):
        cli_main(["run", str(scen), "--out", str(tmp_path / "r2"), "-q"])
