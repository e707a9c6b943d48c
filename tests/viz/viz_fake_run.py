"""Stand-in for ``spherofuse run SCENARIO --out OUT -q`` in the live-view tests.

Writes a synthetic doublet frame by frame (sleeping between frames, so a reader sees a growing file) and
copies the scenario's ``youngs_modulus`` into the trajectory's ``seed`` attribute, so a test can tell which
parameters a run was started with.
"""

import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from spherofuse.io import TrajectoryWriter

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script: find the fixtures beside it
from synthetic_run import ball_lattice, synthetic_positions  # noqa: E402

scenario, out = Path(sys.argv[1]), Path(sys.argv[3])
n_frames, pause = int(sys.argv[4]), float(sys.argv[5])
doc = tomllib.loads(scenario.read_text())
out.mkdir(parents=True)
(out / "scenario.toml").write_text(scenario.read_text())
ball = ball_lattice(1.0, 0.5)
c0 = np.array([[-1.2, 0, 0], [1.2, 0, 0]])
rest = np.concatenate([ball + c for c in c0])
sp = np.repeat([0, 1], len(ball))
n = len(rest)
with TrajectoryWriter(
    out / "trajectory.h5",
    spheroid=sp,
    mass=np.ones(n),
    support_radius=np.ones(n),
    rest_position=rest,
    spheroids={
        "centre": c0,
        "radius": [1, 1],
        "material": ["cells"] * 2,
        "model": ["solid"] * 2,
        "first": [0, len(ball)],
        "last": [len(ball), n],
    },
    attrs={"units": {"system": "simulation"}, "seed": float(doc["materials"]["cells"]["youngs_modulus"])},
    fields=("density",),
) as w:
    for f in range(n_frames):
        x = synthetic_positions(rest, sp, c0, f / max(n_frames - 1, 1))
        w.append(0.1 * f, x, np.zeros_like(x), fields={"density": np.ones(n)})
        time.sleep(pause)
