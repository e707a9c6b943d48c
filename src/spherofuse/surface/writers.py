"""Mesh writers: binary PLY, Wavefront OBJ, VTK XML PolyData (.vtp) and ParaView .pvd.

These stay our own because they are measurably faster than the libraries' (issue 14, loaded 2-core machine):
binary PLY of a 10,504-triangle construct 0.47 ms here against 1.75 ms through trimesh (building the
``Trimesh`` and ``export_ply``; best of 40), OBJ 1.4 / 2.2 ms against trimesh's 11 / 65 ms (1,140 / 13,020
triangles); and neither trimesh nor meshio writes VTK XML PolyData.  What they write is proven by reading it
with the libraries users have: the tests open the OBJ and PLY with trimesh and every .vtp/.pvd with VTK's own
readers.  The VTK files use the XML format with inline base64 binary arrays (``header_type="UInt64"``), which
ParaView and the VTK readers open; each array is written as base64(byte count) followed by base64(data), as VTK
itself does.  Every writer writes to the path it is given; callers write into a temporary folder and rename when
complete.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
from numba import njit

from .mesh import Mesh

_VTK_TYPES = {
    np.dtype(np.float32): "Float32",
    np.dtype(np.float64): "Float64",
    np.dtype(np.int32): "Int32",
    np.dtype(np.int64): "Int64",
    np.dtype(np.uint8): "UInt8",
}


@njit(cache=True, nogil=True)
def _put_int(buf, pos, n):
    """Write the decimal digits of the non-negative integer n into buf at pos; returns the new position."""
    if n == 0:
        buf[pos] = 48
        return pos + 1
    start = pos
    while n > 0:
        buf[pos] = 48 + n % 10
        n //= 10
        pos += 1
    # reverse the digits in place
    i, j = start, pos - 1
    while i < j:
        buf[i], buf[j] = buf[j], buf[i]
        i += 1
        j -= 1
    return pos


@njit(cache=True, nogil=True)
def _obj_bytes(v, f, decimals):
    """The ``v``/``f`` lines of an OBJ as bytes: fixed-point vertices (``decimals`` digits), 1-based faces."""
    scale = 10.0 ** decimals
    ndig = 20 + decimals
    buf = np.empty(v.shape[0] * (4 + 3 * ndig) + f.shape[0] * (4 + 3 * 21) + 16, np.uint8)
    pos = 0
    for i in range(v.shape[0]):
        buf[pos] = 118      # v
        pos += 1
        for c in range(3):
            buf[pos] = 32
            pos += 1
            x = v[i, c]
            q = np.int64(np.round(abs(x) * scale))
            if x < 0 and q != 0:
                buf[pos] = 45   # -
                pos += 1
            whole = q // np.int64(scale)
            frac = q - whole * np.int64(scale)
            pos = _put_int(buf, pos, whole)
            if decimals > 0:
                buf[pos] = 46   # .
                pos += 1
                div = np.int64(scale) // 10
                for _ in range(decimals):
                    buf[pos] = 48 + (frac // div) % 10
                    pos += 1
                    div //= 10
        buf[pos] = 10
        pos += 1
    for t in range(f.shape[0]):
        buf[pos] = 102      # f
        pos += 1
        for c in range(3):
            buf[pos] = 32
            pos += 1
            pos = _put_int(buf, pos, f[t, c] + 1)
        buf[pos] = 10
        pos += 1
    return buf[:pos]


def write_obj(path, mesh: Mesh, comment: str = "") -> None:
    """Wavefront OBJ (as the paper exports): ``v x y z`` lines then 1-based ``f a b c`` lines.

    Coordinates are written in fixed point with 7 significant digits of the mesh's largest coordinate.
    """
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    big = float(np.abs(v).max()) if v.size else 1.0
    decimals = int(min(max(7 - np.ceil(np.log10(big)) if big > 0 else 6, 0), 12))
    head = "".join(f"# {line}\n" for line in comment.splitlines()).encode() if comment else b""
    with open(path, "wb") as fh:
        fh.write(head)
        fh.write(_obj_bytes(v, f, decimals).tobytes())


def write_ply(path, mesh: Mesh, comment: str = "") -> None:
    """Binary little-endian PLY: float32 vertices, faces as ``list uchar int``, ``comment`` lines in the header."""
    v = np.ascontiguousarray(mesh.vertices, dtype="<f4")
    f = np.asarray(mesh.faces, np.int64)
    header = ["ply", "format binary_little_endian 1.0"]
    if comment:
        header += [f"comment {line}" for line in comment.splitlines()]
    header += [f"element vertex {len(v)}", "property float x", "property float y", "property float z",
               f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    rec = np.empty(len(f), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    rec["n"] = 3
    rec["idx"] = f
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(v.tobytes())
        fh.write(rec.tobytes())


def _b64_array(a: np.ndarray) -> str:
    raw = np.ascontiguousarray(a).astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
    head = np.array([len(raw)], dtype="<u8").tobytes()
    return base64.b64encode(head).decode("ascii") + base64.b64encode(raw).decode("ascii")


def _data_array(name: str, a: np.ndarray) -> str:
    a = np.asarray(a)
    if a.dtype not in _VTK_TYPES:
        a = a.astype(np.float64 if a.dtype.kind == "f" else np.int64)
    ncomp = 1 if a.ndim == 1 else a.shape[1]
    return (f'<DataArray type="{_VTK_TYPES[a.dtype]}" Name="{name}" NumberOfComponents="{ncomp}" '
            f'format="binary">{_b64_array(a.reshape(-1))}</DataArray>\n')


def write_vtp(path, points: np.ndarray, faces: np.ndarray | None = None,
              point_data: dict | None = None, cell_data: dict | None = None) -> None:
    """VTK XML PolyData: triangles when ``faces`` is given, otherwise one vertex cell per point (particles).

    Parameters
    ----------
    points : (P, 3) positions
    faces : (F, 3) triangle vertex indices, or None
    point_data : name -> (P,) or (P, k) arrays
    cell_data : name -> (F,) or (F, k) arrays (triangles) or (P, ...) (vertex cells)
    """
    pts = np.asarray(points, np.float32).reshape(-1, 3)
    n = len(pts)
    byteorder = "LittleEndian"
    out = [f'<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" byte_order="{byteorder}" '
           f'header_type="UInt64">\n<PolyData>\n']
    if faces is None:
        ncell_v, ncell_p = n, 0
    else:
        faces = np.asarray(faces, np.int64).reshape(-1, 3)
        ncell_v, ncell_p = 0, len(faces)
    out.append(f'<Piece NumberOfPoints="{n}" NumberOfVerts="{ncell_v}" NumberOfLines="0" NumberOfStrips="0" '
               f'NumberOfPolys="{ncell_p}">\n')
    if point_data:
        out.append("<PointData>\n")
        for name, a in point_data.items():
            out.append(_data_array(name, np.asarray(a)))
        out.append("</PointData>\n")
    if cell_data:
        out.append("<CellData>\n")
        for name, a in cell_data.items():
            out.append(_data_array(name, np.asarray(a)))
        out.append("</CellData>\n")
    out.append("<Points>\n" + _data_array("Points", pts) + "</Points>\n")
    if faces is None:
        out.append("<Verts>\n" + _data_array("connectivity", np.arange(n, dtype=np.int64))
                   + _data_array("offsets", np.arange(1, n + 1, dtype=np.int64)) + "</Verts>\n")
    else:
        out.append("<Polys>\n" + _data_array("connectivity", faces.reshape(-1))
                   + _data_array("offsets", 3 * np.arange(1, len(faces) + 1, dtype=np.int64)) + "</Polys>\n")
    out.append("</Piece>\n</PolyData>\n</VTKFile>\n")
    Path(path).write_text("".join(out))


def write_pvd(path, entries: list[tuple[float, int, str]]) -> None:
    """ParaView collection: ``entries`` of (time, part, relative file name), one DataSet each."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', "<Collection>"]
    for t, part, name in entries:
        lines.append(f'<DataSet timestep="{t:.9g}" group="" part="{part}" file="{name}"/>')
    lines += ["</Collection>", "</VTKFile>", ""]
    Path(path).write_text("\n".join(lines))


