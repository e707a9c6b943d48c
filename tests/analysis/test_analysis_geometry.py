"""Accuracy of the 3D and silhouette measures on truncated-sphere doublets (errata 9)."""

from __future__ import annotations

import analysis_synth as sy
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spherofuse.analysis.morphology import silhouette_measures
from spherofuse.analysis.profile import deepest_valley, fusion_class, parse_thresholds
from spherofuse.analysis.shape3d import (
    measure_pair,
    mesh_volume_area,
    particle_volume_area,
    principal_extents,
)
from spherofuse.errors import InputError

THETAS = (10, 20, 30, 40, 50, 60, 70, 80)
R_BALL = 0.1
# Surface particles 0.025 apart on the eroded spheres: scallops of depth 0.025^2 / (8 * 0.1) = 8e-4 a between
# them, below 0.5 % of the smallest neck (2 a sin 10 deg = 0.35 a); the 2 % tolerance is the issue's.
TOL = 0.02


def _rel(a, b):
    return abs(a / b - 1.0)


@pytest.fixture(scope="module")
def clouds():
    return {th: sy.doublet_ball_cloud(1.0, th, R_BALL, 0.025) for th in THETAS}


@pytest.mark.parametrize("theta", THETAS)
def test_3d_measures_match_truncated_spheres(clouds, theta):
    pts, lab = clouds[theta]
    m = measure_pair(pts, lab, R_BALL)
    t = sy.truth(1.0, theta)
    assert _rel(m["length"], t["length"]) < TOL
    assert _rel(m["width"], t["width"]) < TOL
    assert _rel(m["contact"], t["contact"]) < TOL
    assert abs(m["sin2_theta"] - t["sin2_theta"]) < 2 * TOL * t["sin2_theta"]
    assert abs(m["fusion_angle_deg"] - theta) < 1.0


@pytest.mark.parametrize("theta", THETAS)
def test_silhouette_measures_match_truncated_spheres(clouds, theta):
    pts, lab = clouds[theta]
    m = silhouette_measures(pts, R_BALL, (0.0, 0.0, 1.0), 400, parse_thresholds(None))
    t = sy.truth(1.0, theta)
    assert _rel(m["length"], t["length"]) < TOL
    assert _rel(m["width"], t["width"]) < TOL
    assert _rel(m["contact"], t["contact"]) < TOL
    # body of revolution from the outline: measured within 0.1 %; tolerance 1 %
    assert _rel(m["volume"], t["volume"]) < 0.01 and _rel(m["area"], t["area"]) < 0.01


def test_measures_do_not_depend_on_orientation_or_position():
    rng = np.random.default_rng(3)
    axis = rng.normal(size=3)
    pts, lab = sy.doublet_ball_cloud(1.0, 35.0, R_BALL, 0.03, axis=axis)
    pts = pts + np.array([5.0, -2.0, 0.5])
    m = measure_pair(pts, lab, R_BALL)
    t = sy.truth(1.0, 35.0)
    for k in ("length", "width", "contact"):
        assert _rel(m[k], t[k]) < TOL
    # seen along a direction perpendicular to the doublet axis the silhouette is the side view
    view = np.cross(axis, [0.0, 0.0, 1.0])
    s = silhouette_measures(pts, R_BALL, view / np.linalg.norm(view), 400, parse_thresholds(None))
    for k in ("length", "width", "contact"):
        assert _rel(s[k], t[k]) < TOL


def test_end_on_view_has_no_neck():
    pts, lab = sy.doublet_ball_cloud(1.0, 40.0, R_BALL, 0.04)
    s = silhouette_measures(pts, R_BALL, (1.0, 0.0, 0.0), 300, parse_thresholds(None))
    # seen along the doublet axis: a disc of diameter 2a; no waist, so contact = width, sin2 = 1
    assert _rel(s["length"], 2.0) < TOL and _rel(s["width"], 2.0) < TOL
    assert s["sin2_theta"] == pytest.approx(1.0)
    assert s["fusion_class"] == "complete"


def test_separate_spheroids_have_no_contact():
    pts, lab = sy.doublet_ball_cloud(1.0, 0.0, R_BALL, 0.05)
    pts[lab == 1] += [0.4, 0.0, 0.0]            # centres 2.4 apart: a gap of 0.4
    m = measure_pair(pts, lab, R_BALL)
    assert m["contact"] == 0.0 and m["fusion_class"] == "none"
    assert _rel(m["length"], 4.4) < 1e-3
    s = silhouette_measures(pts, R_BALL, (0.0, 0.0, 1.0), 400, parse_thresholds(None))
    assert s["contact"] == 0.0 and _rel(s["length"], 4.4) < 5e-3


# Mean error of sin^2(theta) over lattice offsets, measured (validation/morphology/neck_resolution.md): at most
# 0.03 at spacing 0.16, 0.05 at 0.24, 0.09 at 0.32 and 0.13 at 0.4 (2.5 spacings per radius: the lattice offset
# alone moves a sin^2 of 0.5 between 0.26 and 0.64).
NECK_TOLERANCE = {0.16: 0.04, 0.24: 0.07, 0.32: 0.1, 0.4: 0.15}


@pytest.mark.parametrize("spacing", sorted(NECK_TOLERANCE))
@pytest.mark.parametrize("rotate", [False, True], ids=["aligned", "rotated"])
def test_sin2_theta_of_particle_filled_doublets_is_unbiased(spacing, rotate):
    """The 3D neck recovers the exact sin^2(theta) of two overlapping balls filled with a lattice of particles."""
    for sin2 in (0.1, 0.25, 0.5, 0.88):
        got = [measure_pair(*sy.filled_doublet(1.0, sin2, spacing, seed=seed, rotate=rotate), 0.5 * spacing)
               ["sin2_theta"] for seed in range(4)]
        assert abs(np.mean(got) - sin2) <= NECK_TOLERANCE[spacing], (sin2, got)


def test_sin2_theta_of_sampled_truncated_doublets():
    """Spheres sampled as a run samples them, pressed flat against each other (faces meeting).

    The union of balls pinches to nothing at the faces, so without the layer window the contact was 0 here.
    With it the V-shaped neck is read high at low fusion (measured, validation/morphology/neck_resolution.md:
    +0.08 to +0.15 at 100 and 400 particles per spheroid for sin^2 0.01-0.36, within 0.05 above 0.75 but for
    one orientation at 400 that reads 0.59 for 0.80).
    """
    from scipy.spatial.transform import Rotation

    for n in (100, 400):
        for sin2 in (0.1, 0.5, 0.88):
            got, exact = [], []
            for k in range(4):
                pts, lab, s, t = sy.sampled_truncated_doublet(n, sin2, Rotation.random(random_state=k).as_matrix())
                got.append(measure_pair(pts, lab, 0.5 * s, spacing=s)["sin2_theta"])
                exact.append(t)
            assert min(got) > 0.05                                   # never the pinched face: contact > 0
            assert -0.1 <= np.mean(got) - np.mean(exact) <= 0.16, (n, sin2, got, exact)


def test_exact_lattice_of_touching_spheroids_has_contact():
    """A jitter-free cubic lattice whose two halves touch face to face, stored as float32 as in a trajectory.

    The balls of radius spacing/2 of the two facing layers only touch, so the union of balls has no area
    between them: the neck is the face (the whole cross-section of the block), not 0.
    """
    g = np.arange(10) * 0.2
    pts = np.stack(np.meshgrid(g, g[:6], g[:6], indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    lab = (pts[:, 0] > 0.9).astype(int)
    m = measure_pair(pts.astype(np.float64), lab, 0.1)
    assert m["contact"] > 0.9 * m["width"]
    assert m["fusion_class"] == "complete"


def test_principal_extents_of_doublet():
    pts, lab = sy.doublet_ball_cloud(1.0, 60.0, R_BALL, 0.04)
    ext, axes = principal_extents(pts, R_BALL)
    assert _rel(ext[0], sy.truth(1.0, 60.0)["length"]) < 1e-3
    assert _rel(ext[1], 2.0) < 5e-3 and _rel(ext[2], 2.0) < 5e-3
    assert abs(abs(axes[0][0]) - 1.0) < 1e-6


@pytest.mark.parametrize("theta", (25.0, 65.0))
def test_particle_volume_and_area(theta):
    # simple cubic lattice a / spacing = 10: measured bias -1 % (volume), +-1.5 % (area); tolerance 2 % / 3 %
    pts, _ = sy.doublet_lattice(1.0, theta, 0.1, seed=2)
    vol, area = particle_volume_area(pts, 0.1)
    t = sy.truth(1.0, theta)
    assert _rel(vol, t["volume"]) < 0.02
    assert _rel(area, t["area"]) < 0.03


def test_mesh_volume_and_area(tmp_path):
    import trimesh
    from skimage.measure import marching_cubes

    h = 0.02
    g = np.arange(-2.2, 2.2 + h, h)
    gy = np.arange(-1.1, 1.1 + h, h)
    X, Y, Z = np.meshgrid(g, gy, gy, indexing="ij")
    cx = np.cos(np.radians(50.0))
    sdf = np.minimum(np.sqrt((X + cx) ** 2 + Y ** 2 + Z ** 2), np.sqrt((X - cx) ** 2 + Y ** 2 + Z ** 2)) - 1.0
    v, f, _, _ = marching_cubes(sdf, 0.0, spacing=(h, h, h))
    path = tmp_path / "m.ply"
    trimesh.Trimesh(v, f).export(path)
    vol, area = mesh_volume_area(path)
    t = sy.truth(1.0, 50.0)
    assert _rel(vol, t["volume"]) < 0.01 and _rel(area, t["area"]) < 0.01
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"ply\ngarbage")
    with pytest.raises(InputError):
        mesh_volume_area(bad)


def test_valley_and_classes():
    k, depth = deepest_valley(np.array([0.0, 2.0, 3.0, 1.0, 2.5, 0.5]))
    assert k == 3 and depth == pytest.approx(1.5)
    assert deepest_valley(np.array([0.0, 1.0, 2.0, 1.0, 0.0]))[1] == 0.0
    assert [fusion_class(x) for x in (0.0, 0.1, 0.5, 0.9)] == ["none", "low", "medium", "complete"]
    assert fusion_class(0.5, (0.1, 0.2, 0.4)) == "complete"
    assert parse_thresholds("0.1, 0.3,0.6") == (0.1, 0.3, 0.6)
    for bad in ("0.5,0.3,0.6", "a,b,c", "0.1,0.2", "0,0.2,0.3"):
        with pytest.raises(InputError, match="^thresholds:"):
            parse_thresholds(bad)


@settings(max_examples=10, deadline=None)
@given(angle=st.floats(0, 2 * np.pi), shift=st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
       theta=st.floats(15, 75))
def test_outline_measures_are_rigid_invariant(angle, shift, theta):
    # two-circle outline (arcs + the two cusps): measures must not depend on rotation or translation
    from spherofuse.analysis.outline import measure_outline

    a, th = 40.0, np.radians(theta)
    phi = np.linspace(0, 2 * np.pi, 600, endpoint=False)
    pts = []
    for sign in (-1, 1):
        c = np.array([sign * a * np.cos(th), 0.0])
        p = c + a * np.column_stack([np.cos(phi), np.sin(phi)])
        other = -c
        pts.append(p[np.hypot(*(p - other).T) >= a])
    left, right = pts
    # order the union boundary: right arc then left arc, by polar angle about the centre
    cusps = np.array([[0.0, a * np.sin(th)], [0.0, -a * np.sin(th)]])
    poly = np.concatenate([left, right, cusps])
    poly = poly[np.argsort(np.arctan2(poly[:, 1], poly[:, 0]))]
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    moved = poly @ R.T + np.array(shift)
    m0, m1 = measure_outline([poly]), measure_outline([moved])
    for k in ("length", "width", "contact"):
        assert getattr(m1, k) == pytest.approx(getattr(m0, k), rel=1e-6, abs=1e-6)
    t = sy.truth(a, theta)
    # vertices 0.4 px apart on arcs of radius 40 px: sagitta 5e-4 px, so 0.1 % is ample
    assert m0.contact == pytest.approx(t["contact"], rel=1e-3)
    assert m0.length == pytest.approx(t["length"], rel=1e-3) and m0.width == pytest.approx(t["width"], rel=1e-3)
