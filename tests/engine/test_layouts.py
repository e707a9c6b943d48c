"""Layouts: geometry of every arrangement, the [layout] scenario table, CSV deposition plans, cells -> radius."""

import itertools
import math

import numpy as np
import pytest

from spherofuse import layouts
from spherofuse.errors import InputError
from spherofuse.scenario import Scenario

UNITS = {"length_um": 118.0, "time_h": 1.92, "stress_pa": 1000.0}
TOL = 1e-9  # the generators are exact up to floating-point rounding of sums of a few terms


def centres(sp):
    return np.asarray([s["centre"] for s in sp], float)


def surface_gaps(sp):
    """All pairwise surface gaps (centre distance minus the two radii)."""
    c = centres(sp)
    r = np.asarray([s["radius"] for s in sp])
    return np.array([np.linalg.norm(c[i] - c[j]) - r[i] - r[j] for i, j in itertools.combinations(range(len(sp)),
                                                                                                   2)])


def nearest_gaps(sp):
    c = centres(sp)
    r = np.asarray([s["radius"] for s in sp])
    d = np.linalg.norm(c[:, None] - c[None], axis=2) - r[:, None] - r[None]
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1)


def scenario(layout, units=True, **extra):
    raw = {"materials": {"cells": {}}, "layout": {"material": "cells", **layout}, **extra}
    if units:
        raw["units"] = UNITS
    return Scenario.from_dict(raw)


# ---- generators ---------------------------------------------------------------------------------------------
def test_pair_gap_and_centroid():
    sp = layouts.pair(1.0, 0.3)
    assert len(sp) == 2
    assert surface_gaps(sp)[0] == pytest.approx(0.3, abs=TOL)
    assert np.allclose(centres(sp).mean(axis=0), 0.0)
    sp = layouts.pair(1.0, 0.2, radius2=0.5)
    assert surface_gaps(sp)[0] == pytest.approx(0.2, abs=TOL)
    assert layouts.pair(1.0)[1]["centre"] == [1.05, 0.0, 0.0]  # default gap 0.1 x radius: the default doublet
    with pytest.raises(InputError, match="overlap"):
        layouts.pair(1.0, distance=1.5)


def test_triangle_is_equilateral():
    sp = layouts.triangle(1.0, 0.2)
    assert len(sp) == 3
    assert np.allclose(surface_gaps(sp), 0.2)
    assert np.allclose(centres(sp)[:, 2], 0.0)


@pytest.mark.parametrize("count", [1, 2, 5])
def test_line(count):
    sp = layouts.line(count, 0.5, 0.1)
    assert len(sp) == count
    c = centres(sp)
    assert np.allclose(c[:, 1:], 0.0)
    if count > 1:
        assert np.allclose(np.diff(np.sort(c[:, 0])), 1.1)
        assert surface_gaps(sp).min() == pytest.approx(0.1, abs=TOL)


@pytest.mark.parametrize("count", [3, 6, 12])
def test_ring_neighbours_equally_spaced(count):
    sp = layouts.ring(count, 1.0, 0.25)
    assert len(sp) == count
    c = centres(sp)
    rad = np.linalg.norm(c, axis=1)
    assert np.allclose(rad, rad[0])  # all on one circle about the origin
    assert np.allclose(nearest_gaps(sp), 0.25)
    assert surface_gaps(sp).min() >= 0.25 - TOL
    with pytest.raises(InputError, match=">= 3"):
        layouts.ring(2, 1.0)


@pytest.mark.parametrize("count,rings", [(7, 1), (19, 2), (37, 3)])
def test_hexagonal_sheet_complete_rings(count, rings):
    sp = layouts.hexagonal(count, 1.0, 0.1)
    assert len(sp) == count
    c = centres(sp)
    assert np.allclose(c[:, 2], 0.0)
    assert surface_gaps(sp).min() == pytest.approx(0.1, abs=TOL)
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    neighbours = np.sum(np.abs(d - 2.1) < 1e-9, axis=1)
    # hexagonal close packing: the centre has 6 neighbours; the sheet is 2 * rings + 1 spheroids wide
    assert neighbours.max() == 6
    assert np.isclose(np.linalg.norm(c, axis=1).max(), rings * 2.1)
    assert np.sum(neighbours == 6) == 1 + 3 * (rings - 1) * rings


def test_hexagonal_100_is_compact_and_deterministic():
    a = layouts.hexagonal(100, 1.0, 0.0)
    b = layouts.hexagonal(100, 1.0, 0.0)
    assert a == b and len(a) == 100
    assert surface_gaps(a).min() >= -TOL  # touching allowed, never overlapping
    assert np.allclose(nearest_gaps(a), 0.0, atol=TOL)


@pytest.mark.parametrize("stacking", ["close", "aligned"])
def test_layers(stacking):
    sp = layouts.layers(3, 7, 1.0, 0.2, stacking)
    assert len(sp) == 21
    z = np.unique(np.round(centres(sp)[:, 2], 9))
    assert len(z) == 3
    assert surface_gaps(sp).min() == pytest.approx(0.2, abs=1e-9)
    # in close packing the layer spacing is sqrt(2/3) x (2r + gap), so neighbours across layers are gap apart
    expect = math.sqrt(2 / 3) * 2.2 if stacking == "close" else 2.2
    assert np.allclose(np.diff(z), expect)


@pytest.mark.parametrize("dims", [2, 3])
def test_random_min_gap_seeded(dims):
    a = layouts.random_layout(25, 1.0, 0.3, seed=7, dimensions=dims, radius_spread=0.2)
    b = layouts.random_layout(25, 1.0, 0.3, seed=7, dimensions=dims, radius_spread=0.2)
    c = layouts.random_layout(25, 1.0, 0.3, seed=8, dimensions=dims, radius_spread=0.2)
    assert a == b and a != c
    assert len(a) == 25
    assert surface_gaps(a).min() >= 0.3 - TOL
    r = np.array([s["radius"] for s in a])
    assert r.min() >= 0.8 - TOL and r.max() <= 1.2 + TOL
    if dims == 2:
        assert np.allclose(centres(a)[:, 2], 0.0)


def test_random_too_crowded_is_input_error():
    with pytest.raises(InputError, match="could place only"):
        layouts.random_layout(50, 1.0, 0.1, extent=2.0, dimensions=2)


# ---- cells -> radius ----------------------------------------------------------------------------------------
def test_radius_from_cells_in_the_papers_range():
    # §4.1 volumes 4.2e6-3.4e7 µm^3 (errata: radii 100-200 µm) for 10,000-30,000 cells
    for cells in (10_000, 20_000, 30_000):
        r = layouts.radius_from_cells(cells)
        v = 4 / 3 * math.pi * r**3
        assert 4.2e6 <= v <= 3.4e7 and 100 <= r <= 200
        assert v == pytest.approx(cells * layouts.CELL_VOLUME_UM3 / layouts.PACKING_FRACTION, rel=1e-12)
        assert layouts.cells_from_radius(r) == pytest.approx(cells, rel=1e-12)
    assert layouts.radius_from_cells(10_000) == pytest.approx(117.958, abs=1e-3)
    assert layouts.radius_from_cells(80_000) == pytest.approx(2 * layouts.radius_from_cells(10_000), rel=1e-12)
    with pytest.raises(InputError):
        layouts.radius_from_cells(0)


def test_layout_cells_need_units_and_convert():
    sc = scenario({"kind": "pair", "cells": 30_000, "cells2": 10_000})
    r = [s["radius"] for s in sc.spheroids]
    assert r[0] == pytest.approx(layouts.radius_from_cells(30_000) / 118.0)
    assert r[1] == pytest.approx(layouts.radius_from_cells(10_000) / 118.0)
    with pytest.raises(InputError, match=r"layout\.cells: .*length_um"):
        scenario({"kind": "pair", "cells": 10_000}, units=False)
    with pytest.raises(InputError, match="not both"):
        scenario({"kind": "pair", "cells": 10_000, "radius": 1.0})


def test_explicit_spheroid_by_cells():
    raw = {"units": UNITS, "materials": {"cells": {}},
           "spheroids": [{"centre": [-2, 0, 0], "cells": 20_000, "material": "cells"},
                         {"centre": [2, 0, 0], "radius": 1.0, "material": "cells"}]}
    sc = Scenario.from_dict(raw)
    assert sc.spheroids[0]["radius"] == pytest.approx(layouts.radius_from_cells(20_000) / 118.0)
    raw["spheroids"][0]["cells"] = -5
    with pytest.raises(InputError, match=r"spheroids\.0\.cells"):
        Scenario.from_dict(raw)


# ---- named distances -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("name,cells", [("very_close", 10_000), ("very_close", 30_000), ("close", 20_000),
                                        ("far", 10_000)])
def test_distance_classes_centre_to_centre(name, cells):
    sc = scenario({"kind": "pair", "cells": cells, "distance_class": name})
    c = centres(sc.spheroids)
    d_um = np.linalg.norm(c[0] - c[1]) * UNITS["length_um"]
    assert layouts.distance_class_of(d_um) == name
    assert surface_gaps(sc.spheroids).min() > 0


def test_very_close_impossible_for_huge_spheroids():
    with pytest.raises(InputError, match="400"):
        scenario({"kind": "pair", "cells": 80_000, "distance_class": "very_close"})
    with pytest.raises(InputError, match="length_um"):
        scenario({"kind": "pair", "radius": 1.0, "distance_class": "close"}, units=False)


# ---- the [layout] table in a scenario --------------------------------------------------------------------------
@pytest.mark.parametrize("layout,count", [
    ({"kind": "pair"}, 2), ({"kind": "triangle"}, 3), ({"kind": "line", "count": 4}, 4),
    ({"kind": "ring", "count": 8}, 8), ({"kind": "hexagonal", "count": 19}, 19),
    ({"kind": "layers", "layers": 2, "count": 7}, 14), ({"kind": "random", "count": 9, "dimensions": 2}, 9)])
def test_scenario_layout_counts_roundtrip(layout, count):
    sc = scenario({**layout, "radius": 0.8, "particles": 60, "centre": [1.0, 2.0, 3.0]})
    assert len(sc.spheroids) == count
    assert all(s["particles"] == 60 and s["radius"] == 0.8 and s["material"] == "cells" for s in sc.spheroids)
    assert np.allclose(centres(sc.spheroids).mean(axis=0), [1.0, 2.0, 3.0])
    assert surface_gaps(sc.spheroids).min() >= -TOL if count > 1 else True
    again = Scenario.from_toml_string(sc.to_toml())  # the resolved file holds layout and spheroids, which agree
    assert again.data == sc.data


def test_overrides_regenerate_the_layout():
    sc = scenario({"kind": "hexagonal", "count": 7, "radius": 1.0})
    sc2 = sc.with_overrides({"layout.gap": 0.5, "layout.count": 19})
    assert len(sc2.spheroids) == 19 and nearest_gaps(sc2.spheroids).min() == pytest.approx(0.5)
    sc3 = sc.with_overrides({"spheroids.0.radius": 0.5})  # overriding a spheroid drops the layout
    assert "layout" not in sc3.data and sc3.spheroids[0]["radius"] == 0.5


def test_mixed_materials_cycle():
    raw = {"materials": {"a": {}, "b": {}}, "layout": {"kind": "line", "count": 3, "radius": 1.0,
                                                       "materials": ["a", "b"]}}
    assert [s["material"] for s in Scenario.from_dict(raw).spheroids] == ["a", "b", "a"]


def test_layout_errors_name_the_key():
    with pytest.raises(InputError, match=r"layout\.kind: unknown value 'blob'"):
        scenario({"kind": "blob"})
    with pytest.raises(InputError, match=r"layout\.count: unknown key.*allowed keys"):
        scenario({"kind": "pair", "count": 3, "radius": 1.0})
    with pytest.raises(InputError, match=r"layout\.material: missing"):
        Scenario.from_dict({"materials": {"cells": {}}, "layout": {"kind": "pair", "radius": 1.0}})
    with pytest.raises(InputError, match="unknown material"):
        scenario({"kind": "pair", "radius": 1.0, "material": "nope"})
    with pytest.raises(InputError, match=r"layout\.gap"):
        scenario({"kind": "ring", "radius": 1.0, "gap": -0.1})
    with pytest.raises(InputError, match="not both"):
        sc = scenario({"kind": "pair", "radius": 1.0})
        raw = sc.to_dict()
        raw["layout"]["gap"] = 0.7  # stale spheroids beside a changed layout
        Scenario.from_dict(raw)


def test_explicit_overlap_names_the_spheroids():
    raw = {"materials": {"cells": {}}, "spheroids": [
        {"name": "left", "centre": [0, 0, 0], "radius": 1.0, "material": "cells"},
        {"name": "right", "centre": [1.5, 0, 0], "radius": 1.0, "material": "cells"}]}
    with pytest.raises(InputError, match=r"spheroid 1 \(right\) overlaps spheroid 0 \(left\)"):
        Scenario.from_dict(raw)
    raw["spheroids"][1]["centre"] = [2.0, 0, 0]  # touching is allowed
    assert len(Scenario.from_dict(raw).spheroids) == 2


# ---- CSV deposition plans -------------------------------------------------------------------------------------
def write(tmp_path, text, name="plan.csv"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_csv_radius_relative_to_scenario_file(tmp_path):
    write(tmp_path, "# printed plan\nx,y,z,radius,name\n0,0,0,1.0,a\n\n2.5,0,0,1.2,b\n0,3,0,0.9,c\n")
    (tmp_path / "s.toml").write_text('[materials.cells]\n[layout]\nkind = "csv"\nfile = "plan.csv"\n'
                                     'material = "cells"\nparticles = 40\n', encoding="utf-8")
    sc = Scenario.from_toml(tmp_path / "s.toml")
    assert [s["name"] for s in sc.spheroids] == ["a", "b", "c"]
    assert [s["radius"] for s in sc.spheroids] == [1.0, 1.2, 0.9]
    assert sc.spheroids[2]["centre"] == [0.0, 3.0, 0.0]
    assert sc.data["layout"]["file"] == str(tmp_path / "plan.csv")
    assert Scenario.from_toml_string(sc.to_toml()).data == sc.data
    with pytest.raises(InputError, match=r"layout\.radius: a CSV plan gives"):
        Scenario.from_dict({"materials": {"cells": {}}, "layout": {"kind": "csv", "file": str(tmp_path / "plan.csv"),
                                                                   "material": "cells", "radius": 1.0}})


def test_csv_cells_in_um(tmp_path):
    p = write(tmp_path, "x,y,z,cells,material,particles\n-150,0,0,10000,a,30\n150,0,0,20000,b,50\n")
    sp = layouts.read_csv(p, length_um=100.0, coordinates="um")
    assert sp[0]["centre"] == [-1.5, 0.0, 0.0]
    assert sp[1]["radius"] == pytest.approx(layouts.radius_from_cells(20_000) / 100.0)
    assert (sp[0]["material"], sp[1]["particles"]) == ("a", 50)
    with pytest.raises(InputError, match="length_um"):
        layouts.read_csv(p)


@pytest.mark.parametrize("text,line,what", [
    ("x,y,z,radius\n0,0,0,1\n3,0,zero,1\n", 3, "z = 'zero' is not a number"),
    ("x,y,z,radius\n0,0,0,1\n\n# c\n3,0,0\n", 5, "expected 4 fields"),
    ("x,y,z,radius\n0,0,0,-1\n", 2, "radius = '-1'"),
    ("x,y,z,radius\n0,0,0,1\n1.5,0,0,1\n", 3, "overlaps the one on line 2"),
    ("x,y,radius\n0,0,1\n", 1, "bad header"),
    ("x,y,z,radius,cells\n0,0,0,1,10\n", 1, "bad header"),
    ("x,y,z,radius,particles\n0,0,0,1,many\n", 2, "particles = 'many'"),
    ("x,y,z,radius\n0,0,0,nan\n", 2, "not finite"),
])
def test_csv_bad_rows_name_file_and_line(tmp_path, text, line, what):
    p = write(tmp_path, text)
    with pytest.raises(InputError) as err:
        layouts.read_csv(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}:{line}: ") and what in msg


def test_csv_missing_and_empty(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        layouts.read_csv(tmp_path / "none.csv")
    with pytest.raises(InputError, match="no spheroid rows"):
        layouts.read_csv(write(tmp_path, "x,y,z,radius\n"))


# ---- contact length ---------------------------------------------------------------------------------------------
def test_contact_length_of_ideal_doublets():
    """Two unit balls of points with centres d apart: the neck is 2 sqrt(1 - (d/2)^2) wide (truncated spheres)."""
    g = np.linspace(-1, 1, 41)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    ball = pts[np.linalg.norm(pts, axis=1) <= 1.0]
    h = g[1] - g[0]
    for d in (1.2, 1.6):
        a = ball[ball[:, 0] <= d / 2 + 1e-9]  # truncated at the contact plane x = d/2
        b = ball + [d, 0, 0]
        b = b[b[:, 0] > d / 2 + 1e-9]
        x = np.vstack([a, b])
        grp = np.r_[np.zeros(len(a), int), np.ones(len(b), int)]
        expect = 2 * math.sqrt(1 - (d / 2) ** 2)
        # the contact pairs straddle the plane by up to one lattice spacing h on each side, where the truncated
        # balls are up to ~h wider: within 2 spacings
        assert abs(layouts.contact_length(x, grp, 0, 1, h) - expect) < 2 * h
    far = np.vstack([ball, ball + [2.5, 0, 0]])
    assert layouts.contact_length(far, np.r_[np.zeros(len(ball)), np.ones(len(ball))], 0, 1, h) == 0.0


def test_docs_key_reference_is_current():
    from pathlib import Path

    page = (Path(__file__).resolve().parents[2] / "docs" / "layouts.md").read_text(encoding="utf-8")
    assert page.endswith(layouts.reference_markdown()), \
        "regenerate the end of docs/layouts.md with: python -m spherofuse.layouts"


@pytest.mark.parametrize("seed", range(12))
def test_first_overlap_direct_and_k_d_tree_agree(seed, monkeypatch):
    """The all-pairs check of small layouts reports the pair the k-d tree branch reports (first by j, then i)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 60))
    sp = [{"centre": list(rng.uniform(0, 6, 3)), "radius": float(rng.uniform(0.2, 1.0))} for _ in range(n)]
    direct = layouts.first_overlap(sp)
    monkeypatch.setattr(layouts, "BRUTE_FORCE_OVERLAP_CHECK", 0)
    assert layouts.first_overlap(sp) == direct
    apart = [{"centre": [3.0 * k, 0.0, 0.0], "radius": 1.0} for k in range(5)]   # gaps of 1: no overlap
    touching = apart + [{"centre": [13.5, 0.0, 0.0], "radius": 1.0}]             # 1.5 from the last: overlap
    assert layouts.first_overlap(apart) is None
    assert layouts.first_overlap(touching)[:2] == (4, 5)
