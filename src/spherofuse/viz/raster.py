"""A small software renderer in Numba: z-buffered shaded sphere impostors and triangles, orthographic.

No display, GPU or OpenGL is needed.  Every kernel works on a float32 colour buffer ``(H, W, 3)`` and a
float32 depth buffer ``(H, W)`` holding the distance from the eye plane (smaller is nearer), so spheres
and triangles hide each other correctly wherever they intersect.

Shading is Blinn–Phong with one directional light in camera space (x right, y up, z toward the eye):
``c = albedo * (ambient + (1 - ambient) * max(n.l, 0)) + specular * max(n.h, 0)^32``.
A sphere impostor of pixel radius R centred at (sx, sy) with centre depth d has, at pixel offset
(dx, dy)/R with q = dx² + dy² < 1, the normal (dx, -dy, sqrt(1 - q)) and depth d - sqrt(1 - q) * r_world:
the exact ray–sphere intersection for an orthographic ray.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Default light: from the upper left, in front (camera space, normalised in :func:`shading`).
LIGHT = (-0.45, 0.6, 0.66)


def shading(
    ambient: float = 0.32, specular: float = 0.22, shininess: float = 32.0, light=LIGHT
) -> np.ndarray:
    """Pack shading parameters: light (3), half vector (3), ambient, specular, shininess (fixed at 32)."""
    lgt = np.asarray(light, dtype=np.float64)
    lgt = lgt / np.linalg.norm(lgt)
    h = lgt + np.array([0.0, 0.0, 1.0])
    h = h / np.linalg.norm(h)
    return np.concatenate([lgt, h, [ambient, specular, shininess]]).astype(np.float64)


def background(height: int, top, bottom) -> np.ndarray:
    """Per-row colours (H, 3) float32 of a vertical gradient from ``top`` to ``bottom`` (RGB in 0..1)."""
    t = np.linspace(0.0, 1.0, height, dtype=np.float64)[:, None]
    rows = (1 - t) * np.asarray(top, np.float64)[None] + t * np.asarray(bottom, np.float64)[None]
    return np.ascontiguousarray(rows, dtype=np.float32)


def clear(colour, depth, bg=None) -> None:
    """Reset the depth buffer to +inf.

    The colour buffer is not touched: pixels whose depth is +inf are background, filled in by
    :func:`downsample` from the per-row colours (this halves the memory traffic per frame).
    """
    depth.fill(np.inf)


@njit(cache=True, nogil=True, inline="always")
def _shade(nx, ny, nz, r, g, b, sh):
    ndl = nx * sh[0] + ny * sh[1] + nz * sh[2]
    if ndl < 0.0:
        ndl = 0.0
    ndh = nx * sh[3] + ny * sh[4] + nz * sh[5]
    s = 0.0
    if ndh > 0.5:  # ndh**32 by repeated squaring (pow is slow); < 1e-9 below 0.5
        p = ndh * ndh
        p *= p
        p *= p
        p *= p
        p *= p
        s = sh[7] * p
    k = sh[6] + (1.0 - sh[6]) * ndl
    return r * k + s, g * k + s, b * k + s


@njit(cache=True, nogil=True)
def splat_spheres(colour, depth, sx, sy, sz, rad_px, rad_world, rgb, sh):
    """Draw spheres: pixel centres (sx, sy), centre depths sz, pixel radii, world radii, colours (n, 3)."""
    h, w = depth.shape
    n = sx.shape[0]
    for k in range(n):
        r = rad_px[k]
        if not (r > 0.0) or not math.isfinite(sx[k]) or not math.isfinite(sy[k]):
            continue
        x0 = max(0, int(math.floor(sx[k] - r)))
        x1 = min(w - 1, int(math.ceil(sx[k] + r)))
        y0 = max(0, int(math.floor(sy[k] - r)))
        y1 = min(h - 1, int(math.ceil(sy[k] + r)))
        inv = 1.0 / r
        cr, cg, cb = rgb[k, 0], rgb[k, 1], rgb[k, 2]
        for i in range(y0, y1 + 1):
            dy = (i + 0.5 - sy[k]) * inv
            q0 = 1.0 - dy * dy
            if q0 <= 0.0:
                continue
            hw = math.sqrt(q0) * r  # half-width of the disc on this row
            j0 = max(x0, int(math.floor(sx[k] - hw)))
            j1 = min(x1, int(math.ceil(sx[k] + hw)))
            for j in range(j0, j1 + 1):
                dx = (j + 0.5 - sx[k]) * inv
                q = dx * dx + dy * dy
                if q >= 1.0:
                    continue
                nz = math.sqrt(1.0 - q)
                d = sz[k] - nz * rad_world[k]
                if d >= depth[i, j]:
                    continue
                depth[i, j] = d
                a, b_, c = _shade(dx, -dy, nz, cr, cg, cb, sh)
                colour[i, j, 0] = a
                colour[i, j, 1] = b_
                colour[i, j, 2] = c


@njit(cache=True, nogil=True)
def draw_triangles(colour, depth, px, py, pz, nrm, vrgb, faces, sh, alpha, cull=0.0):
    """Z-buffered triangles with per-vertex normals (camera space) and colours, Gouraud-free Phong shading.

    ``px, py`` are pixel coordinates, ``pz`` depths of the vertices; ``faces`` (T, 3).  Lighting is two-sided
    (a normal facing away is flipped), so open or inward-oriented meshes still look solid.  With ``alpha`` < 1
    the triangle colour is blended over what is there (single-layer transparency: write a separate buffer).

    Opaque triangles (``alpha`` >= 1) are drawn nearest first, so a hidden pixel fails the depth test before
    it is shaded (the image is the same as in any order, up to which of two exactly equal depths wins); each
    row visits only the span between the triangle's edges, not its whole bounding box.

    Per row the covered samples that pass the depth test are listed, then shaded in a branch-free loop (the
    Blinn–Phong of :func:`_shade`, written with selects so that it vectorises; the same values), then stored.

    ``cull`` != 0 skips the triangles whose signed screen area has that sign: the back faces of closed,
    consistently oriented meshes (:func:`backface_cull_sign`), which the front faces hide everywhere.
    """
    h, w = depth.shape
    nt = faces.shape[0]
    if alpha >= 1.0:
        near = np.empty(nt)
        for t in range(nt):
            near[t] = min(pz[faces[t, 0]], pz[faces[t, 1]], pz[faces[t, 2]])
        order = np.argsort(near)
    else:  # blending depends on the order: keep the caller's
        order = np.arange(nt)
    # per-row scratch of the samples that pass (a row of a triangle spans at most w pixels)
    jx = np.empty(w, np.int64)
    W0 = np.empty(w)
    W1 = np.empty(w)
    W2 = np.empty(w)
    SR = np.empty(w)
    SG = np.empty(w)
    SB = np.empty(w)
    l0, l1, l2, h0, h1, h2, amb, spec = sh[0], sh[1], sh[2], sh[3], sh[4], sh[5], sh[6], sh[7]
    for k in range(nt):
        t = order[k]
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        ax, ay, bx, by, cx, cy = px[a], py[a], px[b], py[b], px[c], py[c]
        area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        if area == 0.0 or not math.isfinite(area) or area * cull > 0.0:
            continue
        x0 = max(0, int(math.floor(min(ax, bx, cx))))
        x1 = min(w - 1, int(math.ceil(max(ax, bx, cx))))
        y0 = max(0, int(math.floor(min(ay, by, cy))))
        y1 = min(h - 1, int(math.ceil(max(ay, by, cy))))
        if x0 > x1 or y0 > y1:
            continue
        inv = 1.0 / area
        # the vertices' attributes as locals: loaded once per triangle, not per pixel (the colour stores
        # would otherwise force reloads)
        za, zb, zc = pz[a], pz[b], pz[c]
        nax, nay, naz = nrm[a, 0], nrm[a, 1], nrm[a, 2]
        nbx, nby, nbz = nrm[b, 0], nrm[b, 1], nrm[b, 2]
        ncx, ncy, ncz = nrm[c, 0], nrm[c, 1], nrm[c, 2]
        ra, ga, ba = vrgb[a, 0], vrgb[a, 1], vrgb[a, 2]
        rb, gb, bb_ = vrgb[b, 0], vrgb[b, 1], vrgb[b, 2]
        rc, gc, bc = vrgb[c, 0], vrgb[c, 1], vrgb[c, 2]
        # along a row, w0 and w1 are linear in x: w = e0 + ex * x (w2 = 1 - w0 - w1 too)
        ex0 = (by - cy) * inv
        ex1 = (cy - ay) * inv
        ex2 = -ex0 - ex1
        # bound on how far the row formula below for a weight can be from the exact test's (both round
        # products of coordinates up to `mag`): the span is widened by it, so no covered pixel is left out
        mag = max(abs(ax), abs(bx), abs(cx), abs(ay), abs(by), abs(cy), x1 + 1.0, y1 + 1.0)
        tol = 1e-12 * mag * mag * abs(inv)
        for i in range(y0, y1 + 1):
            yy = i + 0.5
            e00 = (bx * (cy - yy) - (by - yy) * cx) * inv
            e01 = (cx * (ay - yy) - (cy - yy) * ax) * inv
            e02 = 1.0 - e00 - e01
            # the x interval where all three are >= -tol (the exact test below decides each pixel, as over
            # the whole bounding box); pixel centres j + 0.5 inside it
            lo = x0 - 0.5
            hi = x1 + 0.5
            empty = False
            for e0, ex in ((e00, ex0), (e01, ex1), (e02, ex2)):
                if ex > 0.0:
                    lo = max(lo, -(e0 + tol) / ex)
                elif ex < 0.0:
                    hi = min(hi, -(e0 + tol) / ex)
                elif e0 < -tol:
                    empty = True
            if empty or not (lo <= hi):
                continue
            j0 = max(x0, int(math.ceil(lo - 0.5)))
            j1 = min(x1, int(math.floor(hi - 0.5)))
            drow = depth[i]
            crow = colour[i]
            # three passes over the row: the coverage and depth tests (writing the depths and listing the
            # samples that pass), then their shading without branches (selects, so LLVM vectorises it; the
            # same IEEE operations as _shade, so the same values), then the colour stores
            m = 0
            for j in range(j0, j1 + 1):
                xx = j + 0.5
                w0 = ((bx - xx) * (cy - yy) - (by - yy) * (cx - xx)) * inv
                w1 = ((cx - xx) * (ay - yy) - (cy - yy) * (ax - xx)) * inv
                w2 = 1.0 - w0 - w1
                if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                    continue
                d = w0 * za + w1 * zb + w2 * zc
                if d >= drow[j]:
                    continue
                drow[j] = d
                jx[m] = j
                W0[m] = w0
                W1[m] = w1
                W2[m] = w2
                m += 1
            for q in range(m):
                w0 = W0[q]
                w1 = W1[q]
                w2 = W2[q]
                nx = w0 * nax + w1 * nbx + w2 * ncx
                ny = w0 * nay + w1 * nby + w2 * ncy
                nz = w0 * naz + w1 * nbz + w2 * ncz
                ln = math.sqrt(nx * nx + ny * ny + nz * nz)
                pos = ln > 0.0
                nx = nx / ln if pos else nx
                ny = ny / ln if pos else ny
                nz = nz / ln if pos else nz
                neg = nz < 0.0
                nx = -nx if neg else nx
                ny = -ny if neg else ny
                nz = -nz if neg else nz
                r = w0 * ra + w1 * rb + w2 * rc
                g = w0 * ga + w1 * gb + w2 * gc
                bb = w0 * ba + w1 * bb_ + w2 * bc
                ndl = nx * l0 + ny * l1 + nz * l2
                ndl = 0.0 if ndl < 0.0 else ndl
                ndh = nx * h0 + ny * h1 + nz * h2
                p = ndh * ndh
                p *= p
                p *= p
                p *= p
                p *= p
                s = spec * p if ndh > 0.5 else 0.0
                kk = amb + (1.0 - amb) * ndl
                SR[q] = r * kk + s
                SG[q] = g * kk + s
                SB[q] = bb * kk + s
            for q in range(m):
                j = jx[q]
                sr, sg, sb = SR[q], SG[q], SB[q]
                if alpha >= 1.0:
                    crow[j, 0] = sr
                    crow[j, 1] = sg
                    crow[j, 2] = sb
                else:
                    crow[j, 0] = alpha * sr + (1 - alpha) * crow[j, 0]
                    crow[j, 1] = alpha * sg + (1 - alpha) * crow[j, 1]
                    crow[j, 2] = alpha * sb + (1 - alpha) * crow[j, 2]


def backface_cull_sign(vertices: np.ndarray, faces: np.ndarray) -> int:
    """Orientation of a mesh for back-face culling: +1 outward, -1 inward, 0 (draw both sides) otherwise.

    Nonzero only where every directed edge (a, b) of a face has exactly one twin (b, a) in another face (a
    closed, consistently oriented surface) and every connected component encloses a signed volume of the
    same sign.  Then, in an orthographic view, each ray meets a front face of every component before its back
    faces, so the back faces are hidden however the components overlap (self-intersecting surfaces aside).
    splashsurf's meshes are closed and outward; open or mixed meshes keep two-sided drawing.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    v = np.asarray(vertices, dtype=np.float64)
    nv = len(v)
    if len(f) == 0 or nv == 0:
        return 0
    a, b = f.ravel(), f[:, [1, 2, 0]].ravel()
    key = np.sort(a * nv + b)
    if (key[1:] == key[:-1]).any() or not (np.sort(b * nv + a) == key).all():
        return 0  # an edge used twice the same way, or one without its reversed twin: open or inconsistent
    _, label = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(nv, nv)), directed=False)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol = np.bincount(label[f[:, 0]], weights=np.einsum("ij,ij->i", p0, np.cross(p1, p2)))
    vol = vol[np.unique(label[f[:, 0]])]  # components with faces (a lone vertex has none)
    if (vol > 0).all():
        return 1
    if (vol < 0).all():
        return -1
    return 0


@njit(cache=True, nogil=True)
def composite_front(colour, depth, top_colour, top_depth, alpha, bg):
    """Blend a second layer (e.g. a translucent surface) over ``colour`` where it lies in front.

    Where the first layer is background (depth +inf) the blend is over the row's background colour ``bg`` and
    the pixel takes the second layer's depth.
    """
    h, w = depth.shape
    for i in range(h):
        for j in range(w):
            if top_depth[i, j] < depth[i, j]:
                if depth[i, j] == np.inf:
                    for c in range(3):
                        colour[i, j, c] = alpha * top_colour[i, j, c] + (1 - alpha) * bg[i, c]
                    depth[i, j] = top_depth[i, j]
                else:
                    for c in range(3):
                        colour[i, j, c] = alpha * top_colour[i, j, c] + (1 - alpha) * colour[i, j, c]


@njit(cache=True, nogil=True)
def outline(colour, depth, jump, strength):
    """Darken pixels where the depth jumps by more than ``jump`` to a neighbour (silhouettes, creases)."""
    h, w = depth.shape
    for i in range(h):
        for j in range(w):
            d = depth[i, j]
            m = 0.0
            for di, dj in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                ii = i + di
                jj = j + dj
                if ii < 0 or jj < 0 or ii >= h or jj >= w:
                    continue
                e = depth[ii, jj]
                if math.isinf(d) and math.isinf(e):
                    continue
                if math.isinf(d) or math.isinf(e):
                    # background next to geometry: only the geometry pixel gets the line
                    if math.isinf(e):
                        m = max(m, 1.0)
                    continue
                if e - d > jump:
                    m = max(m, 1.0)
            if m > 0.0:
                k = 1.0 - strength
                colour[i, j, 0] *= k
                colour[i, j, 1] *= k
                colour[i, j, 2] *= k


@njit(cache=True, nogil=True)
def downsample(colour, depth, bg, factor, out):
    """Box-filter ``colour`` (H*f, W*f, 3) into ``out`` (H, W, 3) uint8, clamped to [0, 1].

    Samples whose depth is +inf (no geometry) take the background colour of their row, ``bg`` (H*f, 3).
    """
    downsample_region(colour, depth, bg, factor, out, 0, out.shape[0], 0, out.shape[1])


@njit(cache=True, nogil=True, inline="always")
def _store_row(acc, inv, out, i, j0, j1):
    """Output row ``i``, columns ``j0:j1``: the accumulated RGB sums ``acc`` times ``inv``, clamped to 0..255 and
    rounded to uint8 (the last step of :func:`downsample_region` and :func:`outline_downsample`)."""
    for j in range(j0, j1):
        for c in range(3):
            v = acc[3 * j + c] * inv
            if v < 0.0:
                v = 0.0
            elif v > 255.0:
                v = 255.0
            out[i, j, c] = np.uint8(v + 0.5)


@njit(cache=True, nogil=True)
def downsample_region(colour, depth, bg, factor, out, i0, i1, j0, j1):
    """:func:`downsample` of output rows ``i0:i1`` and columns ``j0:j1`` only (the rest of ``out`` is kept).

    Each output pixel depends on its own ``factor`` x ``factor`` block alone, so filling the rest of ``out``
    from a downsampled empty frame (:func:`background_image`) gives the same image as the whole buffer.
    """
    h, w = out.shape[0], out.shape[1]
    i0, i1, j0, j1 = max(i0, 0), min(i1, h), max(j0, 0), min(j1, w)
    inv = 255.0 / (factor * factor)
    acc = np.empty(w * 3, np.float32)
    for i in range(i0, i1):
        acc[:] = 0.0
        for a in range(factor):
            ii = i * factor + a
            row = colour[ii]
            drow = depth[ii]
            b0, b1, b2 = bg[ii, 0], bg[ii, 1], bg[ii, 2]
            for j in range(j0, j1):
                for b in range(factor):
                    jj = j * factor + b
                    if drow[jj] == np.inf:
                        acc[3 * j] += b0
                        acc[3 * j + 1] += b1
                        acc[3 * j + 2] += b2
                    else:
                        acc[3 * j] += row[jj, 0]
                        acc[3 * j + 1] += row[jj, 1]
                        acc[3 * j + 2] += row[jj, 2]
        _store_row(acc, inv, out, i, j0, j1)


@njit(cache=True, nogil=True)
def outline_downsample(colour, depth, bg, factor, out, jump, strength, i0, i1, j0, j1):
    """:func:`outline` then :func:`downsample_region` in one pass, without writing the darkened samples back.

    The same image as the two in turn (the darkened colour is rounded to float32 as :func:`outline` stores
    it) for output rows ``i0:i1`` and columns ``j0:j1``; the rest of ``out`` is kept.  ``jump`` >= 0.
    """
    h, w = out.shape[0], out.shape[1]
    hs, ws = depth.shape
    i0, i1, j0, j1 = max(i0, 0), min(i1, h), max(j0, 0), min(j1, w)
    inv = 255.0 / (factor * factor)
    k = 1.0 - strength
    acc = np.empty(w * 3, np.float32)
    for i in range(i0, i1):
        acc[:] = 0.0
        for a in range(factor):
            ii = i * factor + a
            row = colour[ii]
            drow = depth[ii]
            # the rows above and below (clamped: a missing neighbour is then the sample itself, which never
            # marks an edge), so the interior samples need no bounds checks
            up = depth[max(ii - 1, 0)]
            dn = depth[min(ii + 1, hs - 1)]
            b0, b1, b2 = bg[ii, 0], bg[ii, 1], bg[ii, 2]
            for j in range(j0, j1):
                for b in range(factor):
                    jj = j * factor + b
                    d = drow[jj]
                    if d == np.inf:
                        acc[3 * j] += b0
                        acc[3 * j + 1] += b1
                        acc[3 * j + 2] += b2
                        continue
                    # outline: a neighbour that is background or farther by more than `jump`
                    e0 = drow[jj + 1] if jj + 1 < ws else d
                    e1 = drow[jj - 1] if jj > 0 else d
                    e2 = up[jj]
                    e3 = dn[jj]
                    edge = not math.isinf(d) and (
                        math.isinf(e0) or e0 - d > jump or math.isinf(e1) or e1 - d > jump
                        or math.isinf(e2) or e2 - d > jump or math.isinf(e3) or e3 - d > jump
                    )
                    if edge:
                        acc[3 * j] += np.float32(row[jj, 0] * k)
                        acc[3 * j + 1] += np.float32(row[jj, 1] * k)
                        acc[3 * j + 2] += np.float32(row[jj, 2] * k)
                    else:
                        acc[3 * j] += row[jj, 0]
                        acc[3 * j + 1] += row[jj, 1]
                        acc[3 * j + 2] += row[jj, 2]
        _store_row(acc, inv, out, i, j0, j1)


def background_image(bg, factor, width) -> np.ndarray:
    """The downsampled image of an empty frame: (H, W, 3) uint8 of the per-row colours ``bg`` (H*f, 3)."""
    hf = bg.shape[0]
    colour = np.zeros((hf, width * factor, 3), np.float32)
    depth = np.full((hf, width * factor), np.inf, np.float32)
    out = np.empty((hf // factor, width, 3), np.uint8)
    downsample(colour, depth, bg, factor, out)
    return out


@njit(cache=True, nogil=True)
def lut_colours(values, lo, hi, table):
    """Map values to colours with a (K, 3) table over [lo, hi]; NaN becomes grey."""
    n = values.shape[0]
    k = table.shape[0]
    out = np.empty((n, 3))
    span = hi - lo
    for i in range(n):
        v = values[i]
        if not math.isfinite(v):
            out[i, 0] = 0.6
            out[i, 1] = 0.6
            out[i, 2] = 0.6
            continue
        t = (v - lo) / span if span > 0 else 0.5
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
        idx = int(t * (k - 1) + 0.5)
        out[i, 0] = table[idx, 0]
        out[i, 1] = table[idx, 1]
        out[i, 2] = table[idx, 2]
    return out
