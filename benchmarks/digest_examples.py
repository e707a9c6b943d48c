"""SHA-256 digests of every example's trajectory (positions, velocities and stored fields of every frame).

A refactor of the engine must leave every example bit-identical: run this before and after and compare::

    python benchmarks/digest_examples.py --frames 12 > before.txt
    ...change the code...
    python benchmarks/digest_examples.py --frames 12 > after.txt && diff before.txt after.txt

Frames are shortened (``--frames``) so the whole set finishes in minutes; the steps per frame, dt and every
other setting are the example's own.  Prints one line per example: name, particles, frames, digest.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def digest(path: Path, frames: int) -> tuple[int, str]:
    from spherofuse.scenario import Scenario
    from spherofuse.simulation import Simulation

    raw = tomllib.loads(path.read_text(encoding="utf-8"))
    raw.setdefault("solver", {})["frames"] = frames
    sim = Simulation(Scenario.from_dict(raw, base_dir=path.parent))
    h = hashlib.sha256()
    per_frame = sim.scenario.solver["steps_per_frame"]
    for frame in range(frames + 1):
        if frame > 0:
            sim.step(per_frame)
        h.update(np.ascontiguousarray(sim.x, np.float64).tobytes())
        h.update(np.ascontiguousarray(sim.v, np.float64).tobytes())
        fields = sim.fields()
        for name in sorted(fields):
            h.update(name.encode())
            h.update(np.ascontiguousarray(fields[name], np.float64).tobytes())
        h.update(repr(sorted(sim.metrics(fields.get("density")).items())).encode())
    return len(sim.x), h.hexdigest()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("examples", nargs="*", help="scenario files (default: examples/*.toml)")
    args = parser.parse_args(argv)
    paths = [Path(p) for p in args.examples] or sorted((ROOT / "examples").glob("*.toml"))
    for path in paths:
        n, d = digest(path, args.frames)
        sys.stdout.write(f"{path.name} {n} {args.frames} {d}\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
