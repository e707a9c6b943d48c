"""Synthetic run folders for the viewers' tests (no solver involved; a test fixture, not installed).

:func:`write_synthetic_run` writes a folder that follows the run-folder contract (``scenario.toml``,
``trajectory.h5``, ``metrics.csv``, ``run.log``) for a doublet (or more spheroids in a row) whose centres
approach each other while the spheroids flatten where they meet: a kinematic stand-in for a fusion, with
smooth per-particle fields, so the pictures and pages can be checked without running a simulation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spherofuse.io import TrajectoryWriter


def ball_lattice(radius: float, spacing: float) -> np.ndarray:
    """Points of a cubic lattice (spacing ``spacing``) inside a ball of ``radius`` centred at 0."""
    m = int(np.ceil(radius / spacing)) + 1
    g = (np.arange(-m, m + 1) + 0.5) * spacing
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    p = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return p[np.linalg.norm(p, axis=1) <= radius]


def synthetic_positions(rest: np.ndarray, spheroid: np.ndarray, centres0: np.ndarray, s: float) -> np.ndarray:
    """Positions at progress ``s`` in [0, 1]: centres approach, particles flatten at the midplane."""
    mid = centres0.mean(axis=0)
    centres = mid + (centres0 - mid) * (1.0 - 0.3 * s)
    x = rest + centres[spheroid] - centres0[spheroid]
    if len(centres0) > 1:
        axis = centres0[-1] - centres0[0]
        axis = axis / np.linalg.norm(axis)
        rel = (x - mid) @ axis
        side = np.sign((centres[spheroid] - mid) @ axis)
        cross = np.minimum(rel * side, 0.0)  # how far a particle has crossed the midplane
        x = x - np.outer(cross * side, axis)  # pushed back onto the midplane ...
        radial = x - mid - np.outer((x - mid) @ axis, axis)
        x = x + radial * (0.25 * s * np.exp(-np.abs(rel)))[:, None]  # ... and bulged outward near it
    return x


def write_synthetic_run(
    path,
    *,
    n_frames: int = 40,
    n_spheroids: int = 2,
    radius: float = 1.0,
    spacing: float = 0.35,
    physical: bool = True,
    fields=("density", "stress_norm", "plastic_strain", "volume_ratio"),
    meshes_every: int = 0,
    seed: int = 7,
) -> Path:
    """Write a synthetic run folder and return its path.

    Parameters
    ----------
    path : folder to create (may exist, is filled)
    n_frames : output frames
    n_spheroids : spheroids in a row along x, touching
    radius, spacing : spheroid radius and lattice spacing (simulation units)
    physical : store physical units (200 µm per length unit, 0.05 h per time unit)
    fields : per-frame fields to store
    meshes_every : if > 0, write ``surfaces/spheroid{s}_{frame:05d}.ply`` and ``construct_{frame:05d}.ply``
        (icospheres at the moving centres) every that many frames
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    ball = ball_lattice(radius, spacing)
    centres0 = np.array(
        [[(2 * s - (n_spheroids - 1)) * (radius + 0.5 * spacing), 0.0, 0.0] for s in range(n_spheroids)]
    )
    rest = np.concatenate([ball + c for c in centres0])
    spheroid = np.repeat(np.arange(n_spheroids), len(ball))
    n = len(rest)
    first = np.arange(n_spheroids) * len(ball)
    units = (
        {"system": "physical", "length_um": 200.0, "time_h": 0.05, "stress_pa": 100.0}
        if physical
        else {"system": "simulation"}
    )
    scenario = (
        "# synthetic run written by tests/viz/synthetic_run.py (kinematic, not a simulation)\n"
        f"seed = {seed}\n\n[units]\nlength_um = 200.0\ntime_h = 0.05\n\n"
        '[materials.cells]\nmodel = "solid"\nyoung_modulus = 1.0\npoisson_ratio = 0.3\n'
        "volume_constant = 1.0\nelastic_limit = 0.1\nplastic_limit = 0.5\nrest_density = 1.0\n\n"
        + "".join(
            f'[[spheroids]]\ncentre = [{c[0]:.4f}, 0.0, 0.0]\nradius = {radius}\nmaterial = "cells"\n\n'
            for c in centres0
        )
        + f"[solver]\ndt = 0.01\noutput_frames = {n_frames}\n"
    )
    (path / "scenario.toml").write_text(scenario)
    times = np.arange(n_frames) * 0.1
    rng = np.random.default_rng(seed)
    jitter = rng.normal(scale=0.01 * spacing, size=(n_frames, n, 3))
    traj = path / "trajectory.h5"
    if traj.exists():
        traj.unlink()
    rows = []
    prev = None
    with TrajectoryWriter(
        traj,
        spheroid=spheroid,
        mass=np.full(n, 0.04),
        support_radius=np.full(n, 2 * spacing),
        rest_position=rest,
        spheroids={
            "centre": centres0,
            "radius": np.full(n_spheroids, radius),
            "material": ["cells"] * n_spheroids,
            "model": ["solid"] * n_spheroids,
            "first": first,
            "last": first + len(ball),
        },
        attrs={
            "spherofuse_version": "synthetic",
            "git_commit": "none",
            "seed": seed,
            "scenario_toml": scenario,
            "units": units,
            "created": "synthetic",
        },
        fields=fields,
    ) as w:
        for f in range(n_frames):
            s = f / max(n_frames - 1, 1)
            x = synthetic_positions(rest, spheroid, centres0, s) + jitter[f]
            v = np.zeros_like(x) if prev is None else (x - prev) / 0.1
            prev = x
            mid_dist = np.abs(x[:, 0] - x[:, 0].mean())
            vals = {
                "density": 1.0 + 0.05 * s * np.exp(-mid_dist),
                "stress_norm": s * np.exp(-2 * mid_dist)
                + 0.01 * np.linalg.norm(rest - centres0[spheroid], axis=1),
                "plastic_strain": 0.3 * s * s * np.exp(-3 * mid_dist),
                "volume_ratio": 1.0 - 0.02 * s * np.exp(-mid_dist),
            }
            w.append(times[f], x, v, fields={k: vals[k] for k in fields})
            com = np.array([x[spheroid == k].mean(axis=0) for k in range(n_spheroids)])
            row = {"frame": f, "time": times[f]}
            for i in range(n_spheroids):
                for j in range(i + 1, n_spheroids):
                    row[f"com_distance_{i}_{j}"] = float(np.linalg.norm(com[i] - com[j]))
            row["kinetic_energy"] = float(0.5 * 0.04 * (v**2).sum())
            row["mean_density"] = float(vals["density"].mean())
            row["max_abs_J_minus_1"] = float(np.abs(vals["volume_ratio"] - 1).max())
            if physical:
                row["time_h"] = times[f] * 0.05
            rows.append(row)
            if meshes_every and f % meshes_every == 0:
                _write_meshes(path, f, com, radius)
    import csv

    with open(path / "metrics.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    (path / "run.log").write_text("synthetic run (tests/viz/synthetic_run.py)\n")
    return path


def _write_meshes(path: Path, frame: int, centres: np.ndarray, radius: float) -> None:
    import trimesh

    folder = path / "surfaces"
    folder.mkdir(exist_ok=True)
    parts = []
    for s, c in enumerate(centres):
        m = trimesh.creation.icosphere(subdivisions=3, radius=radius)
        m.apply_translation(c)
        m.export(folder / f"spheroid{s}_{frame:05d}.ply")
        parts.append(m)
    trimesh.util.concatenate(parts).export(folder / f"construct_{frame:05d}.ply")
