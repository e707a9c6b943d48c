"""The default doublet from 100 to 6,400 particles per spheroid: time to the end and agreement of the curves.

Runs ``validation/resolution/validate_resolution.py`` with the 6,400 case added (about 12,800 particles and
~25,000 steps: minutes on 2 cores), writing its CSV and figure to ``--out`` (default /tmp/bench_resolution)::

    python benchmarks/bench_resolution.py [--counts 100 400 1600 6400] [--frames 500] [--out DIR]
"""

import runpy
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--counts" not in args:
        args = ["--counts", "100", "400", "1600", "6400", *args]
    if "--out" not in args:
        args = [*args, "--out", "/tmp/bench_resolution"]
    sys.argv = [str(ROOT / "validation" / "resolution" / "validate_resolution.py"), *args]
    runpy.run_path(sys.argv[0], run_name="__main__")
