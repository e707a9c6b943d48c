"""Narrow-band level sets on a uniform grid: the numerical core of the ``advect`` surface method.

The paper (§2.4, figure 3) reconstructs the surfaces with OpenVDB: each spheroid starts as the narrow-band
signed distance field of its exact sphere, the particle displacements between consecutive frames are turned
into a global velocity field by kernel interpolation, the level sets are advected by that field, and every
frame's surface is extracted as an isosurface.  OpenVDB has no usable Python wheel, so this module implements
the same pipeline with NumPy and Numba:

* storage: one dense float64 array per spheroid over a grid that covers the whole run, but all work is done on
  a per-spheroid sub-box and only on the nodes of the narrow band ``|phi| < band * h`` (the *sparse* part of
  OpenVDB is what keeps its memory small; here :func:`estimate_memory` tells the caller what a grid costs);
* velocity: a moving-least-squares (linear, Wendland C2 weights) interpolation of the particle displacements
  ``x_j(n+1) - x_j(n)`` onto an auxiliary coarse grid (spacing about half the particle spacing), evaluated
  anywhere by trilinear interpolation.  Both steps reproduce affine displacement fields exactly, so rigid
  motions are carried without velocity error;
* advection: semi-Lagrangian.  The departure point ``y`` of a node ``x`` solves ``y + d(y) = x`` (fixed-point
  iterations, exact for the frame-to-frame map rather than a first-order velocity step), and
  ``phi_new(x) = phi_old(y)`` by tricubic Lagrange interpolation (fourth order, so the error accumulated over
  many frames is proportional to the distance travelled times ``h**3``), clamped to the range of the eight
  surrounding nodes to stay monotone;
* re-initialisation: the nodes next to the interface get the distance to the plane through the axis
  intercepts of the zero crossing (which leaves the crossings, hence the marching-cubes surface, in place),
  then fast sweeping (Zhao 2005, Godunov upwind, eight orderings) solves ``|grad phi| = 1`` on the rest of the
  sub-box up to the stored band.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..neighbors import bin_into_cells

#: guard layers (voxels) stored beyond the active band: the tricubic stencil of a node next to the interface
#: reads nodes up to about 3.5 voxels away; with two guard layers stray sign flips appeared in long fusion
#: runs (measured on the default doublet), three keep every mesh closed
GUARD = 3

# ----------------------------------------------------------------------------------------------------------
# Particle displacements -> coarse displacement grid (moving least squares, linear basis)
# ----------------------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _wendland(q):
    """Wendland C2 weight of the normalised distance ``q = r / H`` (zero for q >= 1)."""
    if q >= 1.0:
        return 0.0
    a = 1.0 - q
    a2 = a * a
    return a2 * a2 * (4.0 * q + 1.0)


@njit(cache=True, nogil=True)
def _jacobi3(a00, a01, a02, a11, a12, a22, evals, evecs):
    """Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations (evals, evecs columns)."""
    A = np.empty((3, 3))
    A[0, 0], A[0, 1], A[0, 2] = a00, a01, a02
    A[1, 0], A[1, 1], A[1, 2] = a01, a11, a12
    A[2, 0], A[2, 1], A[2, 2] = a02, a12, a22
    for r in range(3):
        for c in range(3):
            evecs[r, c] = 1.0 if r == c else 0.0
    scale = abs(a00) + abs(a11) + abs(a22) + 1e-300
    for _sweep in range(12):
        off = abs(A[0, 1]) + abs(A[0, 2]) + abs(A[1, 2])
        if off <= 1e-14 * scale:
            break
        for p in range(2):
            for q in range(p + 1, 3):
                if abs(A[p, q]) <= 1e-300:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * A[p, q])
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(3):
                    akp = A[k, p]
                    akq = A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(3):
                    apk = A[p, k]
                    aqk = A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(3):
                    vkp = evecs[k, p]
                    vkq = evecs[k, q]
                    evecs[k, p] = c * vkp - s * vkq
                    evecs[k, q] = s * vkp + c * vkq
    for r in range(3):
        evals[r] = A[r, r]


@njit(cache=True, nogil=True)
def mls_displacement_grid(x, d, origin, hv, shape, support, D, node_box, need):
    """Interpolate particle displacements onto a coarse grid by linear moving least squares.

    Parameters
    ----------
    x : (N, 3) particle positions at frame n
    d : (N, 3) particle displacements x(n+1) - x(n)
    origin : (3,) position of grid node (0, 0, 0)
    hv : grid spacing
    shape : (3,) int grid shape
    support : kernel support radius H (Wendland C2 weights w(|x_j - x| / H))
    D : (nx, ny, nz, 3) output, written inside ``node_box`` [i0, i1, j0, j1, k0, k1)
    need : (nx, ny, nz) bool: nodes to evaluate (others in the box get zero)

    Notes
    -----
    The weighted least-squares fit ``d(x_j) ~ d_mean + B (x_j - x_mean)`` over the neighbours of each node
    reproduces affine fields (rigid motions, uniform strains) exactly.  ``B`` uses only the directions in
    which the neighbours spread (covariance eigenvalue above ``(0.01 H)**2``), so one-sided or nearly coplanar
    neighbourhoods at the edge of the particle cloud extrapolate constantly along the unsampled directions
    instead of blowing up, and the value is limited to two neighbour ranges beyond the neighbours' values.
    Fewer than four neighbours give the Shepard average; nodes with no particle within ``support`` get zero.
    """
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a] = x[:, a].min() - support
        hi[a] = x[:, a].max() + support
    cdims = np.empty(3, np.int64)
    for a in range(3):
        cdims[a] = max(1, int((hi[a] - lo[a]) / support) + 1)
    # the engine's cell list (one neighbour grid for the package): cell c holds order[start[c]:start[c+1]]
    _cxyz, _cid, start, order = bin_into_cells(x, lo, support, cdims)
    tau = 1e-4 * support * support
    b = node_box
    for i in prange(b[0], b[1]):
        evals = np.empty(3)
        evecs = np.empty((3, 3))
        px = origin[0] + i * hv
        for j in range(b[2], b[3]):
            py = origin[1] + j * hv
            for k in range(b[4], b[5]):
                pz = origin[2] + k * hv
                D[i, j, k, 0] = 0.0
                D[i, j, k, 1] = 0.0
                D[i, j, k, 2] = 0.0
                if not need[i, j, k]:
                    continue
                if px < lo[0] or px > hi[0] or py < lo[1] or py > hi[1] or pz < lo[2] or pz > hi[2]:
                    continue
                ci = int((px - lo[0]) / support)
                cj = int((py - lo[1]) / support)
                ck = int((pz - lo[2]) / support)
                # raw weighted moments, positions relative to the node
                w0 = 0.0
                m0 = m1 = m2 = 0.0
                q00 = q01 = q02 = q11 = q12 = q22 = 0.0
                e0 = e1 = e2 = 0.0
                c00 = c01 = c02 = c10 = c11 = c12 = c20 = c21 = c22 = 0.0
                mn0 = mn1 = mn2 = np.inf
                mx0 = mx1 = mx2 = -np.inf
                n_nb = 0
                for ii in range(max(ci - 1, 0), min(ci + 2, cdims[0])):
                    for jj in range(max(cj - 1, 0), min(cj + 2, cdims[1])):
                        for kk in range(max(ck - 1, 0), min(ck + 2, cdims[2])):
                            c = (ii * cdims[1] + jj) * cdims[2] + kk
                            for q in range(start[c], start[c + 1]):
                                p = order[q]
                                rx = x[p, 0] - px
                                ry = x[p, 1] - py
                                rz = x[p, 2] - pz
                                w = _wendland(np.sqrt(rx * rx + ry * ry + rz * rz) / support)
                                if w <= 0.0:
                                    continue
                                n_nb += 1
                                d0, d1, d2 = d[p, 0], d[p, 1], d[p, 2]
                                w0 += w
                                m0 += w * rx
                                m1 += w * ry
                                m2 += w * rz
                                q00 += w * rx * rx
                                q01 += w * rx * ry
                                q02 += w * rx * rz
                                q11 += w * ry * ry
                                q12 += w * ry * rz
                                q22 += w * rz * rz
                                e0 += w * d0
                                e1 += w * d1
                                e2 += w * d2
                                c00 += w * rx * d0
                                c01 += w * rx * d1
                                c02 += w * rx * d2
                                c10 += w * ry * d0
                                c11 += w * ry * d1
                                c12 += w * ry * d2
                                c20 += w * rz * d0
                                c21 += w * rz * d1
                                c22 += w * rz * d2
                                mn0 = min(mn0, d0)
                                mn1 = min(mn1, d1)
                                mn2 = min(mn2, d2)
                                mx0 = max(mx0, d0)
                                mx1 = max(mx1, d1)
                                mx2 = max(mx2, d2)
                if w0 <= 0.0:
                    continue
                xm0, xm1, xm2 = m0 / w0, m1 / w0, m2 / w0
                dm0, dm1, dm2 = e0 / w0, e1 / w0, e2 / w0
                if n_nb < 4:
                    D[i, j, k, 0] = dm0
                    D[i, j, k, 1] = dm1
                    D[i, j, k, 2] = dm2
                    continue
                # centred covariances
                _jacobi3(q00 / w0 - xm0 * xm0, q01 / w0 - xm0 * xm1, q02 / w0 - xm0 * xm2,
                         q11 / w0 - xm1 * xm1, q12 / w0 - xm1 * xm2, q22 / w0 - xm2 * xm2, evals, evecs)
                b00, b01, b02 = c00 / w0 - xm0 * dm0, c01 / w0 - xm0 * dm1, c02 / w0 - xm0 * dm2
                b10, b11, b12 = c10 / w0 - xm1 * dm0, c11 / w0 - xm1 * dm1, c12 / w0 - xm1 * dm2
                b20, b21, b22 = c20 / w0 - xm2 * dm0, c21 / w0 - xm2 * dm1, c22 / w0 - xm2 * dm2
                o0, o1, o2 = -xm0, -xm1, -xm2          # node minus weighted centroid
                v0, v1, v2 = dm0, dm1, dm2
                for e in range(3):
                    if evals[e] <= tau:
                        continue
                    u0, u1, u2 = evecs[0, e], evecs[1, e], evecs[2, e]
                    po = (o0 * u0 + o1 * u1 + o2 * u2) / evals[e]
                    v0 += po * (u0 * b00 + u1 * b10 + u2 * b20)
                    v1 += po * (u0 * b01 + u1 * b11 + u2 * b21)
                    v2 += po * (u0 * b02 + u1 * b12 + u2 * b22)
                s0, s1, s2 = mx0 - mn0, mx1 - mn1, mx2 - mn2
                D[i, j, k, 0] = min(max(v0, mn0 - 2.0 * s0), mx0 + 2.0 * s0)
                D[i, j, k, 1] = min(max(v1, mn1 - 2.0 * s1), mx1 + 2.0 * s1)
                D[i, j, k, 2] = min(max(v2, mn2 - 2.0 * s2), mx2 + 2.0 * s2)


@njit(cache=True, nogil=True)
def coarse_need(phi, box, stored, h, vorigin_offset, hv, need, node_box):
    """Mark the coarse nodes that the departure points of the advected fine nodes can reach.

    A fine node with ``|phi| < stored`` (or next to one) departs from within one voxel, so the coarse cells
    holding points within ``2 h`` of it are marked (their corner nodes).  ``vorigin_offset`` is the fine grid
    origin minus the coarse grid origin (zero when they coincide).
    """
    nvx, nvy, nvz = need.shape
    for i in range(node_box[0], node_box[1]):
        for j in range(node_box[2], node_box[3]):
            for k in range(node_box[4], node_box[5]):
                need[i, j, k] = False
    for i in range(box[0], box[1]):
        ci0 = max(int(np.floor((vorigin_offset[0] + (i - 2) * h) / hv)), 0)
        ci1 = min(int(np.floor((vorigin_offset[0] + (i + 2) * h) / hv)) + 1, nvx - 1)
        for j in range(box[2], box[3]):
            cj0 = max(int(np.floor((vorigin_offset[1] + (j - 2) * h) / hv)), 0)
            cj1 = min(int(np.floor((vorigin_offset[1] + (j + 2) * h) / hv)) + 1, nvy - 1)
            for k in range(box[4], box[5]):
                if abs(phi[i, j, k]) >= stored:
                    continue
                ck0 = max(int(np.floor((vorigin_offset[2] + (k - 2) * h) / hv)), 0)
                ck1 = min(int(np.floor((vorigin_offset[2] + (k + 2) * h) / hv)) + 1, nvz - 1)
                for a in range(ci0, ci1 + 1):
                    for b in range(cj0, cj1 + 1):
                        for c in range(ck0, ck1 + 1):
                            need[a, b, c] = True


@njit(cache=True, nogil=True)
def row_ranges(phi, box, stored, margin):
    """Per (i, j) row of ``box``, the k range [lo, hi) within ``margin`` nodes of ``|phi| < stored``.

    Rows with nothing get an empty range.  Used to skip the clamped bulk of the bounding box.
    """
    ni, nj = box[1] - box[0], box[3] - box[2]
    lo = np.full((ni, nj), np.int64(1) << 40)
    hi = np.full((ni, nj), np.int64(-1))
    for i in range(box[0], box[1]):
        for j in range(box[2], box[3]):
            for k in range(box[4], box[5]):
                if abs(phi[i, j, k]) < stored:
                    if k < lo[i - box[0], j - box[2]]:
                        lo[i - box[0], j - box[2]] = k
                    hi[i - box[0], j - box[2]] = k
    # dilate across rows (separable min / max filters) and along k
    lo2 = lo.copy()
    hi2 = hi.copy()
    for i in range(ni):
        for j in range(nj):
            for a in range(max(i - margin, 0), min(i + margin + 1, ni)):
                if lo[a, j] < lo2[i, j]:
                    lo2[i, j] = lo[a, j]
                if hi[a, j] > hi2[i, j]:
                    hi2[i, j] = hi[a, j]
    lo3 = lo2.copy()
    hi3 = hi2.copy()
    for i in range(ni):
        for j in range(nj):
            for b in range(max(j - margin, 0), min(j + margin + 1, nj)):
                if lo2[i, b] < lo3[i, j]:
                    lo3[i, j] = lo2[i, b]
                if hi2[i, b] > hi3[i, j]:
                    hi3[i, j] = hi2[i, b]
    out = np.zeros((ni, nj, 2), np.int64)
    for i in range(ni):
        for j in range(nj):
            if hi3[i, j] >= 0:
                out[i, j, 0] = max(lo3[i, j] - margin, box[4])
                out[i, j, 1] = min(hi3[i, j] + margin + 1, box[5])
    return out


@njit(cache=True, nogil=True)
def _trilinear_vec(D, origin, hv, px, py, pz, out):
    """Trilinear interpolation of the vector grid ``D`` at a point (clamped to the grid)."""
    nx, ny, nz = D.shape[0], D.shape[1], D.shape[2]
    fx = (px - origin[0]) / hv
    fy = (py - origin[1]) / hv
    fz = (pz - origin[2]) / hv
    i = min(max(int(np.floor(fx)), 0), nx - 2)
    j = min(max(int(np.floor(fy)), 0), ny - 2)
    k = min(max(int(np.floor(fz)), 0), nz - 2)
    tx = min(max(fx - i, 0.0), 1.0)
    ty = min(max(fy - j, 0.0), 1.0)
    tz = min(max(fz - k, 0.0), 1.0)
    for c in range(3):
        c00 = D[i, j, k, c] * (1 - tx) + D[i + 1, j, k, c] * tx
        c10 = D[i, j + 1, k, c] * (1 - tx) + D[i + 1, j + 1, k, c] * tx
        c01 = D[i, j, k + 1, c] * (1 - tx) + D[i + 1, j, k + 1, c] * tx
        c11 = D[i, j + 1, k + 1, c] * (1 - tx) + D[i + 1, j + 1, k + 1, c] * tx
        c0 = c00 * (1 - ty) + c10 * ty
        c1 = c01 * (1 - ty) + c11 * ty
        out[c] = c0 * (1 - tz) + c1 * tz


# ----------------------------------------------------------------------------------------------------------
# Semi-Lagrangian advection
# ----------------------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _lagrange_weights(t):
    """Cubic Lagrange weights of the nodes -1, 0, 1, 2 at fractional position t in [0, 1]."""
    return (-t * (t - 1.0) * (t - 2.0) / 6.0, (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0,
            -(t + 1.0) * t * (t - 2.0) / 2.0, (t + 1.0) * t * (t - 1.0) / 6.0)


@njit(cache=True, inline="always")
def _cell(f, n):
    """Lower node index of the cell holding fractional index f (clamped to the grid) and the offset in it."""
    i = min(max(int(np.floor(f)), 0), n - 2)
    return i, min(max(f - i, 0.0), 1.0)


@njit(cache=True, nogil=True)
def _tricubic(phi, fx, fy, fz):
    """Tricubic Lagrange interpolation of ``phi`` at fractional index (fx, fy, fz), clamped to the cell range.

    Where the eight nodes of the cell all hold the same clamped value the result is that value (no stencil).
    """
    nx, ny, nz = phi.shape
    i, tx = _cell(fx, nx)
    j, ty = _cell(fy, ny)
    k, tz = _cell(fz, nz)
    vmin = phi[i, j, k]
    vmax = vmin
    for a in range(2):
        for b in range(2):
            for c in range(2):
                v = phi[i + a, j + b, k + c]
                vmin = min(vmin, v)
                vmax = max(vmax, v)
    if vmin == vmax:
        return vmin
    wx = _lagrange_weights(tx)
    wy = _lagrange_weights(ty)
    wz = _lagrange_weights(tz)
    val = 0.0
    if i >= 1 and j >= 1 and k >= 1 and i + 2 < nx and j + 2 < ny and k + 2 < nz:
        for a in range(4):
            for b in range(4):
                wab = wx[a] * wy[b]
                row = 0.0
                for c in range(4):
                    row += wz[c] * phi[i - 1 + a, j - 1 + b, k - 1 + c]
                val += wab * row
    else:
        for a in range(4):
            ia = min(max(i - 1 + a, 0), nx - 1)
            for b in range(4):
                jb = min(max(j - 1 + b, 0), ny - 1)
                wab = wx[a] * wy[b]
                for c in range(4):
                    kc = min(max(k - 1 + c, 0), nz - 1)
                    val += wab * wz[c] * phi[ia, jb, kc]
    return min(max(val, vmin), vmax)


@njit(cache=True, nogil=True)
def advect(phi, out, origin, h, box, D, vorigin, hv, stored, iterations, skip, rows):
    """One semi-Lagrangian step of the level set ``phi`` through the frame map ``y -> y + d(y)``.

    Parameters
    ----------
    phi : (nx, ny, nz) level set at frame n (read)
    out : (nx, ny, nz) level set at frame n+1 (written inside ``box`` only)
    origin, h : grid origin and spacing
    box : (6,) int sub-box [i0, i1, j0, j1, k0, k1) to update
    D, vorigin, hv : coarse displacement grid (see :func:`mls_displacement_grid`)
    stored : values are clamped to ``+-stored`` (the stored narrow band)
    iterations : fixed-point iterations for the departure point (error ~ |grad d| ** iterations)
    skip : True when the largest displacement is below one voxel (allows skipping clamped regions)
    rows : (ni, nj, 2) k range per row of the box to update (see :func:`row_ranges`); nodes outside it keep
        their clamped value
    """
    nx, ny, nz = phi.shape
    for i in prange(box[0], box[1]):
        dv = np.empty(3)
        for j in range(box[2], box[3]):
            k_lo = rows[i - box[0], j - box[2], 0]
            k_hi = rows[i - box[0], j - box[2], 1]
            for k in range(box[4], box[5]):
                if k < k_lo or k >= k_hi:
                    out[i, j, k] = phi[i, j, k]
                    continue
                p = phi[i, j, k]
                if skip and abs(p) >= stored:
                    # a clamped node whose 3x3x3 neighbourhood is clamped alike stays clamped: the departure
                    # point lies within one voxel (max displacement < h)
                    same = True
                    for a in range(max(i - 1, 0), min(i + 2, nx)):
                        for b in range(max(j - 1, 0), min(j + 2, ny)):
                            for c in range(max(k - 1, 0), min(k + 2, nz)):
                                if phi[a, b, c] != p:
                                    same = False
                                    break
                            if not same:
                                break
                        if not same:
                            break
                    if same:
                        out[i, j, k] = p
                        continue
                xx = origin[0] + i * h
                xy = origin[1] + j * h
                xz = origin[2] + k * h
                yx, yy, yz = xx, xy, xz
                for _ in range(iterations):
                    _trilinear_vec(D, vorigin, hv, yx, yy, yz, dv)
                    yx = xx - dv[0]
                    yy = xy - dv[1]
                    yz = xz - dv[2]
                v = _tricubic(phi, (yx - origin[0]) / h, (yy - origin[1]) / h, (yz - origin[2]) / h)
                out[i, j, k] = min(max(v, -stored), stored)


# ----------------------------------------------------------------------------------------------------------
# Re-initialisation to a signed distance (closest-point projection + fast sweeping)
# ----------------------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _lagrange_derivs(t):
    """Derivatives with respect to t of the cubic Lagrange weights of :func:`_lagrange_weights`."""
    return (-(3.0 * t * t - 6.0 * t + 2.0) / 6.0, (3.0 * t * t - 4.0 * t - 1.0) / 2.0,
            -(3.0 * t * t - 2.0 * t - 2.0) / 2.0, (3.0 * t * t - 1.0) / 6.0)


@njit(cache=True, nogil=True)
def _tricubic_grad(phi, fx, fy, fz):
    """Tricubic Lagrange value at fractional index (fx, fy, fz) and its gradient (per index unit)."""
    nx, ny, nz = phi.shape
    i, tx = _cell(fx, nx)
    j, ty = _cell(fy, ny)
    k, tz = _cell(fz, nz)
    wx = _lagrange_weights(tx)
    wy = _lagrange_weights(ty)
    wz = _lagrange_weights(tz)
    dx = _lagrange_derivs(tx)
    dy = _lagrange_derivs(ty)
    dz = _lagrange_derivs(tz)
    val = 0.0
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    for a in range(4):
        ia = min(max(i - 1 + a, 0), nx - 1)
        for b in range(4):
            jb = min(max(j - 1 + b, 0), ny - 1)
            r0 = 0.0
            r1 = 0.0
            for c in range(4):
                kc = min(max(k - 1 + c, 0), nz - 1)
                p = phi[ia, jb, kc]
                r0 += wz[c] * p
                r1 += dz[c] * p
            val += wx[a] * wy[b] * r0
            g0 += dx[a] * wy[b] * r0
            g1 += wx[a] * dy[b] * r0
            g2 += wx[a] * wy[b] * r1
    return val, g0, g1, g2


@njit(cache=True, nogil=True)
def _solve_eikonal(a, b, c, h):
    """Godunov upwind solution of |grad u| = 1 from the smallest neighbour per axis (a <= b <= c)."""
    u = a + h
    if u <= b:
        return u
    s = a + b
    u = 0.5 * (s + np.sqrt(max(2.0 * h * h - (a - b) * (a - b), 0.0)))
    if u <= c:
        return u
    s = a + b + c
    q = a * a + b * b + c * c - h * h
    disc = s * s - 3.0 * q
    return (s + np.sqrt(max(disc, 0.0))) / 3.0


@njit(cache=True, nogil=True)
def reinitialise(phi, box, h, band, stored):
    """Re-initialise ``phi`` to a signed distance inside ``box``, clamped to ``+-stored``; in place.

    Nodes of the active band (``|phi| < band``) get the distance to the closest point of the zero set of the
    tricubic interpolant of ``phi``, found by Newton projection along the gradient (``p <- p - phi grad phi /
    |grad phi|**2``).  This is fourth-order accurate and leaves the interface where it is: a field that
    already is a distance is a fixed point, so repeated re-initialisation does not drift.  The remaining nodes
    of the box (the guard layers read by the interpolation stencils) are solved by fast sweeping of
    ``|grad u| = 1`` (Zhao 2005, Godunov upwind, eight orderings) from the active band; signs are kept.
    """
    i0, i1, j0, j1, k0, k1 = box[0], box[1], box[2], box[3], box[4], box[5]
    ni, nj, nk = i1 - i0, j1 - j0, k1 - k0
    u = np.full((ni, nj, nk), stored)
    fixed = np.zeros((ni, nj, nk), np.bool_)
    for i in range(i0, i1):
        for j in range(j0, j1):
            for k in range(k0, k1):
                p0 = phi[i, j, k]
                if abs(p0) >= band:
                    continue
                fx, fy, fz = float(i), float(j), float(k)
                ok = False
                for _ in range(8):
                    v, g0, g1, g2 = _tricubic_grad(phi, fx, fy, fz)
                    gg = g0 * g0 + g1 * g1 + g2 * g2     # per index unit
                    if gg <= 1e-12:
                        break
                    s = v / gg
                    fx -= s * g0
                    fy -= s * g1
                    fz -= s * g2
                    if abs(v) < 1e-9 * h:
                        ok = True
                        break
                dist = np.sqrt((fx - i) ** 2 + (fy - j) ** 2 + (fz - k) ** 2) * h
                if not ok or dist > 2.0 * abs(p0) + h:
                    # fall back on the first-order estimate phi / |grad phi|
                    v, g0, g1, g2 = _tricubic_grad(phi, float(i), float(j), float(k))
                    gn = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2) / h
                    dist = abs(p0) / gn if gn > 1e-6 else abs(p0)
                u[i - i0, j - j0, k - k0] = min(dist, stored)
                fixed[i - i0, j - j0, k - k0] = True
    for sweep in range(8):
        si = 1 if (sweep & 1) == 0 else -1
        sj = 1 if (sweep & 2) == 0 else -1
        sk = 1 if (sweep & 4) == 0 else -1
        for ai in range(ni):
            i = ai if si > 0 else ni - 1 - ai
            for aj in range(nj):
                j = aj if sj > 0 else nj - 1 - aj
                for ak in range(nk):
                    k = ak if sk > 0 else nk - 1 - ak
                    if fixed[i, j, k]:
                        continue
                    a = min(u[i - 1, j, k] if i > 0 else stored, u[i + 1, j, k] if i < ni - 1 else stored)
                    b = min(u[i, j - 1, k] if j > 0 else stored, u[i, j + 1, k] if j < nj - 1 else stored)
                    c = min(u[i, j, k - 1] if k > 0 else stored, u[i, j, k + 1] if k < nk - 1 else stored)
                    if a > b:
                        a, b = b, a
                    if b > c:
                        b, c = c, b
                    if a > b:
                        a, b = b, a
                    if a >= stored:
                        continue
                    v = _solve_eikonal(a, b, c, h)
                    if v < u[i, j, k]:
                        u[i, j, k] = v
    for i in range(i0, i1):
        for j in range(j0, j1):
            for k in range(k0, k1):
                v = min(u[i - i0, j - j0, k - k0], stored)
                phi[i, j, k] = v if phi[i, j, k] >= 0.0 else -v


@njit(cache=True, nogil=True)
def band_box(phi, box, band, margin):
    """Index box of the nodes with ``|phi| < band`` in ``box``, dilated by ``margin``, clipped to the grid.

    Returns (6,) int64 [i0, i1, j0, j1, k0, k1); an empty band gives an empty box (i0 >= i1).
    """
    nx, ny, nz = phi.shape
    lo0, lo1, lo2 = nx, ny, nz
    hi0, hi1, hi2 = -1, -1, -1
    for i in range(box[0], box[1]):
        for j in range(box[2], box[3]):
            for k in range(box[4], box[5]):
                if abs(phi[i, j, k]) < band:
                    lo0 = min(lo0, i)
                    hi0 = max(hi0, i)
                    lo1 = min(lo1, j)
                    hi1 = max(hi1, j)
                    lo2 = min(lo2, k)
                    hi2 = max(hi2, k)
    out = np.zeros(6, np.int64)
    if hi0 < 0:
        return out
    out[0] = max(lo0 - margin, 0)
    out[1] = min(hi0 + margin + 1, nx)
    out[2] = max(lo1 - margin, 0)
    out[3] = min(hi1 + margin + 1, ny)
    out[4] = max(lo2 - margin, 0)
    out[5] = min(hi2 + margin + 1, nz)
    return out


# ----------------------------------------------------------------------------------------------------------
# Python-side helpers
# ----------------------------------------------------------------------------------------------------------


def sphere_distance(origin, h, shape, centre, radius, stored, box=None):
    """Signed distance ``|x - c| - R`` of an exact sphere on the grid nodes, clamped to ``+-stored``."""
    if box is None:
        box = (0, shape[0], 0, shape[1], 0, shape[2])
    axes = [origin[a] + h * np.arange(box[2 * a], box[2 * a + 1]) - centre[a] for a in range(3)]
    r = np.sqrt(axes[0][:, None, None] ** 2 + axes[1][None, :, None] ** 2 + axes[2][None, None, :] ** 2)
    return np.clip(r - radius, -stored, stored)


def estimate_memory(shape, n_spheroids: int) -> int:
    """Bytes the ``advect`` method needs for a grid of ``shape``: two float64 fields per spheroid (the level
    set and its advection buffer), the union field and about three field-sized work arrays of the isosurface
    extraction (the coarse velocity grids are a few per cent of this)."""
    nodes = int(np.prod(np.asarray(shape, dtype=np.float64)))
    return int(nodes * 8 * (2 * n_spheroids + 4))


class LevelSet:
    """The narrow-band level set of one spheroid on a shared grid.

    Parameters
    ----------
    origin : (3,) position of node (0, 0, 0)
    h : grid spacing
    shape : (3,) grid shape
    band : half-width of the active narrow band in voxels (OpenVDB's ``halfWidth``; at least 2).  ``GUARD``
        layers beyond it hold the values the tricubic stencils read.
    centre, radius : the exact sphere the level set starts from (paper §2.4)
    reinit_distance : re-initialise once the surface has travelled this many voxels since the last time
        (one keeps the active band exact: the guard layers degrade from outside by the distance travelled)
    """

    def __init__(self, origin, h, shape, band, centre, radius, reinit_distance=1.0):
        self.origin = np.asarray(origin, np.float64)
        self.h = float(h)
        self.shape = tuple(int(n) for n in shape)
        self.band = float(band) * self.h              # active band
        self.stored = (float(band) + GUARD) * self.h  # stored band: active band plus the guard layers
        self.reinit_distance = float(reinit_distance) * self.h
        self.travel = 0.0
        self.n_reinit = 0
        self.phi = np.full(self.shape, self.stored)
        self._tmp = np.full(self.shape, self.stored)
        self.box = band_box_for_sphere(self.origin, self.h, self.shape, centre, radius + self.stored)
        b = self.box
        self.phi[b[0]:b[1], b[2]:b[3], b[4]:b[5]] = sphere_distance(
            self.origin, self.h, self.shape, centre, radius, self.stored, b)

    def step(self, D, vorigin, hv, max_disp, iterations=3):
        """Advect by the displacement grid ``D`` (one frame); re-initialise once travelled far enough."""
        margin = 2 + int(np.ceil(max_disp / self.h))
        box = band_box(self.phi, self.box, self.stored, margin)
        if box[1] <= box[0]:
            return
        b = box
        rows = row_ranges(self.phi, box, self.stored, margin)
        advect(self.phi, self._tmp, self.origin, self.h, box, D, vorigin, hv, self.stored, iterations,
               max_disp < 0.99 * self.h, rows)
        self.phi, self._tmp = self._tmp, self.phi
        # keep both buffers equal outside the box: copy the updated box back
        self._tmp[b[0]:b[1], b[2]:b[3], b[4]:b[5]] = self.phi[b[0]:b[1], b[2]:b[3], b[4]:b[5]]
        self.travel += max_disp
        if self.travel >= self.reinit_distance:
            self.reinitialise(box)
        self.box = band_box(self.phi, box, self.stored, 1)

    def reinitialise(self, box=None):
        """Re-initialise to a signed distance (see :func:`reinitialise`) inside ``box`` (default: current
        box)."""
        b = self.box if box is None else box
        reinitialise(self.phi, b, self.h, self.band, self.stored)
        self._tmp[b[0]:b[1], b[2]:b[3], b[4]:b[5]] = self.phi[b[0]:b[1], b[2]:b[3], b[4]:b[5]]
        self.travel = 0.0
        self.n_reinit += 1

    def crop(self):
        """The sub-box holding the surface: (array view, position of its first node)."""
        b = self.box
        return self.phi[b[0]:b[1], b[2]:b[3], b[4]:b[5]], self.origin + self.h * np.array([b[0], b[2], b[4]])


def band_box_for_sphere(origin, h, shape, centre, reach):
    """Index box of the nodes within ``reach`` of ``centre`` (per axis), clipped to the grid."""
    out = np.zeros(6, np.int64)
    for a in range(3):
        lo = int(np.floor((centre[a] - reach - origin[a]) / h)) - 1
        hi = int(np.ceil((centre[a] + reach - origin[a]) / h)) + 2
        out[2 * a] = max(lo, 0)
        out[2 * a + 1] = min(hi, shape[a])
    return out


def displacement_grid(x, d, origin, hv, shape, support):
    """Convenience wrapper of :func:`mls_displacement_grid` evaluating every node of a new grid."""
    shape = np.asarray(shape, np.int64)
    D = np.zeros(tuple(shape) + (3,))
    need = np.ones(tuple(shape), np.bool_)
    box = np.array([0, shape[0], 0, shape[1], 0, shape[2]], np.int64)
    mls_displacement_grid(np.ascontiguousarray(x, np.float64), np.ascontiguousarray(d, np.float64),
                          np.asarray(origin, np.float64), float(hv), shape, float(support), D, box, need)
    return D
