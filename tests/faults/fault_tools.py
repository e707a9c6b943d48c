"""Tools of the fault-injection suite: run a verb, and check the promise made for every bad input.

The promise (``docs/formats.md``, "Command line"): exit status 2 for bad input (1 for a fault of the machine), no
traceback, at most one line on stderr, and nothing written.  Most faults run in process through
:func:`spherofuse.cli.main` (fast); signals, segmentation faults and hangs need the real entry point in a
subprocess (:func:`run_entry_point`).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from spherofuse.cli import main

#: A scenario that runs in well under a second: two spheroids of 20 particles, a few frames.
TINY_SCENARIO = """name = "tiny"
seed = 1

[solver]
frames = 3
steps_per_frame = 2

[materials.cells]
model = "solid"

[[spheroids]]
centre = [-1.05, 0.0, 0.0]
radius = 1.0
particles = 20
material = "cells"

[[spheroids]]
centre = [1.05, 0.0, 0.0]
radius = 1.0
particles = 20
material = "cells"
"""


def snapshot(*roots: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under ``roots`` with its size and modification time (to prove nothing changed)."""
    out: dict[str, tuple[int, int]] = {}
    for root in roots:
        root = Path(root)
        if not root.exists():
            continue
        for dirpath, dirnames, filenames in os.walk(root):
            for name in dirnames + filenames:
                p = Path(dirpath) / name
                try:
                    st = p.lstat()
                except OSError:
                    continue
                out[str(p)] = (st.st_size if not p.is_dir() else 0, st.st_mtime_ns if not p.is_dir() else 0)
    return out


class Verb:
    """Runs ``spherofuse ARGS`` in process; :meth:`refused` checks the promise for a bad input."""

    def __init__(self, capsys):
        self.capsys = capsys

    def __call__(self, argv: list[str]) -> tuple[int, str, str]:
        self.capsys.readouterr()
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse usage errors
            code = exc.code if isinstance(exc.code, int) else 2
        out, err = self.capsys.readouterr()
        return code, out, err

    def refused(self, argv: list[str], *, watch=(), absent=(), code: int = 2, contains: str | None = None) -> str:
        """Run ``argv`` and assert: exit ``code``, one stderr line, no traceback, nothing written.

        ``watch``: folders whose contents must not change; ``absent``: paths that must not appear.
        """
        before = snapshot(*watch)
        got, out, err = self(argv)
        argv = " ".join(str(a) for a in argv)[:300]
        lines = err.strip().splitlines()
        assert got == code, f"{argv}: exit {got} (wanted {code}); stderr: {err[-2000:]}"
        assert "Traceback" not in err and "Traceback" not in out, err
        assert len(lines) == 1, f"{argv}: {len(lines)} lines on stderr: {err[-2000:]}"
        assert len(lines[0]) < 600, f"{argv}: a {len(lines[0])}-character line: {lines[0][:300]}..."
        assert snapshot(*watch) == before, f"{argv}: wrote into {watch}"
        for p in absent:
            assert not Path(p).exists(), f"{argv}: wrote {p}"
        if contains is not None:
            assert contains in lines[0], f"{argv}: {lines[0]!r} lacks {contains!r}"
        return lines[0]


def entry_point_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2] / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("NUMBA_NUM_THREADS", "1")
    return env


def run_entry_point(args: list[str], *, timeout: float = 60, cwd=None) -> subprocess.CompletedProcess:
    """``python -m spherofuse ARGS`` in a subprocess (the real entry point: tracebacks, signals, crashes)."""
    return subprocess.run([sys.executable, "-m", "spherofuse", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd, env=entry_point_env())


def assert_one_line(proc: subprocess.CompletedProcess, code: int) -> str:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == code, f"exit {proc.returncode} (wanted {code}): {proc.stderr[-2000:]}"
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert len(lines) == 1, proc.stderr[-2000:]
    return lines[0]
