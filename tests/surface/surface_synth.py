"""Synthetic particle clouds and trajectories for the surface tests (no solver involved)."""

from __future__ import annotations

import numpy as np

from spherofuse.io.trajectory import TrajectoryWriter


def lattice_ball(radius=1.0, spacing=0.35, centre=(0.0, 0.0, 0.0)):
    """Cubic-lattice particles inside a ball (the outer layer sits about half a spacing inside it)."""
    n = int(np.ceil(radius / spacing)) + 1
    g = np.arange(-n, n + 1) * spacing
    p = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    p = p[np.linalg.norm(p, axis=1) < radius - 0.25 * spacing]
    return p + np.asarray(centre, float)


def write_trajectory(path, frames_positions, spheroid, radii, centres, times=None, units=None, fields=()):
    """Write a trajectory.h5 holding the given (F, N, 3) positions (velocities by frame differences)."""
    frames_positions = np.asarray(frames_positions, float)
    n_frames, n, _ = frames_positions.shape
    spheroid = np.asarray(spheroid, np.int64)
    n_sph = len(radii)
    first = np.array([np.flatnonzero(spheroid == s).min() for s in range(n_sph)])
    last = np.array([np.flatnonzero(spheroid == s).max() + 1 for s in range(n_sph)])
    times = np.arange(n_frames, dtype=float) * 0.1 if times is None else np.asarray(times, float)
    with TrajectoryWriter(
            path, spheroid=spheroid, mass=np.ones(n), support_radius=np.full(n, 0.7),
            rest_position=frames_positions[0] if n_frames else np.zeros((n, 3)),
            spheroids={"centre": np.asarray(centres, float), "radius": np.asarray(radii, float),
                       "material": ["cells"] * n_sph, "model": ["solid"] * n_sph,
                       "first": first, "last": last},
            attrs={"units": units or {"system": "simulation"}, "seed": 0}, dtype=np.float64,
            fields=tuple(fields)) as w:
        for f in range(n_frames):
            nxt = frames_positions[min(f + 1, n_frames - 1)]
            vel = (nxt - frames_positions[f]) / 0.1
            w.append(times[f], frames_positions[f], vel,
                     fields={name: np.full(n, float(f)) for name in fields})


def doublet_run(run_dir, n_frames=6, gap=0.1, approach=0.02, units=None, fields=("density",)):
    """A run folder with two lattice balls (radius 1) approaching each other by ``approach`` per frame."""
    run_dir.mkdir(parents=True, exist_ok=True)
    a = lattice_ball(centre=(-1.0 - gap / 2, 0, 0))
    b = lattice_ball(centre=(1.0 + gap / 2, 0, 0))
    x0 = np.concatenate([a, b])
    spheroid = np.concatenate([np.zeros(len(a), int), np.ones(len(b), int)])
    shift = np.where(spheroid[:, None] == 0, 1.0, -1.0) * np.array([1.0, 0, 0])
    frames = np.stack([x0 + f * approach * shift for f in range(n_frames)])
    write_trajectory(run_dir / "trajectory.h5", frames, spheroid, [1.0, 1.0],
                     [(-1.0 - gap / 2, 0, 0), (1.0 + gap / 2, 0, 0)], units=units, fields=fields)
    return run_dir


def fusing_doublet_frames(n_frames=60, approach=0.35, gap=0.1):
    """Two lattice balls that approach, flatten against each other and spin slowly (a smooth non-rigid
    motion)."""
    a = lattice_ball(centre=(-1.0 - gap / 2, 0, 0))
    b = lattice_ball(centre=(1.0 + gap / 2, 0, 0))
    x0 = np.concatenate([a, b])
    sph = np.concatenate([np.zeros(len(a), int), np.ones(len(b), int)])
    local = x0 - np.where(sph[:, None] == 0, a.mean(0), b.mean(0))
    sign = np.where(sph == 0, 1.0, -1.0)
    frames = []
    for f in range(n_frames):
        s = f / (n_frames - 1)
        x = x0.copy()
        x[:, 0] += sign * approach * s
        x += local * np.array([-0.1 * s, 0.05 * s, 0.05 * s])
        th = 0.3 * s
        c, si = np.cos(th), np.sin(th)
        frames.append(x @ np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]]).T)
    return np.stack(frames), sph
