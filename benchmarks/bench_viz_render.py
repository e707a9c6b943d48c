"""Benchmark: render 500 frames of the default doublet to MP4 (target: under 2 minutes on 2 cores).

Usage::

    .venv/bin/python benchmarks/bench_viz_render.py [RUN_DIR]

Without RUN_DIR it makes the default demo run (``spherofuse demo``) in a temporary folder, or a synthetic
doublet of the same size (200 particles, 501 frames) if the demo verb is not available.  Prints wall time and
CPU time (this process and ffmpeg) for: video only, PNG frames + video (the default), and the report page.
The machine's load average is printed too: other processes on the 2 cores slow the wall time.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def cpu() -> float:
    s = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def main() -> None:
    from spherofuse.viz.render import RenderOptions, render_run
    from spherofuse.viz.report import write_report
    from spherofuse.viz.scene import RunData

    tmp = Path(tempfile.mkdtemp(prefix="bench_viz_"))
    if len(sys.argv) > 1:
        run = Path(sys.argv[1])
    else:
        run = tmp / "demo"
        r = subprocess.run(
            [sys.executable, "-m", "spherofuse", "demo", "--out", str(run), "-q"],
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            raise SystemExit(f"spherofuse demo failed: {r.stderr.strip()[-200:]}")
    with RunData(run) as rd:
        print(f"run: {run}  {rd.n_frames} frames, {len(rd.spheroid)} particles, fields {rd.field_names}")
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()[0]:.1f}")
    # warm the Numba cache (a first run on a fresh clone compiles the kernels once, ~10 s)
    render_run(
        run, tmp / "warm", opts=RenderOptions(width=64, height=36), frames="0:2", png=False, quiet=True
    )
    for label, kw in (
        ("video only (1280x720, ssaa 2)", dict(png=False)),
        ("PNG frames + video (default)", dict()),
        ("video only, 960x540", dict(png=False, opts=RenderOptions(width=960, height=540))),
    ):
        out = tmp / label.split()[0]
        c0, t0 = cpu(), time.perf_counter()
        res = render_run(run, out, quiet=True, force=True, **kw)
        wall, used = time.perf_counter() - t0, cpu() - c0
        n = len(res["frames"])
        size = res["video"].stat().st_size / 1e6
        print(
            f"{label:34s} {n} frames: wall {wall:6.1f} s ({n / wall:5.1f} frames/s), CPU {used:6.1f} s, "
            f"mp4 {size:.1f} MB"
        )
    c0, t0 = cpu(), time.perf_counter()
    page = write_report(run, tmp / "report.html")
    print(
        f"{'report page':34s} wall {time.perf_counter() - t0:6.1f} s, CPU {cpu() - c0:6.1f} s, "
        f"{page.stat().st_size / 1e6:.1f} MB"
    )
    print(f"load average at end: {os.getloadavg()[0]:.1f}; outputs in {tmp}")


if __name__ == "__main__":
    main()
