"""Trajectory file: round trip, and a killed run leaves a readable file with the frames done so far."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from spherofuse.errors import InputError
from spherofuse.io.trajectory import TrajectoryReader, TrajectoryWriter, load_trajectory


def _write(path, frames=3, n=5):
    rng = np.random.default_rng(0)
    spheroids = {"centre": [[0, 0, 0]], "radius": [1.0], "material": ["cells"], "model": ["solid"],
                 "first": [0], "last": [n]}
    data = []
    with TrajectoryWriter(path, spheroid=np.zeros(n), mass=np.ones(n), support_radius=np.ones(n),
                          rest_position=np.zeros((n, 3)), spheroids=spheroids,
                          attrs={"seed": 3, "units": {"system": "simulation"}}, dtype=np.float64,
                          fields=("density",)) as w:
        for f in range(frames):
            x, v = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
            pairs = np.array([[0, f % n]]) if f else None
            w.append(0.1 * f, x, v, {"density": np.full(n, f)}, link_pairs=pairs,
                     link_rest_length=None if pairs is None else [0.5])
            data.append((x, v))
    return data


def test_round_trip(tmp_path):
    data = _write(tmp_path / "t.h5")
    traj = load_trajectory(tmp_path / "t.h5")
    assert traj.n_frames == 3 and traj.n_particles == 5 and traj.n_spheroids == 1
    np.testing.assert_array_equal(traj.positions[2], data[2][0])
    np.testing.assert_array_equal(traj.fields["density"][1], 1.0)
    assert traj.links[0][0].shape == (0, 2) and traj.links[2][0].tolist() == [[0, 2]]
    assert traj.attrs["seed"] == 3 and traj.units == {"system": "simulation"}
    with TrajectoryReader(tmp_path / "t.h5") as r:
        np.testing.assert_array_equal(r.positions(-1), data[2][0])
        with pytest.raises(InputError, match="frame: 7 is out of range"):
            r.positions(7)
    sub = load_trajectory(tmp_path / "t.h5", frames=[0, 2])
    assert sub.n_frames == 2 and sub.frames.tolist() == [0, 2]


def test_whole_and_per_frame_reads_agree(tmp_path, monkeypatch):
    """Small datasets are read whole on first use, larger ones frame by frame: the same frames either way, and each
    read is a copy (a caller changing it changes nothing else)."""
    import spherofuse.io.trajectory as trajectory

    data = _write(tmp_path / "t.h5", frames=4)
    got = {}
    for limit in (trajectory.WHOLE_READ_BYTES, 0):
        monkeypatch.setattr(trajectory, "WHOLE_READ_BYTES", limit)
        with TrajectoryReader(tmp_path / "t.h5") as r:
            got[limit] = [(r.positions(f), r.velocities(f), r.field("density", f)) for f in range(4)]
            assert (r._whole["positions"] is False) == (limit == 0)
            first = r.positions(0)
            first[:] = 99.0
            np.testing.assert_array_equal(r.positions(0), data[0][0])
    for (xa, va, da), (xb, vb, db), (x, v) in zip(*got.values(), data, strict=True):
        np.testing.assert_array_equal(xa, x)
        np.testing.assert_array_equal(xb, x)
        np.testing.assert_array_equal(va, v)
        np.testing.assert_array_equal(vb, v)
        np.testing.assert_array_equal(da, db)


def test_missing_or_corrupt_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_trajectory(tmp_path / "none.h5")
    (tmp_path / "junk.h5").write_bytes(b"not hdf5 at all")
    with pytest.raises(InputError, match="not a readable HDF5 file"):
        load_trajectory(tmp_path / "junk.h5")


def test_killed_run_leaves_readable_frames(tmp_path):
    scenario = tmp_path / "long.toml"
    scenario.write_text("""
[solver]
frames = 100000
steps_per_frame = 1
[materials.cells]
[[spheroids]]
centre = [-1.05, 0, 0]
radius = 1.0
particles = 30
material = "cells"
[[spheroids]]
centre = [1.05, 0, 0]
radius = 1.0
particles = 30
material = "cells"
""")
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "spherofuse", "run", str(scenario), "--out", str(out), "-q"])
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            time.sleep(0.5)
            metrics = out / ".metrics.csv.partial"
            if metrics.exists() and metrics.read_text().count("\n") > 20:
                break
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    traj = load_trajectory(out)
    assert traj.n_frames >= 10
    assert np.isfinite(traj.positions).all()
    assert np.all(np.diff(traj.time) > 0)


def test_unreadable_tail_rows_are_not_complete_frames():
    """A killed run can leave the last rows of a dataset unreadable (HDF5 "addr overflow"): the reader drops
    them from the end, and only from the end."""
    from spherofuse.io.trajectory import _readable_frames

    class Rows:
        def __init__(self, n, bad):
            self.shape, self.bad = (n,), set(bad)

        def __getitem__(self, k):
            if k in self.bad:
                raise OSError("Can't synchronously read data (addr overflow)")
            return 0.0

    assert _readable_frames([Rows(12, []), Rows(12, [])], 12) == 12
    assert _readable_frames([Rows(12, []), Rows(13, [10, 11, 12])], 12) == 10
    assert _readable_frames([Rows(12, [11]), Rows(12, [9])], 12) == 11     # frame 9: damage before a good one
    assert _readable_frames([Rows(5, [0, 1, 2, 3, 4])], 5) == 0
    assert _readable_frames([Rows(12, [3])], 12) == 12          # damage inside: reported when read, not hidden
