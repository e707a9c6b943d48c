"""Benchmark: time per frame of ``analyze`` and of its parts (3D measures, silhouette, volume).

Prints figures for a demo-sized doublet (about 100 particles per spheroid, spacing 0.32) and for denser
clouds.  Run: ``.venv/bin/python benchmarks/bench_analysis_morphology.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from spherofuse.analysis.morphology import AnalyzeOptions, analyze_frame, silhouette_measures
from spherofuse.analysis.profile import DEFAULT_THRESHOLDS
from spherofuse.analysis.shape3d import measure_pair, particle_volume_area

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "analysis"))
import analysis_synth as sy  # noqa: E402  (the synthetic doublets live with the tests)


def best(fn, repeat=5):
    fn()                                   # warm-up (Numba compile / cache load)
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def main():
    print(f"{'case':34s} {'N':>7s} {'3D ms':>8s} {'silh. ms':>9s} {'volume ms':>10s} {'frame ms':>9s}")
    for label, spacing in (("demo-sized (a/s = 3.2)", 0.316), ("a/s = 6", 1 / 6), ("a/s = 12", 1 / 12)):
        pts, lab = sy.doublet_lattice(1.0, 40.0, spacing, jitter=0.05, seed=1)
        r = 0.5 * spacing
        t3 = best(lambda pts=pts, lab=lab, r=r: measure_pair(pts, lab, r))
        t2 = best(lambda pts=pts, r=r: silhouette_measures(pts, r, (0, 0, 1), 400, DEFAULT_THRESHOLDS))
        tv = best(lambda pts=pts, s=spacing: particle_volume_area(pts, s))
        tf = best(lambda pts=pts, lab=lab, r=r, s=spacing: analyze_frame(pts, lab, r, AnalyzeOptions(), s, s ** 3,
                                                                         np.ones(len(pts))))
        print(f"{label:34s} {len(pts):7d} {1e3 * t3:8.1f} {1e3 * t2:9.1f} {1e3 * tv:10.1f} {1e3 * tf:9.1f}")
    for px in (200, 400, 800):
        pts, lab = sy.doublet_lattice(1.0, 40.0, 0.316, seed=1)
        t2 = best(lambda px=px, pts=pts: silhouette_measures(pts, 0.158, (0, 0, 1), px, DEFAULT_THRESHOLDS))
        print(f"silhouette {px:4d} px across: {1e3 * t2:7.1f} ms")


if __name__ == "__main__":
    main()
