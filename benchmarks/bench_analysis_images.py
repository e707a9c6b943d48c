"""Benchmark: time to segment and measure one microscope image, by image size.

Run: ``.venv/bin/python benchmarks/bench_analysis_images.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from spherofuse.analysis.image import SegmentOptions, measure_image

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "analysis"))
import analysis_synth as sy  # noqa: E402  (the synthetic doublets live with the tests)


def main():
    print(f"{'image':>12s} {'a (px)':>7s} {'ms / image':>11s} {'neck err %':>11s}")
    for h, w, a in ((300, 420, 70), (600, 840, 140), (1200, 1680, 280)):
        img, t = sy.microscope_image(a, 45.0, shape=(h, w), seed=3, clutter=60)
        g = img / 255.0
        measure_image(g, 1.0, SegmentOptions())
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            m = measure_image(g, 1.0, SegmentOptions()).measures
            ts.append(time.perf_counter() - t0)
        print(f"{h:5d}x{w:<6d} {a:7d} {1e3 * min(ts):11.1f} {100 * (m.contact / t['contact'] - 1):11.2f}")


if __name__ == "__main__":
    main()
