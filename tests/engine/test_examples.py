"""Every example scenario validates and runs; the doublet is the default; the solid table rows keep their class."""

import csv
import re
from pathlib import Path

import numpy as np
import pytest

from spherofuse.analysis.shape3d import measure_pair
from spherofuse.geometry import nearest_spacing
from spherofuse.layouts import contact_length
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FILES = sorted(EXAMPLES.glob("*.toml"))


def test_there_are_examples_for_every_reported_simulation():
    names = {f.stem for f in FILES}
    for fig in ("fig04", "fig05", "fig06", "fig07", "fig08a", "fig08b", "fig10a", "fig10b", "fig12a"):
        assert any(n.startswith(fig) for n in names), fig
    rows = [n for n in names if n.startswith("table")]
    assert len([n for n in rows if n.startswith("table2")]) == 4  # figures 14(a,b), 15(a,b)
    assert len([n for n in rows if n.startswith("table3")]) == 3  # figures 16, 17(a,b)
    assert len([n for n in rows if n.startswith("table4")]) == 4  # figures 18(a,b), 19(a,b)
    assert {"doublet", "hexagonal_sheet", "ring"} <= names


def test_readme_lists_every_example():
    readme = (EXAMPLES / "README.md").read_text(encoding="utf-8")
    for f in FILES:
        assert f.name in readme, f.name


def test_doublet_is_the_default():
    assert Scenario.from_toml(EXAMPLES / "doublet.toml").data == Scenario.default().data


def test_hexagonal_sheet_has_at_least_19():
    assert len(Scenario.from_toml(EXAMPLES / "hexagonal_sheet.toml").spheroids) >= 19


@pytest.mark.parametrize("path", FILES, ids=[f.stem for f in FILES])
def test_example_runs_a_few_steps(path, tmp_path):
    overrides = {"solver.frames": 2, "solver.steps_per_frame": 2}
    if any(m["model"] == "tissue" for m in Scenario.from_toml(path).materials.values()):
        overrides["tissue.duration"] = 1e-3  # a tissue run chooses its own step: shorten its duration instead
    sc = Scenario.from_toml(path).with_overrides(overrides)
    out = Simulation(sc).run(tmp_path / path.stem, progress=False)
    with (out / "metrics.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["frame"]) for r in rows] == [0, 1, 2]
    assert all(np.isfinite(float(r["kinetic_energy"])) for r in rows)
    assert (out / "trajectory.h5").is_file() and (out / "scenario.toml").is_file()


#: rows whose measured class differs from their name at 100 particles per spheroid, with the reason in
#: examples/README.md (none today: 19(a) and 19(b) were medium until their adhesion was set, see their files)
MEASURED_OTHERWISE: dict[str, str] = {}

SOLID_ROWS = [f for f in FILES if f.stem.startswith("table")
              and all(m["model"] == "solid" for m in Scenario.from_toml(f).materials.values())]


@pytest.mark.parametrize("path", SOLID_ROWS, ids=[f.stem for f in SOLID_ROWS])
def test_solid_table_rows_show_their_fusion_class(path):
    """A full run (500 frames of 200 particles, a few seconds) ends in the class the file is named for.

    The fluid rows (slower) are measured in examples/README.md.
    """
    sc = Scenario.from_toml(path)
    sim = Simulation(sc)
    for _ in range(sc.solver["frames"]):
        sim.advance_frame()
    # the one fusion classification (spherofuse.fusion): sin^2(theta) of the 3D neck, as `analyze` measures it
    spacing = float(np.median(nearest_spacing(sim.x0)))
    m = measure_pair(sim.x, sim.spheroid, 0.5 * spacing, spacing=spacing)
    named = path.stem.rsplit("_", 1)[-1]
    assert m["fusion_class"] == MEASURED_OTHERWISE.get(path.stem, named), m["sin2_theta"]
    diameter = sc.spheroids[0]["radius"] + sc.spheroids[1]["radius"]
    assert contact_length(sim.x, sim.spheroid, 0, 1, sim.spacing, sim.m) / diameter > 0.25  # they touch


TISSUE_EXAMPLES = {"sintering_doublet": None, "tissue_ring": "ring", "tissue_line": "line",
                   "tissue_hexagonal_sheet": "hexagonal"}


@pytest.mark.parametrize("stem", sorted(TISSUE_EXAMPLES))
def test_tissue_examples_are_touching_tissue_in_hours(stem):
    """Issue 12 item 4: one material `tissue` given by its surface_tension and viscosity lines, [units]
    length_um (hours derived), the doublet run to at least 10 τ, the spheroids touching (a tissue fuses by
    itself alone)."""
    path = EXAMPLES / f"{stem}.toml"
    text = path.read_text(encoding="utf-8")
    assert re.search(r"^surface_tension = ", text, re.M) and re.search(r"^viscosity = ", text, re.M)
    sc = Scenario.from_toml(path)
    assert {s["material"] for s in sc.spheroids} == {"tissue"} and sc.materials["tissue"]["model"] == "tissue"
    assert sc.units["length_um"] > 0 and sc.units["time_h"] > 0
    kind = TISSUE_EXAMPLES[stem]
    assert sc.data["tissue"]["duration"] >= (10.0 if kind is None else 5.0)  # the doublet: >= 10 τ (issue)
    if kind is None:
        a, b = sc.spheroids
        assert a["radius"] == b["radius"]
        gap = np.linalg.norm(np.subtract(a["centre"], b["centre"])) - a["radius"] - b["radius"]
    else:
        assert sc.data["layout"]["kind"] == kind
        gap = sc.data["layout"]["gap"]
    assert gap == pytest.approx(0.0, abs=1e-12)
    assert len(sc.spheroids) >= {None: 2, "ring": 6, "line": 4, "hexagonal": 19}[kind]
