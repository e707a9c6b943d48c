"""Fixtures of the analysis tests: synthetic run folders written with the real trajectory writer."""

from __future__ import annotations

from pathlib import Path

import analysis_synth as sy
import numpy as np
import pytest

from spherofuse.io import TrajectoryWriter


def write_run(path: Path, frames: list[tuple[np.ndarray, np.ndarray]], times=None, units=None,
              radius: float = 1.0, density: bool = True) -> Path:
    """A run folder holding ``trajectory.h5`` with the given (points, labels) frames (same labels)."""
    path.mkdir(parents=True, exist_ok=True)
    pts0, labels = frames[0] if frames else (np.zeros((4, 3)), np.array([0, 0, 1, 1]))
    n_sph = int(labels.max()) + 1
    first = np.array([np.argmax(labels == k) for k in range(n_sph)])
    last = np.array([len(labels) - np.argmax(labels[::-1] == k) for k in range(n_sph)])
    sph = {"centre": np.array([pts0[labels == k].mean(0) for k in range(n_sph)]),
           "radius": np.full(n_sph, radius), "material": ["m"] * n_sph, "model": ["solid"] * n_sph,
           "first": first, "last": last}
    attrs = {"units": units or {"system": "simulation"}, "spherofuse_version": "test", "seed": 0}
    with TrajectoryWriter(path / "trajectory.h5", spheroid=labels, mass=np.ones(len(labels)),
                          support_radius=np.full(len(labels), 0.3), rest_position=pts0, spheroids=sph,
                          attrs=attrs, dtype=np.float64, fields=("density",) if density else ()) as w:
        for k, (pts, _) in enumerate(frames):
            t = float(k) if times is None else float(times[k])
            w.append(t, pts, np.zeros_like(pts), fields={"density": np.full(len(pts), 1.0 + 0.1 * k)})
    (path / "scenario.toml").write_text("# synthetic\n")
    return path


@pytest.fixture
def doublet_run(tmp_path):
    """Three frames of a truncated-sphere doublet (theta 20, 45, 70 deg), ball radius 0.1, physical units."""
    thetas = (20.0, 45.0, 70.0)
    frames = [sy.doublet_ball_cloud(1.0, th, 0.1, 0.05) for th in thetas]
    units = {"system": "physical", "length_um": 150.0, "time_h": 2.0, "stress_pa": 100.0}
    run = write_run(tmp_path / "run", frames, units=units)
    return run, thetas


@pytest.fixture
def make_run():
    """The :func:`write_run` helper, as a fixture (the test folder is not a package)."""
    return write_run
