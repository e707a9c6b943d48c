"""The software renderer's kernels: coverage, depth, occlusion, shading, colour tables."""

from __future__ import annotations

import math

import numpy as np

from spherofuse.viz import raster


def buffers(h=64, w=64):
    return np.zeros((h, w, 3), np.float32), np.full((h, w), np.inf, np.float32)


def one(v):
    return np.array([v], dtype=np.float64)


def test_sphere_covers_its_disc_and_has_exact_depth():
    colour, depth = buffers(200, 200)
    r = 40.0
    raster.splat_spheres(
        colour,
        depth,
        one(100.0),
        one(100.0),
        one(5.0),
        one(r),
        one(2.0),
        np.array([[1.0, 0.0, 0.0]]),
        raster.shading(),
    )
    covered = np.isfinite(depth).sum()
    # pixel-centre sampling of a disc of radius 40: area error is O(perimeter) ~ well under 1 %
    assert abs(covered - math.pi * r * r) / (math.pi * r * r) < 0.01
    # the pixel nearest the centre is the sphere's front: depth = centre depth - world radius
    assert abs(depth[100, 100] - (5.0 - 2.0)) < 2.0 * (1 - math.sqrt(1 - 2 * (0.5 / r) ** 2)) + 1e-6
    # a pixel at 0.6 R has depth d - r sqrt(1 - 0.36) (orthographic ray-sphere intersection)
    i, j = 100, int(100 + 0.6 * r)
    q = ((j + 0.5 - 100) / r) ** 2 + ((i + 0.5 - 100) / r) ** 2
    assert abs(depth[i, j] - (5.0 - 2.0 * math.sqrt(1 - q))) < 1e-5
    # red sphere: no green or blue except the white specular highlight
    lit = colour[np.isfinite(depth)]
    assert (lit[:, 0] >= lit[:, 1] - 1e-6).all()


def test_light_from_upper_left_brightens_that_side():
    colour, depth = buffers(200, 200)
    raster.splat_spheres(
        colour,
        depth,
        one(100.0),
        one(100.0),
        one(0.0),
        one(60.0),
        one(1.0),
        np.array([[0.5, 0.5, 0.5]]),
        raster.shading(),
    )
    upper_left = colour[70, 70].sum()
    lower_right = colour[130, 130].sum()
    assert upper_left > 1.5 * lower_right


def test_nearer_sphere_wins_whatever_the_draw_order():
    for order in ((0, 1), (1, 0)):
        colour, depth = buffers(100, 100)
        sx, sy, sz = np.array([40.0, 60.0]), np.array([50.0, 50.0]), np.array([1.0, 3.0])
        rgb = np.array([[1.0, 0, 0], [0, 1.0, 0]])
        o = np.array(order)
        raster.splat_spheres(
            colour,
            depth,
            sx[o],
            sy[o],
            sz[o],
            np.full(2, 20.0),
            np.full(2, 1.0),
            rgb[o],
            raster.shading(specular=0.0),
        )
        # the overlap at x = 50 belongs to the nearer (red) sphere
        assert colour[50, 50, 0] > 0 and colour[50, 50, 1] == 0


def test_triangles_cover_their_area_and_interpolate_depth():
    colour, depth = buffers(100, 100)
    px = np.array([10.0, 90.0, 90.0, 10.0])
    py = np.array([10.0, 10.0, 90.0, 90.0])
    pz = np.array([1.0, 1.0, 3.0, 3.0])
    nrm = np.tile([0.0, 0.0, 1.0], (4, 1))
    vrgb = np.tile([0.2, 0.4, 0.8], (4, 1))
    faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    raster.draw_triangles(colour, depth, px, py, pz, nrm, vrgb, faces, raster.shading(), 1.0)
    # the 80 x 80 square: pixel centres 10.5 .. 89.5 inside, no pixel drawn twice or missed
    assert np.isfinite(depth).sum() == 80 * 80
    # depth is linear in y: 1 at y = 10, 3 at y = 90
    assert abs(depth[49, 50] - (1.0 + 2.0 * (49.5 - 10) / 80)) < 1e-5


def test_sphere_in_front_of_a_triangle_hides_it_and_not_behind():
    for sphere_depth, expect_sphere in ((0.0, True), (5.0, False)):
        colour, depth = buffers(60, 60)
        px, py, pz = np.array([0.0, 60.0, 30.0]), np.array([0.0, 0.0, 60.0]), np.full(3, 2.0)
        raster.draw_triangles(
            colour,
            depth,
            px,
            py,
            pz,
            np.tile([0.0, 0, 1], (3, 1)),
            np.tile([0.0, 0, 1], (3, 1)),
            np.array([[0, 1, 2]], dtype=np.int64),
            raster.shading(specular=0),
            1.0,
        )
        raster.splat_spheres(
            colour,
            depth,
            one(30.0),
            one(30.0),
            one(sphere_depth),
            one(10.0),
            one(1.0),
            np.array([[1.0, 0, 0]]),
            raster.shading(specular=0),
        )
        assert (colour[30, 30, 0] > 0) == expect_sphere


def test_downsample_and_background():
    colour = np.full((8, 8, 3), 0.5, np.float32)
    depth = np.full((8, 8), np.inf, np.float32)
    depth[:4] = 1.0  # top half is geometry, bottom half background
    bg = raster.background(8, (0.0, 0.0, 1.0), (0.0, 0.0, 1.0))
    out = np.zeros((4, 4, 3), np.uint8)
    raster.downsample(colour, depth, bg, 2, out)
    assert (out[:2] == 128).all()
    assert (out[2:, :, 2] == 255).all() and (out[2:, :, :2] == 0).all()


def test_lut_colours_ends_and_nan():
    table = np.array([[0.0, 0, 0], [1.0, 1, 1]])
    c = raster.lut_colours(np.array([-5.0, 0.0, 1.0, 7.0, np.nan]), 0.0, 1.0, table)
    assert (c[0] == 0).all() and (c[1] == 0).all() and (c[2] == 1).all() and (c[3] == 1).all()
    assert np.allclose(c[4], 0.6)
