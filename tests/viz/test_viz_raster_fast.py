"""The renderer's fast paths give the images of the plain kernels: fused outline + box filter (over the
whole frame or the geometry's block), triangles over row spans in any order, the direct PLY reader."""

from __future__ import annotations

import numpy as np
import pytest

from spherofuse.viz import raster


def random_frame(h, w, rng):
    """Colour and depth buffers with geometry (depth steps, some jumps) and background (+inf) regions."""
    colour = rng.random((h, w, 3)).astype(np.float32)
    depth = (rng.random((h, w)) * 3.0).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w]
    depth[(yy - h / 2) ** 2 + (xx - w / 3) ** 2 > (0.35 * min(h, w)) ** 2] = np.inf
    depth[: h // 5] = np.inf
    return colour, depth


@pytest.mark.parametrize("factor", [1, 2, 3])
def test_outline_downsample_equals_outline_then_downsample(factor):
    rng = np.random.default_rng(factor)
    h, w = 12 * factor, 15 * factor
    colour, depth = random_frame(h, w, rng)
    bg = raster.background(h, (0.9, 0.9, 1.0), (0.2, 0.3, 0.4))
    jump, strength = np.float32(0.8), np.float32(0.35)
    plain = colour.copy()
    raster.outline(plain, depth, jump, strength)
    want = np.empty((h // factor, w // factor, 3), np.uint8)
    raster.downsample(plain, depth, bg, factor, want)
    got = raster.background_image(bg, factor, w // factor)
    raster.outline_downsample(colour, depth, bg, factor, got, jump, strength, 0, h // factor, 0, w // factor)
    assert (got == want).all()
    # a block holding all the geometry gives the same image (the rest is the empty frame)
    rows, cols = np.nonzero(np.isfinite(depth))
    part = raster.background_image(bg, factor, w // factor)
    raster.outline_downsample(
        colour, depth, bg, factor, part, jump, strength,
        rows.min() // factor, rows.max() // factor + 1, cols.min() // factor, cols.max() // factor + 1,
    )
    assert (part == want).all()


def sphere_mesh(n=24):
    """A closed UV sphere of radius 30 at (50, 50): vertices in pixels, faces, unit normals."""
    th, ph = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, n, endpoint=False), indexing="ij")
    nrm = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1).reshape(-1, 3)
    faces = []
    for i in range(n - 1):
        for j in range(n):
            a, b, c, d = i * n + j, i * n + (j + 1) % n, (i + 1) * n + j, (i + 1) * n + (j + 1) % n
            faces += [[a, c, b], [b, c, d]]
    return 50 + 30 * nrm, np.array(faces, np.int64), nrm


def reference_depth(px, py, pz, faces, h, w):
    """Z-buffer of triangles by brute force: every pixel centre of each bounding box, in the given order."""
    depth = np.full((h, w), np.inf)
    for a, b, c in faces:
        x0, x1 = max(0, int(np.floor(min(px[[a, b, c]])))), min(w - 1, int(np.ceil(max(px[[a, b, c]]))))
        y0, y1 = max(0, int(np.floor(min(py[[a, b, c]])))), min(h - 1, int(np.ceil(max(py[[a, b, c]]))))
        area = (px[b] - px[a]) * (py[c] - py[a]) - (py[b] - py[a]) * (px[c] - px[a])
        if area == 0 or x0 > x1 or y0 > y1:
            continue
        yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1] + 0.5
        w0 = ((px[b] - xx) * (py[c] - yy) - (py[b] - yy) * (px[c] - xx)) / area
        w1 = ((px[c] - xx) * (py[a] - yy) - (py[c] - yy) * (px[a] - xx)) / area
        w2 = 1 - w0 - w1
        d = w0 * pz[a] + w1 * pz[b] + w2 * pz[c]
        win = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & (d < depth[y0:y1 + 1, x0:x1 + 1])
        depth[y0:y1 + 1, x0:x1 + 1][win] = d[win]
    return depth


def test_triangles_cover_the_brute_force_pixels_in_any_order():
    p, faces, nrm = sphere_mesh()
    # tilt it and squash it: thin, slanted triangles, both orientations on screen
    px, py, pz = p[:, 0] + 0.3 * (p[:, 1] - 50), 50 + 0.6 * (p[:, 1] - 50), -p[:, 2].copy()
    want = reference_depth(px, py, pz, faces, 100, 100)
    vrgb = np.tile([0.3, 0.6, 0.9], (len(p), 1))
    for order in (np.arange(len(faces)), np.random.default_rng(0).permutation(len(faces))):
        colour = np.zeros((100, 100, 3), np.float32)
        depth = np.full((100, 100), np.inf, np.float32)
        raster.draw_triangles(colour, depth, px, py, pz, np.ascontiguousarray(nrm), vrgb,
                              np.ascontiguousarray(faces[order]), raster.shading(), 1.0)
        covered = np.isfinite(want)
        assert covered.sum() > 1500 and (np.isfinite(depth) == covered).all()
        assert np.abs(depth[covered] - want[covered]).max() < 1e-4


def test_direct_ply_reader_matches_trimesh(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    from spherofuse.surface.writers import write_ply
    from spherofuse.viz.scene import load_mesh

    p, faces, _ = sphere_mesh(16)
    path = tmp_path / "construct_00000.ply"
    write_ply(path, type("M", (), {"vertices": p, "faces": faces})(), comment="a test\nof two lines")
    v, f, n = load_mesh(path)
    m = trimesh.load(str(path), force="mesh", process=False)
    assert (v == np.asarray(m.vertices)).all() and (f == np.asarray(m.faces)).all()
    assert np.abs(n - np.asarray(m.vertex_normals)).max() < 1e-12
    # a PLY laid out otherwise (ASCII here) still reads, through trimesh
    ascii_path = tmp_path / "other.ply"
    m.export(str(ascii_path), encoding="ascii")
    v2, f2, n2 = load_mesh(ascii_path)
    assert np.allclose(v2, v, atol=1e-5) and (f2 == f).all() and np.abs(n2 - n).max() < 1e-4
