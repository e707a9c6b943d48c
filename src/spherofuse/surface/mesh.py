"""Triangle meshes: isosurface extraction, volume, area, watertightness, connected bodies, simplification."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass
class Mesh:
    """A triangle mesh: ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64, counter-clockwise seen from
    outside."""

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @classmethod
    def empty(cls) -> Mesh:
        return cls(np.zeros((0, 3)), np.zeros((0, 3), np.int64))


def extract_isosurface(phi: np.ndarray, origin, h: float, pad_value: float) -> Mesh:
    """Zero isosurface of a level set (negative inside) by marching cubes (scikit-image, Lewiner's variant).

    The field is padded by one node of ``pad_value`` (> 0, outside) on every side so the surface is closed
    even where it reaches the edge of the array; the faces come out oriented with outward normals.
    """
    from skimage.measure import marching_cubes

    if phi.size == 0 or not phi.min() < 0.0:
        return Mesh.empty()
    vol = np.pad(phi, 1, mode="constant", constant_values=pad_value)
    verts, faces, _n, _v = marching_cubes(vol, 0.0, spacing=(h, h, h), gradient_direction="descent",
                                          allow_degenerate=False)
    verts = verts.astype(np.float64) + (np.asarray(origin, np.float64) - h)
    return Mesh(verts, faces.astype(np.int64))


@njit(cache=True, nogil=True)
def _volume_area(v, f):
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    nv = v.shape[0]
    for i in range(nv):
        c0 += v[i, 0]
        c1 += v[i, 1]
        c2 += v[i, 2]
    c0 /= nv
    c1 /= nv
    c2 /= nv
    vol = 0.0
    area = 0.0
    for t in range(f.shape[0]):
        a0, a1, a2 = v[f[t, 0], 0] - c0, v[f[t, 0], 1] - c1, v[f[t, 0], 2] - c2
        b0, b1, b2 = v[f[t, 1], 0] - c0, v[f[t, 1], 1] - c1, v[f[t, 1], 2] - c2
        d0, d1, d2 = v[f[t, 2], 0] - c0, v[f[t, 2], 1] - c1, v[f[t, 2], 2] - c2
        vol += a0 * (b1 * d2 - b2 * d1) + a1 * (b2 * d0 - b0 * d2) + a2 * (b0 * d1 - b1 * d0)
        u0, u1, u2 = b0 - a0, b1 - a1, b2 - a2
        w0, w1, w2 = d0 - a0, d1 - a1, d2 - a2
        x0 = u1 * w2 - u2 * w1
        x1 = u2 * w0 - u0 * w2
        x2 = u0 * w1 - u1 * w0
        area += np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    return vol / 6.0, 0.5 * area


def volume_area(mesh, faces=None) -> tuple[float, float]:
    """Enclosed volume (divergence theorem, signed: positive for outward normals) and surface area.

    The one volume/area routine of the package (surfaces, morphology, particle iso-surfaces).  Takes a
    :class:`Mesh`, anything with ``vertices`` and ``faces`` (a trimesh mesh), or the two arrays.  Vertices are
    taken relative to their centroid (less round-off; a closed mesh's volume does not depend on it).
    """
    vertices = mesh if faces is not None else mesh.vertices
    faces = faces if faces is not None else mesh.faces
    if len(faces) == 0:
        return 0.0, 0.0
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    vol, area = _volume_area(v, f)
    return float(vol), float(area)


@njit(cache=True, nogil=True)
def _edges_closed_oriented(faces, nv):
    """Every undirected edge in exactly two faces, traversed once each way; no face repeats a vertex."""
    nf = faces.shape[0]
    keys = np.empty(3 * nf, np.int64)
    for f in range(nf):
        for c in range(3):
            a = faces[f, c]
            b = faces[f, (c + 1) % 3]
            if a == b:
                return False
            if a < b:
                keys[3 * f + c] = (a * nv + b) * 2
            else:
                keys[3 * f + c] = (b * nv + a) * 2 + 1
    keys.sort()
    n = keys.shape[0]
    if n % 2:
        return False
    for i in range(0, n, 2):
        # each undirected edge must appear as the pair (forward, backward) and nothing else
        if keys[i] % 2 != 0 or keys[i + 1] != keys[i] + 1:
            return False
        if i + 2 < n and keys[i + 2] // 2 == keys[i] // 2:
            return False
    return True


def check_watertight(mesh: Mesh) -> bool:
    """True when the mesh is closed, edge-manifold and consistently oriented with outward normals.

    Every undirected edge must belong to exactly two faces, which traverse it in opposite directions, no face
    may repeat a vertex, and the enclosed volume must be positive.
    """
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    if len(f) == 0:
        return False
    if not _edges_closed_oriented(f, np.int64(mesh.vertices.shape[0])):
        return False
    return volume_area(mesh)[0] > 0.0


@njit(cache=True, nogil=True)
def _count_components(faces, nv):
    parent = np.arange(nv)

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for f in range(faces.shape[0]):
        r0 = find(faces[f, 0])
        for c in range(1, 3):
            r = find(faces[f, c])
            if r != r0:
                parent[r] = r0
    used = np.zeros(nv, np.bool_)
    for f in range(faces.shape[0]):
        for c in range(3):
            used[faces[f, c]] = True
    count = 0
    for v in range(nv):
        if used[v] and find(v) == v:
            count += 1
    return count


def connected_bodies(mesh: Mesh) -> int:
    """Number of connected components of the mesh (faces sharing vertices), by union-find."""
    if mesh.n_faces == 0:
        return 0
    return int(_count_components(np.ascontiguousarray(mesh.faces, dtype=np.int64), mesh.vertices.shape[0]))


def surface_defects(mesh: Mesh, fold_deg: float = 60.0) -> dict:
    """How far a closed surface is from a smooth body: folds, flaps and stray pieces.

    A smooth surface meshed at a voxel size well below its curvature radius bends by a few degrees between
    neighbouring triangles; a crinkle, a thin flap or a tail folds the surface over (dihedral angles of 60 to
    180 degrees), and a stray piece is a second component.

    Returns
    -------
    dict with ``fold_fraction`` (share of interior edges whose two faces' normals differ by more than
    ``fold_deg`` degrees), ``max_fold_deg``, ``p99_fold_deg``, ``n_components`` and ``small_components``
    (components holding under 5 % of the total area)
    """
    import trimesh

    if mesh.n_faces == 0:
        return {"fold_fraction": 0.0, "max_fold_deg": 0.0, "p99_fold_deg": 0.0, "n_components": 0,
                "small_components": 0}
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    angles = np.degrees(tm.face_adjacency_angles)
    labels = trimesh.graph.connected_component_labels(tm.face_adjacency, node_count=len(tm.faces))
    areas = np.bincount(labels, weights=tm.area_faces)
    return {"fold_fraction": float(np.mean(angles > fold_deg)) if len(angles) else 0.0,
            "max_fold_deg": float(angles.max()) if len(angles) else 0.0,
            "p99_fold_deg": float(np.percentile(angles, 99)) if len(angles) else 0.0,
            "n_components": int(len(areas)),
            "small_components": int(np.sum(areas < 0.05 * areas.sum()))}


def merge(meshes: list[Mesh]) -> tuple[Mesh, np.ndarray]:
    """Concatenate meshes; returns the merged mesh and the index of the source mesh of each face."""
    verts, faces, owner = [], [], []
    offset = 0
    for i, m in enumerate(meshes):
        verts.append(m.vertices)
        faces.append(m.faces + offset)
        owner.append(np.full(m.n_faces, i, np.int32))
        offset += m.vertices.shape[0]
    if not verts:
        return Mesh.empty(), np.zeros(0, np.int32)
    return Mesh(np.concatenate(verts), np.concatenate(faces)), np.concatenate(owner)


# ----------------------------------------------------------------------------------------------------------
# Simplification: quadric-error edge collapse (Garland & Heckbert 1997) that keeps the mesh watertight
# ----------------------------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _vertex_faces(faces, alive, nv):
    count = np.zeros(nv + 1, np.int64)
    for f in range(faces.shape[0]):
        if alive[f]:
            for c in range(3):
                count[faces[f, c] + 1] += 1
    for v in range(nv):
        count[v + 1] += count[v]
    fill = count[:-1].copy()
    adj = np.empty(count[nv], np.int64)
    for f in range(faces.shape[0]):
        if alive[f]:
            for c in range(3):
                v = faces[f, c]
                adj[fill[v]] = f
                fill[v] += 1
    return count, adj


@njit(cache=True, nogil=True)
def _face_normal(p0, p1, p2):
    ux, uy, uz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    vx, vy, vz = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
    return uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx


@njit(cache=True, nogil=True)
def _simplify_pass(verts, faces, alive, target):
    """One pass of independent edge collapses by quadric cost; returns the number of faces removed."""
    nv = verts.shape[0]
    nf = faces.shape[0]
    start, adj = _vertex_faces(faces, alive, nv)
    # vertex quadrics (sum over incident faces of area-weighted plane quadrics)
    Q = np.zeros((nv, 10))
    for f in range(nf):
        if not alive[f]:
            continue
        p0, p1, p2 = verts[faces[f, 0]], verts[faces[f, 1]], verts[faces[f, 2]]
        nx, ny, nz = _face_normal(p0, p1, p2)
        ln = np.sqrt(nx * nx + ny * ny + nz * nz)
        if ln == 0.0:
            continue
        w = 0.5 * ln
        nx, ny, nz = nx / ln, ny / ln, nz / ln
        d = -(nx * p0[0] + ny * p0[1] + nz * p0[2])
        q = (nx * nx, nx * ny, nx * nz, nx * d, ny * ny, ny * nz, ny * d, nz * nz, nz * d, d * d)
        for c in range(3):
            v = faces[f, c]
            for t in range(10):
                Q[v, t] += w * q[t]
    # candidate edges (each undirected edge once: from the face where a < b, or both)
    ne = 0
    ea = np.empty(3 * nf, np.int64)
    eb = np.empty(3 * nf, np.int64)
    for f in range(nf):
        if not alive[f]:
            continue
        for c in range(3):
            a, b = faces[f, c], faces[f, (c + 1) % 3]
            if a < b:
                ea[ne] = a
                eb[ne] = b
                ne += 1
    cost = np.empty(ne)
    pos = np.empty((ne, 3))
    A = np.empty((3, 3))
    rhs = np.empty(3)
    for e in range(ne):
        a, b = ea[e], eb[e]
        q = Q[a] + Q[b]
        A[0, 0], A[0, 1], A[0, 2] = q[0], q[1], q[2]
        A[1, 0], A[1, 1], A[1, 2] = q[1], q[4], q[5]
        A[2, 0], A[2, 1], A[2, 2] = q[2], q[5], q[7]
        rhs[0], rhs[1], rhs[2] = -q[3], -q[6], -q[8]
        mid = 0.5 * (verts[a] + verts[b])
        det = np.linalg.det(A)
        tr = A[0, 0] + A[1, 1] + A[2, 2]
        p = mid.copy()
        if abs(det) > 1e-9 * tr * tr * tr and tr > 0.0:
            p = np.linalg.solve(A, rhs)
            # keep the optimum near the edge (it can run away on nearly flat patches)
            lab = np.sqrt(np.sum((verts[a] - verts[b]) ** 2))
            if np.sqrt(np.sum((p - mid) ** 2)) > lab:
                p = mid.copy()
        x, y, z = p[0], p[1], p[2]
        cost[e] = (q[0] * x * x + 2 * q[1] * x * y + 2 * q[2] * x * z + 2 * q[3] * x + q[4] * y * y
                   + 2 * q[5] * y * z + 2 * q[6] * y + q[7] * z * z + 2 * q[8] * z + q[9])
        pos[e] = p
    order = np.argsort(cost)
    locked = np.zeros(nv, np.bool_)
    mark = np.full(nv, -1, np.int64)
    removed = 0
    for oi in range(ne):
        if removed >= target:
            break
        e = order[oi]
        a, b = ea[e], eb[e]
        if locked[a] or locked[b]:
            continue
        # link condition: common neighbours of a and b must be exactly the two apexes of the faces on (a, b)
        for q in range(start[a], start[a + 1]):
            f = adj[q]
            for c in range(3):
                mark[faces[f, c]] = e
        n_common = 0
        n_shared = 0
        for q in range(start[b], start[b + 1]):
            f = adj[q]
            has_a = faces[f, 0] == a or faces[f, 1] == a or faces[f, 2] == a
            if has_a:
                n_shared += 1
        common_ok = True
        seen_count = 0
        # count distinct common neighbours
        for q in range(start[b], start[b + 1]):
            f = adj[q]
            for c in range(3):
                v = faces[f, c]
                if v != a and v != b and mark[v] == e:
                    mark[v] = -2 - e       # count once
                    seen_count += 1
        n_common = seen_count
        if n_shared != 2 or n_common != 2:
            common_ok = False
        # reset marks
        for q in range(start[a], start[a + 1]):
            f = adj[q]
            for c in range(3):
                mark[faces[f, c]] = -1
        for q in range(start[b], start[b + 1]):
            f = adj[q]
            for c in range(3):
                mark[faces[f, c]] = -1
        if not common_ok:
            continue
        p = pos[e]
        # reject collapses that flip or crush a surviving face
        ok = True
        for side in range(2):
            v0 = a if side == 0 else b
            for q in range(start[v0], start[v0 + 1]):
                f = adj[q]
                ia = faces[f, 0] == a or faces[f, 1] == a or faces[f, 2] == a
                ib = faces[f, 0] == b or faces[f, 1] == b or faces[f, 2] == b
                if ia and ib:
                    continue
                p0, p1, p2 = verts[faces[f, 0]], verts[faces[f, 1]], verts[faces[f, 2]]
                n0x, n0y, n0z = _face_normal(p0, p1, p2)
                c0 = p0.copy()
                c1 = p1.copy()
                c2 = p2.copy()
                if faces[f, 0] == v0:
                    c0 = p
                elif faces[f, 1] == v0:
                    c1 = p
                else:
                    c2 = p
                n1x, n1y, n1z = _face_normal(c0, c1, c2)
                l0 = np.sqrt(n0x * n0x + n0y * n0y + n0z * n0z)
                l1 = np.sqrt(n1x * n1x + n1y * n1y + n1z * n1z)
                if l1 <= 1e-12 * (l0 + 1e-300) or (n0x * n1x + n0y * n1y + n0z * n1z) < 0.5 * l0 * l1:
                    ok = False
                    break
            if not ok:
                break
        if not ok:
            continue
        # collapse b into a
        verts[a] = p
        for q in range(start[b], start[b + 1]):
            f = adj[q]
            ia = faces[f, 0] == a or faces[f, 1] == a or faces[f, 2] == a
            if ia:
                alive[f] = False
                removed += 1
            else:
                for c in range(3):
                    if faces[f, c] == b:
                        faces[f, c] = a
        # lock the 1-rings of a and b for the rest of this pass
        for side in range(2):
            v0 = a if side == 0 else b
            for q in range(start[v0], start[v0 + 1]):
                f = adj[q]
                for c in range(3):
                    locked[faces[f, c]] = True
    return removed


def simplify(mesh: Mesh, reduction: float, max_passes: int = 50) -> Mesh:
    """Remove about ``reduction`` (0..1) of the faces by quadric-error edge collapses (Garland, Heckbert).

    Each pass collapses an independent set of the cheapest edges; collapses that would break the link
    condition (and so the manifold, watertight structure) or flip a face are skipped.  This is the
    mesh-adaptivity knob of the paper's quality-versus-time trade-off (§2.4).
    """
    if reduction <= 0.0 or mesh.n_faces < 8:
        return mesh
    verts = mesh.vertices.astype(np.float64).copy()
    faces = mesh.faces.astype(np.int64).copy()
    alive = np.ones(len(faces), np.bool_)
    target = int(round(len(faces) * min(reduction, 0.99)))
    removed = 0
    for _ in range(max_passes):
        if removed >= target:
            break
        r = _simplify_pass(verts, faces, alive, target - removed)
        if r == 0:
            break
        removed += r
    faces = faces[alive]
    used = np.unique(faces)
    remap = np.full(len(verts), -1, np.int64)
    remap[used] = np.arange(len(used))
    return Mesh(verts[used], remap[faces])
