"""Default surfaces of fused constructs have no artifacts: no crinkles, flaps, tails or stray pieces.

The frames are the first and last (500) of ``examples/fig04_three.toml`` (three solid spheroids fused into one
body, paper figure 4) and ``examples/fig05_fluid.toml`` (the fluid doublet, figure 5), stored in ``data/`` as
float32 positions (the trajectory's own precision) so that the test does not depend on how the engine evolves.
Regenerate with ``spherofuse run examples/fig04_three.toml --out R`` and saving frames 0 and 500 of
``R/trajectory.h5`` (positions, spheroid, spheroids' radius and centre, time).

Before issue 14 the default was ``advect``; on these frames its construct had 1.3 % (fig 4) of its edges folded
by more than 60 degrees (up to 129 degrees: spheroid 0 crinkled, spheroid 1 with a tail) and an area 13 % above
the particle method's; the limits below fail on such surfaces.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import trimesh
from surface_synth import write_trajectory

from spherofuse.cli import main
from spherofuse.surface.mesh import Mesh, check_watertight, surface_defects, volume_area
from spherofuse.surface.particles import particle_radius, reconstruct_particles
from spherofuse.surface.pipeline import _particle_spacing

DATA = Path(__file__).parent / "data"
CASES = {"fig04_triangle": "fig04_three_frames_0_500.npz", "fig05_fluid_doublet": "fig05_fluid_frames_0_500.npz"}


@pytest.fixture(scope="module", params=sorted(CASES))
def fused_run(request, tmp_path_factory):
    d = np.load(DATA / CASES[request.param])
    run = tmp_path_factory.mktemp(request.param) / "run"
    run.mkdir()
    write_trajectory(run / "trajectory.h5", d["positions"].astype(np.float64), d["spheroid"].astype(np.int64),
                     d["radius"], d["centre"], times=d["time"])
    assert main(["mesh", str(run), "-q"]) == 0          # the defaults a user gets
    return run, d["positions"][-1].astype(np.float64), d["positions"][0].astype(np.float64)


def _load(path) -> Mesh:
    tm = trimesh.load(str(path), process=False)
    return Mesh(np.asarray(tm.vertices, np.float64), np.asarray(tm.faces, np.int64))


def test_default_surface_of_fused_body_is_one_smooth_closed_body(fused_run):
    run, _, _ = fused_run
    mesh = _load(run / "surfaces" / "construct_00001.ply")
    assert check_watertight(mesh)
    defects = surface_defects(mesh)
    assert defects["n_components"] == 1 and defects["small_components"] == 0   # no stray pieces or blobs
    assert defects["fold_fraction"] < 1e-3, defects           # no crinkles or flaps
    assert defects["max_fold_deg"] < 45.0, defects             # no folded-over edge anywhere
    m = pd.read_csv(run / "surface_metrics.csv")
    assert list(m["n_bodies"]) == [m.loc[0, "n_bodies"], 1] and m["watertight"].all()


def test_default_surface_matches_a_fine_particle_surface(fused_run):
    """Area and curvature against the particle method at three times finer voxels (its converged surface)."""
    run, x, x0 = fused_run
    coarse = _load(run / "surfaces" / "construct_00001.ply")
    rp = particle_radius(_particle_spacing(x0))
    fine = reconstruct_particles(x, rp, rp / 3.0)
    (v, a), (vf, af) = volume_area(coarse), volume_area(fine)
    assert abs(a / af - 1) < 0.03 and abs(v / vf - 1) < 0.03
    # the mean curvature integrated over the surface (sum of edge length x dihedral angle / 2) is a measure of
    # how much the surface bends: crinkles and flaps raise it far above the fine surface's
    def total_mean_curvature(mesh):
        tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        edges = tm.vertices[tm.face_adjacency_edges]
        return float(np.sum(np.linalg.norm(edges[:, 0] - edges[:, 1], axis=1) * tm.face_adjacency_angles) / 2)

    assert abs(total_mean_curvature(coarse) / total_mean_curvature(fine) - 1) < 0.1
    # and the surface encloses the particles: the winding number (solid angle / 4 pi) is 1 at each of them
    assert np.all(np.abs(_winding_numbers(coarse, x) - 1.0) < 1e-6)


def _winding_numbers(mesh: Mesh, points: np.ndarray) -> np.ndarray:
    """Sum of the triangles' solid angles seen from each point over 4 pi (Van Oosterom & Strackee 1983)."""
    tri = mesh.vertices[mesh.faces]                       # (F, 3, 3)
    r = tri[None, :, :, :] - points[:, None, None, :]     # (P, F, 3, 3)
    a, b, c = r[:, :, 0], r[:, :, 1], r[:, :, 2]
    la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
    num = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc + np.einsum("pfi,pfi->pf", b, c) * la
           + np.einsum("pfi,pfi->pf", c, a) * lb)
    return 2.0 * np.arctan2(num, den).sum(axis=1) / (4.0 * np.pi)
