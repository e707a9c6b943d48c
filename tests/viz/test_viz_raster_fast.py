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


def closed_sphere(n=400, centre=(50.0, 50.0, 0.0), radius=30.0):
    """A closed, outward-oriented triangulated sphere (convex hull of a Fibonacci lattice): vertices, faces."""
    from scipy.spatial import ConvexHull

    k = np.arange(n) + 0.5
    z, ph = 1 - 2 * k / n, np.pi * (1 + 5**0.5) * k
    u = np.stack([np.sqrt(1 - z * z) * np.cos(ph), np.sqrt(1 - z * z) * np.sin(ph), z], axis=-1)
    faces = ConvexHull(u).simplices.copy()
    p = u[faces]
    inward = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p.sum(axis=1)) < 0
    faces[inward] = faces[inward][:, ::-1]  # each face counter-clockwise seen from outside
    return np.asarray(centre) + radius * u, np.ascontiguousarray(faces, dtype=np.int64), u


def test_cull_sign_only_for_closed_consistently_oriented_meshes():
    v, f, _ = closed_sphere()
    assert raster.backface_cull_sign(v, f) == 1
    assert raster.backface_cull_sign(v, f[:, ::-1]) == -1  # inward
    assert raster.backface_cull_sign(v, f[1:]) == 0  # a hole: open
    flipped = f.copy()
    flipped[0] = flipped[0, ::-1]
    assert raster.backface_cull_sign(v, flipped) == 0  # one face against its neighbours
    # two spheres, overlapping: outward both -> 1; one outward and one inward -> 0 (not decided by the total)
    v2, f2, _ = closed_sphere(centre=(60.0, 50.0, 5.0), radius=10.0)
    both = np.concatenate([f, f2 + len(v)])
    assert raster.backface_cull_sign(np.concatenate([v, v2]), both) == 1
    assert raster.backface_cull_sign(np.concatenate([v, v2]), np.concatenate([f, f2[:, ::-1] + len(v)])) == 0
    assert raster.backface_cull_sign(v[:0], f[:0]) == 0


def test_culled_back_faces_give_the_same_picture():
    """Two overlapping closed spheres, outward: culling the back faces (screen y down, so back faces have
    positive area) leaves depth and colour as drawn two-sided, bit for bit."""
    v1, f1, n1 = closed_sphere()
    v2, f2, n2 = closed_sphere(centre=(62.0, 45.0, 8.0), radius=18.0)
    v, n = np.concatenate([v1, v2]), np.ascontiguousarray(np.concatenate([n1, n2]))
    f = np.ascontiguousarray(np.concatenate([f1, f2 + len(v1)]))
    # the eye on +z (depth -z), y up: screen y = 100 - y flips the winding; normals stay in camera space
    px, py, pz = v[:, 0].copy(), 100.0 - v[:, 1], -v[:, 2].copy()
    nrm = n
    vrgb = np.tile([0.3, 0.6, 0.9], (len(v), 1))
    out = []
    for cull in (0.0, 1.0, -1.0):
        colour = np.zeros((100, 100, 3), np.float32)
        depth = np.full((100, 100), np.inf, np.float32)
        raster.draw_triangles(colour, depth, px, py, pz, nrm, vrgb, f, raster.shading(), 1.0, cull)
        out.append((colour, depth))
    assert np.isfinite(out[0][1]).sum() > 2500
    assert (out[1][0] == out[0][0]).all() and (out[1][1] == out[0][1]).all()
    # culling the other side draws the far faces: a different picture (the test can fail)
    assert not (out[2][1] == out[0][1]).all()
