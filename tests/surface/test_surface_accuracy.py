"""Accuracy of the surface pipeline against analytic shapes (volume and area within 1 %, convergence)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ellipeinc, ellipkinc
from surface_synth import lattice_ball

from spherofuse.surface.levelset import LevelSet, displacement_grid, sphere_distance
from spherofuse.surface.mesh import (
    check_watertight,
    connected_bodies,
    extract_isosurface,
    simplify,
    volume_area,
)

R = 1.0
H_DEFAULT = R / 16          # the default grid spacing: smallest radius / 16


def grid(lo, hi, h):
    lo = np.asarray(lo, float)
    shape = tuple(int(n) for n in np.ceil((np.asarray(hi, float) - lo) / h).astype(int) + 1)
    return lo, shape


def sphere_mesh(h, centre=(0.1, -0.05, 0.02), radius=R):
    origin, shape = grid([-1.5] * 3, [1.5] * 3, h)
    phi = sphere_distance(origin, h, shape, np.asarray(centre), radius, 5 * h)
    return extract_isosurface(phi, origin, h, 5 * h)


def ellipsoid_area(a, b, c):
    """Exact area of an ellipsoid (a >= b >= c) by Legendre's incomplete elliptic integrals."""
    a, b, c = sorted((a, b, c), reverse=True)
    phi = np.arccos(c / a)
    m = (a * a * (b * b - c * c)) / (b * b * (a * a - c * c))
    s = np.sin(phi)
    legendre = ellipeinc(phi, m) * s * s + ellipkinc(phi, m) * np.cos(phi) ** 2
    return 2 * np.pi * c * c + 2 * np.pi * a * b / s * legendre


def test_sphere_volume_area_default_resolution():
    mesh = sphere_mesh(H_DEFAULT)
    v, a = volume_area(mesh)
    # marching cubes cuts chords inside a convex surface: error ~ (h/R)^2; measured -0.23 % / -0.12 %; 1 %
    # bound
    assert abs(v / (4 / 3 * np.pi) - 1) < 0.01
    assert abs(a / (4 * np.pi) - 1) < 0.01
    assert check_watertight(mesh)
    assert connected_bodies(mesh) == 1


def test_sphere_converges_with_refinement():
    errs = []
    for h in (R / 6, R / 12, R / 24):
        v, a = volume_area(sphere_mesh(h))
        errs.append(abs(v / (4 / 3 * np.pi) - 1))
    # second order: each halving of h divides the error by about 4; require at least 2 (robust to phase)
    assert errs[1] < errs[0] / 2 and errs[2] < errs[1] / 2


def test_lens_of_two_spheres_union():
    d = 1.4                                 # centre distance < 2R: the spheres overlap in a lens
    h = H_DEFAULT
    origin, shape = grid([-1.9, -1.2, -1.2], [1.9, 1.2, 1.2], h)
    c1, c2 = np.array([-d / 2, 0, 0]), np.array([d / 2, 0, 0])
    phi = np.minimum(sphere_distance(origin, h, shape, c1, R, 5 * h),
                     sphere_distance(origin, h, shape, c2, R, 5 * h))
    mesh = extract_isosurface(phi, origin, h, 5 * h)
    v, a = volume_area(mesh)
    lens = np.pi * (4 * R + d) * (2 * R - d) ** 2 / 12
    v_exact = 2 * 4 / 3 * np.pi * R ** 3 - lens
    a_exact = 2 * (4 * np.pi * R ** 2 - 2 * np.pi * R * (R - d / 2))
    # the crease of the union adds O(h) error along one circle only; measured -0.16 % / -0.55 %; 1 % bound
    assert abs(v / v_exact - 1) < 0.01
    assert abs(a / a_exact - 1) < 0.01
    assert check_watertight(mesh)
    assert connected_bodies(mesh) == 1


def test_two_separate_spheres_are_two_bodies():
    h = 0.1
    origin, shape = grid([-2.5, -1.2, -1.2], [2.5, 1.2, 1.2], h)
    phi = np.minimum(sphere_distance(origin, h, shape, np.array([-1.3, 0, 0]), R, 0.5),
                     sphere_distance(origin, h, shape, np.array([1.3, 0, 0]), R, 0.5))
    mesh = extract_isosurface(phi, origin, h, 0.5)
    assert connected_bodies(mesh) == 2
    assert check_watertight(mesh)


def test_mls_reproduces_affine_fields():
    x = lattice_ball()
    A = np.array([[0.01, -0.02, 0.005], [0.02, 0.003, -0.01], [0.0, 0.01, -0.004]])
    t = np.array([0.003, -0.001, 0.002])
    d = x @ A.T + t
    hv = 0.175
    origin = np.array([-1.2, -1.2, -1.2])
    D = displacement_grid(x, d, origin, hv, (15, 15, 15), 2.5 * 0.35)
    nodes = origin + hv * np.stack(np.meshgrid(*[np.arange(15)] * 3, indexing="ij"), -1)
    inside = np.linalg.norm(nodes, axis=-1) < 1.2   # the cloud ends at 0.91; its surface band reaches 1.2
    exact = nodes @ A.T + t
    # exact for affine fields up to round-off
    assert np.abs(D[inside] - exact[inside]).max() < 1e-10


def _advect(ls, frames_fn, n_frames, hv, support):
    for f in range(n_frames):
        x0, x1 = frames_fn(f), frames_fn(f + 1)
        D = displacement_grid(x0, x1 - x0, ls.origin, hv, ls_vshape(ls, hv), support)
        ls.step(D, ls.origin, hv, float(np.abs(D).max()) * np.sqrt(3))


def ls_vshape(ls, hv):
    return tuple(int(n) for n in np.ceil((np.asarray(ls.shape) - 1) * ls.h / hv).astype(int) + 2)


def _mesh(ls):
    phi, o = ls.crop()
    return extract_isosurface(phi, o, ls.h, ls.stored)


def test_advected_ellipsoid_volume_area():
    """A sphere stretched by a uniform strain becomes an ellipsoid with semi-axes (1.3, 1, 1/1.3)."""
    x = lattice_ball()
    h = H_DEFAULT
    origin, shape = grid([-1.6, -1.3, -1.3], [1.6, 1.3, 1.3], h)
    ls = LevelSet(origin, h, shape, 3, np.zeros(3), R)
    n = 30

    def frame(f):
        s = 1 + 0.3 * f / n
        return x * np.array([s, 1.0, 1.0 / s])

    _advect(ls, frame, n, 0.175, 2.5 * 0.35)
    mesh = _mesh(ls)
    v, a = volume_area(mesh)
    v_exact = 4 / 3 * np.pi * 1.3 * 1.0 / 1.3
    a_exact = ellipsoid_area(1.3, 1.0, 1 / 1.3)
    # measured -0.63 % (volume) and -0.50 % (area) at h = R/16 (validation/surfaces/accuracy.md); 1 % bound
    assert abs(v / v_exact - 1) < 0.01
    assert abs(a / a_exact - 1) < 0.01
    assert check_watertight(mesh)


def test_rigid_motion_keeps_volume_over_500_frames():
    """Translation by 1.5 R plus a quarter turn about an off-centre axis, in 500 frames, on a coarse grid."""
    x = lattice_ball()
    h = 0.1                       # coarse grid (R/10) to keep the test cheap
    origin, shape = grid([-1.6, -1.6, -1.5], [3.4, 2.0, 1.5], h)
    ls = LevelSet(origin, h, shape, 3, np.zeros(3), R)
    v0, a0 = volume_area(_mesh(ls))
    n = 500
    axis_point = np.array([0.3, 0.3, 0.0])

    def frame(f):
        th = 0.5 * np.pi * f / n
        c, s = np.cos(th), np.sin(th)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        return (x - axis_point) @ rot.T + axis_point + np.array([1.5 * f / n, 0, 0])

    _advect(ls, frame, n, 0.175, 2.5 * 0.35)
    mesh = _mesh(ls)
    v, a = volume_area(mesh)
    # measured +0.01 % after 500 frames at h = R/10; the requirement is 1 %
    assert abs(v / v0 - 1) < 0.01
    assert abs(a / a0 - 1) < 0.01
    assert check_watertight(mesh)
    # the surface followed the particles: its centroid is where the cloud's centroid went
    assert np.linalg.norm(mesh.vertices.mean(axis=0) - frame(n).mean(axis=0)) < 0.5 * h


@pytest.mark.parametrize("ratio", [0.5, 0.8])
def test_simplify_keeps_watertight_and_volume(ratio):
    mesh = sphere_mesh(H_DEFAULT)
    v0, _ = volume_area(mesh)
    simple = simplify(mesh, ratio)
    assert simple.n_faces <= mesh.n_faces * (1 - ratio) * 1.1 + 8
    assert check_watertight(simple)
    v, _ = volume_area(simple)
    # quadric placement keeps vertices on the surface; measured < 0.3 % change at 80 % removal
    assert abs(v / v0 - 1) < 0.01
