"""Layouts: generators of spheroid arrangements (centres and radii) and the ``[layout]`` scenario table.

A layout turns a few parameters into the list of spheroids a scenario simulates: a pair with a given surface gap
(or one of the paper's named distances, §4.1), three in a triangle (paper figure 4), a line, a ring, a hexagonal
sheet (hexagonal close packing with a gap; Kim et al., paper §1), a random arrangement with a minimum gap (seeded
by the scenario seed, deterministic), stacked hexagonal layers, and a CSV deposition plan (what a bioprinter
gives: one row per spheroid, ``x,y,z,radius`` or ``x,y,z,cells``).

Every generator returns a list of ``{"centre": [x, y, z], "radius": r}`` dicts in simulation length units; the
arrangement's centroid is at the origin (then shifted by the layout's ``centre``).  Planar layouts (triangle,
ring, hexagonal sheet) lie in the xy plane, lines and pairs along x, layers stack along z.

Sizes from cell counts (§4.1, errata "small inconsistencies")
-------------------------------------------------------------
A spheroid of ``N`` cells has volume ``V = N v_c / phi`` with cell volume ``v_c`` and packing fraction ``phi``
(the fraction of the spheroid volume occupied by cells).  The paper gives cardiac spheroids "a diameter of
100-200 µm and a volume of 4.2e6-3.4e7 µm³"; those volumes belong to *radii* of 100-200 µm, and we use the
volumes (radii 100-200 µm).  With the defaults ``v_c = 440 µm³`` (a cell of 9.4 µm diameter) and
``phi = 0.64`` (random close packing) a cell takes 687.5 µm³ of spheroid, the geometric-mean fit of the paper's
range to its 10,000-30,000 cells: 10,000 cells give radius 118.0 µm (V = 6.9e6 µm³), 20,000 cells 148.6 µm,
30,000 cells 170.1 µm (V = 2.1e7 µm³), all inside the measured 4.2e6-3.4e7 µm³.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .schema import Key, markdown_table, resolve_table

#: Default volume of one cell (µm³): a sphere of 9.4 µm diameter.
CELL_VOLUME_UM3 = 440.0
#: Default fraction of a spheroid's volume occupied by cells (random close packing of spheres).
PACKING_FRACTION = 0.64
#: The paper's named pair distances (§4.1), centre to centre in µm: (lowest, highest); None = unbounded.
DISTANCE_CLASSES_UM = {"very_close": (None, 400.0), "close": (400.0, 700.0), "far": (700.0, None)}
#: Representative centre distance (µm) used for the classes "close" and "far" (the middle of "close", and
#: 150 µm beyond the "far" threshold); "very_close" uses the touching distance plus the layout's gap.
DISTANCE_CLASS_CENTRE_UM = {"close": 550.0, "far": 850.0}
#: Default surface gap between neighbouring spheroids, as a fraction of their mean radius (the default doublet:
#: radius 1, gap 0.1).
DEFAULT_GAP_FRACTION = 0.1
#: Area (2-D) or volume (3-D) fraction of the region that ``random`` fills when its extent is "auto".
RANDOM_FILL_FRACTION = 0.2
RANDOM_ATTEMPTS = 20000


# ---- sizes --------------------------------------------------------------------------------------------------
def radius_from_cells(cells: float, cell_volume_um3: float = CELL_VOLUME_UM3,
                      packing_fraction: float = PACKING_FRACTION) -> float:
    """Radius (µm) of a spheroid of ``cells`` cells: ``V = cells * cell_volume / packing_fraction``.

    Examples
    --------
    >>> round(radius_from_cells(10000), 1)
    118.0
    """
    if cells <= 0:
        raise InputError(f"cells: got {cells!r}; allowed: a positive number of cells")
    if cell_volume_um3 <= 0:
        raise InputError(f"cell_volume_um3: got {cell_volume_um3!r}; allowed: a number > 0")
    if not 0 < packing_fraction <= 1:
        raise InputError(f"packing_fraction: got {packing_fraction!r}; allowed: a number in (0, 1]")
    volume = cells * cell_volume_um3 / packing_fraction
    return (3.0 * volume / (4.0 * math.pi)) ** (1.0 / 3.0)


def cells_from_radius(radius_um: float, cell_volume_um3: float = CELL_VOLUME_UM3,
                      packing_fraction: float = PACKING_FRACTION) -> float:
    """Inverse of :func:`radius_from_cells`: the number of cells in a spheroid of ``radius_um`` µm."""
    return 4.0 / 3.0 * math.pi * radius_um ** 3 * packing_fraction / cell_volume_um3


def _sp(centre, radius) -> dict:
    return {"centre": [float(c) for c in centre], "radius": float(radius)}


def _auto_gap(gap, *radii) -> float:
    if gap is None or gap == "auto":
        return DEFAULT_GAP_FRACTION * float(np.mean(radii))
    if gap < 0:
        raise InputError(f"gap: got {gap!r}; allowed: a surface gap >= 0 (spheroids may touch, not overlap)")
    return float(gap)


def _centred(spheroids: list[dict]) -> list[dict]:
    """Shift so that the centroid of the centres is at the origin (exact zeros where symmetric)."""
    c = np.asarray([s["centre"] for s in spheroids], float)
    c = c - c.mean(axis=0)
    c[np.abs(c) < 1e-12] = 0.0
    return [_sp(ci, s["radius"]) for ci, s in zip(c, spheroids, strict=True)]


# ---- generators ---------------------------------------------------------------------------------------------
def pair(radius: float, gap: float | str | None = None, radius2: float | None = None,
         distance: float | None = None) -> list[dict]:
    """Two spheroids on the x axis, ``gap`` apart surface to surface (or ``distance`` apart centre to centre).

    Parameters
    ----------
    radius, radius2 : radii (``radius2`` defaults to ``radius``)
    gap : surface gap; "auto"/None = 0.1 x the mean radius (the default doublet: radius 1, gap 0.1)
    distance : centre-to-centre distance instead of ``gap`` (must be at least the sum of the radii)
    """
    r2 = radius if radius2 is None else radius2
    if distance is not None:
        if distance < radius + r2:
            raise InputError(f"layout.distance: centre distance {distance:g} < sum of radii {radius + r2:g}; the "
                             "spheroids would overlap")
        d = float(distance)
    else:
        d = radius + r2 + _auto_gap(gap, radius, r2)
    return _centred([_sp((0, 0, 0), radius), _sp((d, 0, 0), r2)])


def class_distance_um(distance_class: str, radius_um: float, radius2_um: float, gap_um: float) -> float:
    """Centre-to-centre distance (µm) representing one of the paper's named distances (§4.1).

    ``very_close`` (<= 400 µm): the two spheroids ``gap_um`` apart surface to surface, which must stay within
    400 µm; ``close`` (400-700 µm): 550 µm; ``far`` (>= 700 µm): 850 µm.
    """
    if distance_class not in DISTANCE_CLASSES_UM:
        raise InputError(f"distance_class: unknown value {distance_class!r}; allowed: "
                         + ", ".join(repr(k) for k in DISTANCE_CLASSES_UM))
    touching = radius_um + radius2_um
    if distance_class == "very_close":
        d = touching + gap_um
        if d > DISTANCE_CLASSES_UM["very_close"][1]:
            raise InputError(f"distance_class: 'very_close' means a centre distance <= 400 µm, but radii "
                             f"{radius_um:.4g} + {radius2_um:.4g} µm plus the gap give {d:.4g} µm; use smaller "
                             "spheroids or a smaller gap")
        return d
    d = DISTANCE_CLASS_CENTRE_UM[distance_class]
    if d < touching:
        raise InputError(f"distance_class: {distance_class!r} ({d:g} µm centre to centre) is less than the sum of "
                         f"the radii ({touching:.4g} µm)")
    return d


def distance_class_of(distance_um: float) -> str:
    """The paper's named class (§4.1) of a centre-to-centre distance in µm (400 counts as very close)."""
    if distance_um <= 400.0:
        return "very_close"
    return "close" if distance_um < 700.0 else "far"


def triangle(radius: float, gap: float | str | None = None) -> list[dict]:
    """Three equal spheroids at the corners of an equilateral triangle in the xy plane (paper figure 4).

    Side (centre to centre) = 2 radius + gap; one corner on the +y axis.
    """
    return ring(3, radius, gap)


def line(count: int, radius: float, gap: float | str | None = None) -> list[dict]:
    """``count`` equal spheroids on the x axis, neighbours ``gap`` apart."""
    if count < 1:
        raise InputError(f"count: got {count!r}; allowed: an integer >= 1")
    step = 2.0 * radius + _auto_gap(gap, radius)
    return _centred([_sp((i * step, 0, 0), radius) for i in range(count)])


def ring(count: int, radius: float, gap: float | str | None = None) -> list[dict]:
    """``count`` (>= 3) equal spheroids on a circle in the xy plane, neighbours ``gap`` apart.

    The chord between neighbours is ``2 R sin(pi / count) = 2 radius + gap``, so the circle radius is
    ``R = (2 radius + gap) / (2 sin(pi / count))``.
    """
    if count < 3:
        raise InputError(f"count: got {count!r}; allowed: an integer >= 3 for a ring")
    chord = 2.0 * radius + _auto_gap(gap, radius)
    big_r = chord / (2.0 * math.sin(math.pi / count))
    out = []
    for k in range(count):
        a = math.pi / 2 + 2.0 * math.pi * k / count
        out.append(_sp((big_r * math.cos(a), big_r * math.sin(a), 0.0), radius))
    return _centred(out)


def _hex_lattice(count: int, step: float, offset=(0.0, 0.0)) -> np.ndarray:
    """The ``count`` points of a triangular lattice (spacing ``step``) nearest the origin, deterministic order.

    Ties in distance are broken by the angle, so a count of 1 + 3k(k+1) gives k complete hexagonal rings.
    """
    m = int(math.ceil(math.sqrt(count))) + 2
    i, j = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    x = step * (i + 0.5 * j) + offset[0]
    y = step * (math.sqrt(3.0) / 2.0 * j) + offset[1]
    pts = np.column_stack([x.ravel(), y.ravel()])
    r = np.round(np.hypot(pts[:, 0], pts[:, 1]) / step, 9)
    ang = np.round(np.mod(np.arctan2(pts[:, 1], pts[:, 0]), 2 * math.pi), 9)
    order = np.lexsort((ang, r))
    return pts[order[:count]]


def hexagonal(count: int, radius: float, gap: float | str | None = None) -> list[dict]:
    """A hexagonal close-packed sheet of ``count`` equal spheroids in the xy plane (Kim et al.).

    Centres on a triangular lattice of spacing 2 radius + gap, the ``count`` sites nearest the centre (19 gives
    a centre and two complete rings; every inner spheroid has six neighbours ``gap`` away).
    """
    if count < 1:
        raise InputError(f"count: got {count!r}; allowed: an integer >= 1")
    step = 2.0 * radius + _auto_gap(gap, radius)
    pts = _hex_lattice(count, step)
    return _centred([_sp((p[0], p[1], 0.0), radius) for p in pts])


def layers(n_layers: int, count: int, radius: float, gap: float | str | None = None,
           stacking: str = "close") -> list[dict]:
    """``n_layers`` hexagonal sheets of ``count`` spheroids stacked along z.

    ``stacking = "close"``: ABAB hexagonal close packing, each layer shifted over the hollows of the one below,
    layer spacing ``sqrt(2/3) (2 radius + gap)`` so that neighbours in adjacent layers are also ``gap`` apart;
    ``"aligned"``: each layer straight above the one below, layer spacing ``2 radius + gap``.
    """
    if n_layers < 1:
        raise InputError(f"layers: got {n_layers!r}; allowed: an integer >= 1")
    if count < 1:
        raise InputError(f"count: got {count!r}; allowed: an integer >= 1")
    if stacking not in ("close", "aligned"):
        raise InputError(f"stacking: unknown value {stacking!r}; allowed: 'close', 'aligned'")
    step = 2.0 * radius + _auto_gap(gap, radius)
    out = []
    for k in range(n_layers):
        if stacking == "close":
            dz = math.sqrt(2.0 / 3.0) * step
            off = (0.5 * step, step / (2.0 * math.sqrt(3.0))) if k % 2 else (0.0, 0.0)
        else:
            dz, off = step, (0.0, 0.0)
        base = _hex_lattice(count, step)  # the same footprint in every layer, shifted for close packing
        for p in base:
            out.append(_sp((p[0] + off[0], p[1] + off[1], k * dz), radius))
    return _centred(out)


def random_layout(count: int, radius: float, gap: float | str | None = None, seed: int = 1,
                  extent: float | str | None = None, dimensions: int = 3, radius_spread: float = 0.0
                  ) -> list[dict]:
    """``count`` spheroids placed at random with at least ``gap`` between surfaces (random sequential addition).

    Parameters
    ----------
    count, radius : number and (mean) radius of the spheroids
    gap : minimum surface gap ("auto" = 0.1 radius)
    seed : the scenario seed; the same seed gives the same layout
    extent : half-width of the square (2-D) or cube (3-D) holding the centres; "auto" sizes it so that the
        spheroids fill ``RANDOM_FILL_FRACTION`` (20 %) of it
    dimensions : 2 (a sheet in the xy plane, z = 0) or 3
    radius_spread : radii drawn uniformly in radius x [1 - spread, 1 + spread]
    """
    if count < 1:
        raise InputError(f"count: got {count!r}; allowed: an integer >= 1")
    if dimensions not in (2, 3):
        raise InputError(f"dimensions: got {dimensions!r}; allowed: 2 or 3")
    if not 0 <= radius_spread < 1:
        raise InputError(f"radius_spread: got {radius_spread!r}; allowed: a number in [0, 1)")
    g = _auto_gap(gap, radius)
    rng = np.random.default_rng([int(seed), 0x5EED1A70])
    radii = radius * (1.0 + radius_spread * rng.uniform(-1.0, 1.0, count)) if radius_spread else np.full(count,
                                                                                                       radius)
    radii = np.sort(radii)[::-1]  # place the largest first: random sequential addition jams less
    if extent is None or extent == "auto":
        if dimensions == 3:
            occupied = np.sum(4.0 / 3.0 * math.pi * (radii + g / 2) ** 3)
            extent = 0.5 * (occupied / RANDOM_FILL_FRACTION) ** (1.0 / 3.0)
        else:
            occupied = np.sum(math.pi * (radii + g / 2) ** 2)
            extent = 0.5 * math.sqrt(occupied / RANDOM_FILL_FRACTION)
    extent = float(extent)
    if extent <= 0:
        raise InputError(f"extent: got {extent!r}; allowed: a half-width > 0 or \"auto\"")
    centres = np.zeros((0, 3))
    placed_r = np.zeros(0)
    for k in range(count):
        for _ in range(RANDOM_ATTEMPTS):
            c = rng.uniform(-extent, extent, 3)
            if dimensions == 2:
                c[2] = 0.0
            if len(centres) == 0 or np.all(np.linalg.norm(centres - c, axis=1) >= placed_r + radii[k] + g):
                centres = np.vstack([centres, c])
                placed_r = np.append(placed_r, radii[k])
                break
        else:
            raise InputError(f"layout.count: could place only {k} of {count} spheroids with minimum gap {g:g} "
                             f"in a region of half-width {extent:g} after {RANDOM_ATTEMPTS} tries; "
                             "increase layout.extent or decrease layout.count")
    return _centred([_sp(c, r) for c, r in zip(centres, placed_r, strict=True)])


#: Most characters of a line of a layout file quoted in an error (the path may name any file).
EXCERPT_CHARS = 40


def _excerpt(text: str) -> str:
    """A short quote of (part of) a line for an error message: at most :data:`EXCERPT_CHARS` characters."""
    text = " ".join(str(text).split())
    return repr(text if len(text) <= EXCERPT_CHARS else text[:EXCERPT_CHARS - 3] + "...")


CSV_REQUIRED = ("x", "y", "z")
CSV_OPTIONAL = ("name", "material", "particles")


def read_csv(path: str | Path, length_um: float | None = None, coordinates: str = "simulation",
             cell_volume_um3: float = CELL_VOLUME_UM3, packing_fraction: float = PACKING_FRACTION) -> list[dict]:
    """Read a deposition plan: one spheroid per row, columns ``x,y,z,radius`` or ``x,y,z,cells``.

    Optional columns: ``name``, ``material``, ``particles``.  Lines starting with ``#`` and blank lines are
    skipped.  ``coordinates = "um"`` reads x, y, z and radius in µm (converted with ``length_um``, the
    scenario's µm per simulation length unit); a ``cells`` column always needs ``length_um``.  Any bad row raises
    :class:`InputError` naming the file and line number; so do overlapping spheroids (naming both lines).
    """
    from .io.files import read_text_input  # refuses FIFOs, devices, folders and huge files unread

    path = Path(path)
    text = read_text_input(path, "layout.file", encoding="utf-8-sig")
    if coordinates not in ("simulation", "um"):
        raise InputError(f"layout.coordinates: unknown value {coordinates!r}; allowed: 'simulation', 'um'")
    if coordinates == "um" and not length_um:
        raise InputError("layout.coordinates: 'um' needs [units] length_um to convert µm to simulation lengths")
    rows = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
            if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise InputError(f"{path}: empty deposition plan; expected a header x,y,z,radius (or x,y,z,cells)")
    header_line, header_text = rows[0]
    header = [h.strip().lower() for h in next(csv.reader([header_text]))]
    size_cols = [h for h in header if h in ("radius", "cells")]
    allowed = CSV_REQUIRED + ("radius", "cells") + CSV_OPTIONAL
    unknown = [h for h in header if h not in allowed]
    if unknown or any(c not in header for c in CSV_REQUIRED) or len(size_cols) != 1 or len(set(header)) != len(
            header):
        raise InputError(f"{path}:{header_line}: bad header {_excerpt(header_text)}; expected x,y,z and exactly one "
                         f"of radius, cells (optional: {', '.join(CSV_OPTIONAL)})")
    size_col = size_cols[0]
    if size_col == "cells" and not length_um:
        raise InputError(f"{path}:{header_line}: a cells column needs [units] length_um to turn cell counts "
                         "into radii")
    scale = 1.0 / length_um if coordinates == "um" else 1.0
    out = []
    lines = []
    for line_no, line_text in rows[1:]:
        fields = [f.strip() for f in next(csv.reader([line_text]))]
        if len(fields) != len(header):
            raise InputError(f"{path}:{line_no}: expected {len(header)} fields ({','.join(header)}), got "
                             f"{len(fields)}")
        row = dict(zip(header, fields, strict=True))
        values = {}
        for col in CSV_REQUIRED + (size_col,):
            try:
                v = float(row[col])
            except ValueError:
                raise InputError(f"{path}:{line_no}: {col} = {_excerpt(row[col])} is not a number") from None
            if not math.isfinite(v):
                raise InputError(f"{path}:{line_no}: {col} = {_excerpt(row[col])} is not finite")
            values[col] = v
        if values[size_col] <= 0:
            raise InputError(f"{path}:{line_no}: {size_col} = {_excerpt(row[size_col])}; allowed: a number > 0")
        if size_col == "cells":
            radius = radius_from_cells(values["cells"], cell_volume_um3, packing_fraction) / length_um
        else:
            radius = values["radius"] * scale
        sp = _sp((values["x"] * scale, values["y"] * scale, values["z"] * scale), radius)
        for col in ("name", "material"):
            if len(row.get(col) or "") > 64:
                raise InputError(f"{path}:{line_no}: {col} = {_excerpt(row[col])} is longer than 64 characters")
        if row.get("name"):
            sp["name"] = row["name"]
        if row.get("material"):
            sp["material"] = row["material"]
        if "particles" in row and row["particles"] != "":
            try:
                p = int(row["particles"])
            except ValueError:
                raise InputError(f"{path}:{line_no}: particles = {_excerpt(row['particles'])} is not an integer"
                                 ) from None
            sp["particles"] = p
        out.append(sp)
        lines.append(line_no)
    if not out:
        raise InputError(f"{path}: the deposition plan has a header but no spheroid rows")
    pair_ = first_overlap(out)
    if pair_ is not None:
        i, j, d = pair_
        raise InputError(f"{path}:{lines[j]}: spheroid on line {lines[j]} overlaps the one on line {lines[i]} "
                         f"(centre distance {d:.6g} < sum of radii {out[i]['radius'] + out[j]['radius']:.6g})")
    return out


#: Up to this many spheroids :func:`first_overlap` compares every pair directly; a k-d tree beyond
BRUTE_FORCE_OVERLAP_CHECK = 512


def first_overlap(spheroids: list[dict], tol: float = 1e-9) -> tuple[int, int, float] | None:
    """The first pair ``(i, j, distance)`` with ``i < j`` whose balls overlap (beyond ``tol``), else None."""
    if len(spheroids) < 2:
        return None
    c = np.asarray([s["centre"] for s in spheroids], float)
    r = np.asarray([s["radius"] for s in spheroids], float)
    if len(c) <= BRUTE_FORCE_OVERLAP_CHECK:
        # every pair (a doublet's check need not import scipy.spatial: 1.6 s of a first run)
        pairs = np.column_stack(np.triu_indices(len(c), k=1))
    else:
        from scipy.spatial import cKDTree

        pairs = cKDTree(c).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs) == 0:
        return None
    d = np.linalg.norm(c[pairs[:, 0]] - c[pairs[:, 1]], axis=1)
    bad = d < (r[pairs[:, 0]] + r[pairs[:, 1]]) * (1.0 - tol)
    if not bad.any():
        return None
    k = np.flatnonzero(bad)
    order = np.lexsort((pairs[k, 0], pairs[k, 1]))
    i, j = sorted(pairs[k[order[0]]])
    return int(i), int(j), float(np.linalg.norm(c[i] - c[j]))


# ---- the [layout] scenario table ----------------------------------------------------------------------------
KINDS = ("pair", "triangle", "line", "ring", "hexagonal", "random", "layers", "csv")

COMMON_KEYS = {
    "kind": Key("str", None, "", "Arrangement: " + ", ".join(repr(k) for k in KINDS) + ".", choices=KINDS),
    "material": Key("str", "", "", "Material (a table under [materials]) of every spheroid; required unless "
                    "'materials' is given (or a CSV gives a material column)."),
    "materials": Key("str_list", [], "", "Materials assigned to the spheroids in turn (cycled), e.g. "
                     "[\"solid\", \"fluid\"] for a mixed pair; overrides 'material'."),
    "particles": Key("int", 100, "", "SPH particles per spheroid (paper: about 100).", lo=20),
    "radius": Key("float_or_auto", "auto", "length", "Radius of each spheroid; \"auto\" = from 'cells' (then "
                  "[units] length_um is required).", lo=0.0, lo_open=True),
    "cells": Key("int", 0, "", "Cells per spheroid instead of a radius (0 = not used): radius from "
                 "V = cells x cell_volume_um3 / packing_fraction (10,000 cells -> 118 µm).", lo=0),
    "cell_volume_um3": Key("float", CELL_VOLUME_UM3, "µm³", "Volume of one cell (default: a 9.4 µm sphere).",
                           lo=0.0, lo_open=True),
    "packing_fraction": Key("float", PACKING_FRACTION, "1", "Fraction of a spheroid's volume occupied by cells "
                            "(default: random close packing).", lo=0.0, hi=1.0, lo_open=True),
    "centre": Key("vec3", [0.0, 0.0, 0.0], "length", "Where the arrangement's centroid is placed."),
}

GAP_KEY = Key("float_or_auto", "auto", "length", "Surface gap between neighbouring spheroids; \"auto\" = 0.1 x "
              "radius.", lo=0.0)
COUNT_KEY = Key("int", 2, "", "Number of spheroids.", lo=1)

KIND_KEYS = {
    "pair": {
        "gap": GAP_KEY,
        "distance": Key("float_or_auto", "auto", "length", "Centre-to-centre distance instead of 'gap' "
                        "(\"auto\" = not used).", lo=0.0, lo_open=True),
        "distance_class": Key("str", "", "", "The paper's named distance (§4.1, centre to centre): 'very_close' "
                              "(<= 400 µm: touching plus 'gap'), 'close' (400-700 µm: 550 µm), 'far' (>= 700 µm: "
                              "850 µm); needs [units] length_um.", choices=("", "very_close", "close", "far")),
        "radius2": Key("float_or_auto", "auto", "length", "Radius of the second spheroid (\"auto\" = 'radius', or "
                       "from 'cells2').", lo=0.0, lo_open=True),
        "cells2": Key("int", 0, "", "Cells in the second spheroid (0 = as the first).", lo=0),
    },
    "triangle": {"gap": GAP_KEY},
    "line": {"count": Key("int", 3, "", "Number of spheroids.", lo=1), "gap": GAP_KEY},
    "ring": {"count": Key("int", 6, "", "Number of spheroids (at least 3).", lo=3), "gap": GAP_KEY},
    "hexagonal": {"count": Key("int", 19, "", "Number of spheroids: the sites of a triangular lattice nearest "
                               "the centre (1 + 3k(k+1) gives k complete rings: 7, 19, 37, 61, 91).", lo=1),
                  "gap": GAP_KEY},
    "layers": {"layers": Key("int", 2, "", "Number of stacked hexagonal sheets.", lo=1),
               "count": Key("int", 7, "", "Spheroids per sheet.", lo=1),
               "stacking": Key("str", "close", "", "'close': ABAB close packing; 'aligned': straight above.",
                               choices=("close", "aligned")),
               "gap": GAP_KEY},
    "random": {"count": Key("int", 10, "", "Number of spheroids.", lo=1),
               "gap": Key("float_or_auto", "auto", "length", "Minimum surface gap; \"auto\" = 0.1 x radius.",
                          lo=0.0),
               "extent": Key("float_or_auto", "auto", "length", "Half-width of the square/cube holding the "
                             "centres; \"auto\" = filled to 20 %.", lo=0.0, lo_open=True),
               "dimensions": Key("int", 3, "", "2 (a sheet, z = 0) or 3.", lo=2, hi=3),
               "radius_spread": Key("float", 0.0, "1", "Radii uniform in radius x [1 - spread, 1 + spread].",
                                    lo=0.0, hi=1.0, hi_open=True)},
    "csv": {"file": Key("str", None, "", "CSV deposition plan (relative to the scenario file): header x,y,z,radius "
                        "or x,y,z,cells, optional name, material, particles columns."),
            "coordinates": Key("str", "simulation", "", "Units of x, y, z and radius in the file.",
                               choices=("simulation", "um"))},
}


def layout_keys(kind: str) -> dict[str, Key]:
    """The keys of a ``[layout]`` table of ``kind`` (common keys first)."""
    return {**COMMON_KEYS, **KIND_KEYS[kind]}


def _radius(lay: dict, key_r: str, key_c: str, length_um: float | None, fallback: float | None = None) -> float:
    r, cells = lay[key_r], lay[key_c]
    if r != "auto" and cells:
        raise InputError(f"layout.{key_c}: give {key_r} or {key_c}, not both")
    if r != "auto":
        return float(r)
    if cells:
        if not length_um:
            raise InputError(f"layout.{key_c}: cell counts need [units] length_um (µm per simulation length) to "
                             "give a radius")
        return radius_from_cells(cells, lay["cell_volume_um3"], lay["packing_fraction"]) / length_um
    if fallback is not None:
        return fallback
    raise InputError(f"layout.{key_r}: missing; give radius (simulation lengths) or cells (needs [units])")


def expand_layout(table: Any, seed: int = 1, length_um: float | None = None,
                  base_dir: str | Path | None = None) -> tuple[dict, list[dict]]:
    """Validate a ``[layout]`` table and expand it into raw ``[[spheroids]]`` tables.

    Returns ``(resolved_layout, spheroids)``: the layout with every default filled in (a CSV path made
    absolute), and one dict per spheroid with ``centre``, ``radius``, ``particles``, ``material`` (and ``name``
    where a CSV names it), ready for the scenario's spheroid schema.
    """
    if not isinstance(table, dict):
        raise InputError("layout: expected a table with kind = " + " | ".join(repr(k) for k in KINDS))
    kind = table.get("kind")
    if kind not in KINDS:
        raise InputError(f"layout.kind: {'missing' if kind is None else 'unknown value ' + repr(kind)}; allowed: "
                         + ", ".join(repr(k) for k in KINDS))
    lay = resolve_table("layout", table, layout_keys(kind))
    from .limits import check_layout

    check_layout(lay)  # counts and lengths bounded before anything is generated
    if kind == "csv":
        for key in ("radius", "cells"):
            if lay[key] != COMMON_KEYS[key].default:
                raise InputError(f"layout.{key}: a CSV plan gives each spheroid's size (its radius or cells "
                                 "column); remove this key")
        p = Path(lay["file"]).expanduser()
        if not p.is_absolute():
            p = Path(base_dir or ".").resolve() / p
        lay["file"] = str(p)
        spheroids = read_csv(p, length_um, lay["coordinates"], lay["cell_volume_um3"], lay["packing_fraction"])
    else:
        r = _radius(lay, "radius", "cells", length_um)
        gap = lay.get("gap", "auto")
        if kind == "pair":
            r2 = _radius(lay, "radius2", "cells2", length_um, fallback=r)
            if lay["distance"] != "auto" and (gap != "auto" or lay["distance_class"]):
                raise InputError("layout.distance: give only one of gap, distance, distance_class")
            if lay["distance_class"] not in ("", "very_close") and gap != "auto":
                raise InputError(f"layout.gap: the distance class {lay['distance_class']!r} fixes the centre "
                                 "distance; a gap goes only with 'very_close'")
            if lay["distance_class"]:
                if not length_um:
                    raise InputError("layout.distance_class: named distances are in µm; add [units] length_um")
                g_um = _auto_gap(gap, r, r2) * length_um
                d = class_distance_um(lay["distance_class"], r * length_um, r2 * length_um, g_um) / length_um
                spheroids = pair(r, radius2=r2, distance=d)
            elif lay["distance"] != "auto":
                spheroids = pair(r, radius2=r2, distance=lay["distance"])
            else:
                spheroids = pair(r, gap, radius2=r2)
        elif kind == "triangle":
            spheroids = triangle(r, gap)
        elif kind == "line":
            spheroids = line(lay["count"], r, gap)
        elif kind == "ring":
            spheroids = ring(lay["count"], r, gap)
        elif kind == "hexagonal":
            spheroids = hexagonal(lay["count"], r, gap)
        elif kind == "layers":
            spheroids = layers(lay["layers"], lay["count"], r, gap, lay["stacking"])
        else:
            spheroids = random_layout(lay["count"], r, gap, seed, lay["extent"], lay["dimensions"],
                                      lay["radius_spread"])
    shift = np.asarray(lay["centre"], float)
    mats = lay["materials"] or ([lay["material"]] if lay["material"] else [])
    out = []
    for k, s in enumerate(spheroids):
        t = {"centre": [float(v) for v in np.asarray(s["centre"]) + shift], "radius": s["radius"],
             "particles": s.get("particles", lay["particles"])}
        if "name" in s:
            t["name"] = s["name"]
        mat = s.get("material") or (mats[k % len(mats)] if mats else "")
        if not mat:
            raise InputError("layout.material: missing; name a material table (e.g. material = \"cells\") or give "
                             "materials = [...]")
        t["material"] = mat
        out.append(t)
    return lay, out


def spheroid_cells_to_radius(index: int, table: Any, length_um: float | None) -> Any:
    """An explicit ``[[spheroids]]`` table may give ``cells`` (and optionally ``cell_volume_um3``,
    ``packing_fraction``) instead of ``radius``; return the table with the radius filled in (simulation units)."""
    if not isinstance(table, dict) or "cells" not in table:
        return table
    t = dict(table)
    cells = t.pop("cells")
    v = t.pop("cell_volume_um3", CELL_VOLUME_UM3)
    phi = t.pop("packing_fraction", PACKING_FRACTION)
    if "radius" in t:
        raise InputError(f"spheroids.{index}.cells: give radius or cells, not both")
    if isinstance(cells, bool) or not isinstance(cells, int | float) or not cells > 0:
        raise InputError(f"spheroids.{index}.cells: got {cells!r}; allowed: a positive number of cells")
    if not length_um:
        raise InputError(f"spheroids.{index}.cells: cell counts need [units] length_um to give a radius")
    for name, val in (("cell_volume_um3", v), ("packing_fraction", phi)):
        if isinstance(val, bool) or not isinstance(val, int | float):
            raise InputError(f"spheroids.{index}.{name}: got {val!r}; allowed: a number")
    try:
        t["radius"] = radius_from_cells(cells, float(v), float(phi)) / length_um
    except InputError as exc:
        raise InputError(f"spheroids.{index}.{exc}") from None
    return t


# ---- measuring an arrangement ---------------------------------------------------------------------------------
def contact_length(x: np.ndarray, group: np.ndarray, a: int, b: int, spacing: float,
                   mass: np.ndarray | None = None, reach: float = 1.25) -> float:
    """Neck (contact) length between spheroids ``a`` and ``b`` of a particle state.

    The axis joins the two centres of mass; the contact plane sits halfway between spheroid ``a``'s furthest
    particle toward ``b`` and ``b``'s furthest toward ``a`` (the middle of their overlap, or of the gap).  Pairs
    of particles, one of each spheroid, both within ``spacing`` of that plane and at most ``reach x spacing``
    apart, are in contact; the contact length is twice the largest distance of such a pair's midpoint from the
    axis, or 0 when no pair touches.  A quick engine-side neck length; the fusion class is defined on the
    analysis's 3D measure (:mod:`spherofuse.fusion`, ``spherofuse analyze``), not on this.  On doublets of the
    engine's 100-particle spheroids it agrees within about 0.07 diameters with the neck
    ``2 sqrt(R^2 - (d/2)^2)`` of two spheres of the initial radius R whose centres of mass are d apart.
    """
    from scipy.spatial import cKDTree

    x = np.asarray(x, float)
    ia, ib = np.flatnonzero(group == a), np.flatnonzero(group == b)
    w = np.ones(len(x)) if mass is None else np.asarray(mass, float)
    ca = np.average(x[ia], axis=0, weights=w[ia])
    cb = np.average(x[ib], axis=0, weights=w[ib])
    axis = cb - ca
    norm = np.linalg.norm(axis)
    if norm == 0:
        axis, norm = np.array([1.0, 0.0, 0.0]), 1.0
    axis = axis / norm
    sa, sb = (x[ia] - ca) @ axis, (x[ib] - ca) @ axis
    plane = 0.5 * (sa.max() + sb.min())
    near_a = ia[np.abs(sa - plane) <= spacing]
    near_b = ib[np.abs(sb - plane) <= spacing]
    if len(near_a) == 0 or len(near_b) == 0:
        return 0.0
    pairs = cKDTree(x[near_a]).query_ball_tree(cKDTree(x[near_b]), reach * spacing)
    ii = np.repeat(near_a, [len(p) for p in pairs])
    jj = near_b[np.concatenate([np.asarray(p, int) for p in pairs])] if len(ii) else ii
    if len(ii) == 0:
        return 0.0
    rel = 0.5 * (x[ii] + x[jj]) - ca
    perp = rel - np.outer(rel @ axis, axis)
    return float(2.0 * np.linalg.norm(perp, axis=1).max())


def reference_markdown() -> str:
    """The ``[layout]`` key reference (the end of ``docs/layouts.md``), generated from the tables above."""
    lines = ["## `[layout]` key reference", "",
             "Generated from `src/spherofuse/layouts.py` (`python -m spherofuse.layouts`); a test checks that it is",
             "current.",
             ""]
    for title, table in [("common keys (every kind)", COMMON_KEYS)] + [(f"kind = \"{k}\"", KIND_KEYS[k])
                                                                      for k in KINDS]:
        lines += [f"### {title}", "", *markdown_table(table), ""]
    return "\n".join(lines)


if __name__ == "__main__":
    import sys as _sys

    _sys.stdout.write(reference_markdown())
