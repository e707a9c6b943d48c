"""``spherofuse report``: the page's content and embedded data (always run; the browser test is separate)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.io import load_trajectory
from spherofuse.viz.report import dequantise, quantise, scenario_rows, write_report


def embedded(path):
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="sf-data">(.*?)</script>', text, re.S)
    assert m, "no embedded data"
    return text, json.loads(m.group(1))


@pytest.fixture(scope="module")
def report(viz_run, tmp_path_factory):
    import shutil

    import pandas as pd

    run = tmp_path_factory.mktemp("rep_run") / "run"  # a copy: the tables added here stay out of viz_run
    shutil.copytree(viz_run, run)
    # tables another part of the tool writes: morphology.csv and surface_metrics.csv
    frames = np.arange(12)
    pd.DataFrame(
        {
            "frame": frames,
            "time": frames * 0.1,
            "time_h": frames * 0.005,
            "doublet_length": 4 - 0.1 * frames,
            "silhouette_doublet_length": 4 - 0.09 * frames,
            "sin2_theta": frames / 20,
            "fusion_class": ["none"] * 6 + ["low"] * 6,
        }
    ).to_csv(run / "morphology.csv", index=False)
    pd.DataFrame(
        {
            "frame": frames[::4],
            "time": frames[::4] * 0.1,
            "volume_total": [8.4, 8.3, 8.3],
            "volume_0": [4.2, 4.1, 4.1],
            "volume_1": [4.2, 4.2, 4.2],
        }
    ).to_csv(run / "surface_metrics.csv", index=False)
    out = tmp_path_factory.mktemp("rep") / "report.html"
    write_report(run, out)
    return out


def test_report_is_self_contained(report):
    text, _ = embedded(report)
    # no resource is fetched: no external script, style, image, font or frame
    assert not re.search(r'<(script|link|img|iframe)[^>]+(src|href)="?(https?:)?//', text, re.I)
    assert "@import" not in text and "url(http" not in text
    assert "fetch(" in text  # (the live-mode code path, unused offline)
    assert "window.SF_LIVE" not in text.split("<script>")[0]


def test_report_embeds_every_frame_exactly(report, viz_run):
    _, data = embedded(report)
    traj = load_trajectory(viz_run)
    p = data["particles"]
    assert p["frames"] == list(range(12)) and p["n"] == traj.n_particles
    pos = dequantise(p["positions"], 3).reshape(12, traj.n_particles, 3)
    span = traj.positions.max(axis=(0, 1)) - traj.positions.min(axis=(0, 1))
    # uint16 quantisation: error at most half a step of the range per axis
    assert np.all(np.abs(pos - traj.positions) <= span / 65535 / 2 + 1e-9)
    assert set(p["fields"]) == {"velocity", "density", "stress_norm", "plastic_strain", "volume_ratio"}
    dens = dequantise(p["fields"]["density"]).reshape(12, -1)
    assert np.allclose(dens, traj.fields["density"], atol=(np.ptp(traj.fields["density"]) / 65535))
    assert p["labels"][0] == "t = 0.00 h" and data["length"] == {"factor": 200.0, "unit": "µm"}
    assert p["spheroid"] == traj.spheroid.tolist()


def test_report_meshes_and_budget(report, viz_run, tmp_path):
    _, data = embedded(report)
    m = data["meshes"]
    assert m["frames"] == [0, 4, 8] and data["start"]["surfaces"] is True
    part = m["items"][0]["parts"][0]
    assert part["spheroid"] == 0 and part["n_faces"] == 1280  # icosphere, 3 subdivisions
    v = dequantise(part["vertices"], 3).reshape(-1, 3)
    assert np.allclose(np.linalg.norm(v - v.mean(axis=0), axis=1), 1.0, atol=2e-3)
    small = write_report(viz_run, tmp_path / "small.html", max_mesh_mb=0.12)
    _, d2 = embedded(small)
    assert 1 <= len(d2["meshes"]["frames"]) < 3 and d2["meshes"]["bytes"] <= 0.12e6
    none = write_report(viz_run, tmp_path / "none.html", max_mesh_mb=0, max_frames=5)
    _, d3 = embedded(none)
    assert d3["meshes"] is None and d3["particles"]["frames"] == [0, 3, 6, 8, 11]


def test_report_tables_and_plots(report):
    _, data = embedded(report)
    tables = {t["name"]: t for t in data["tables"]}
    assert set(tables) == {"metrics.csv", "morphology.csv", "surface_metrics.csv"}
    met = tables["metrics.csv"]
    assert met["xlabel"] == "time (h)" and met["frame"] == list(range(12))
    titles = [p["title"] for p in met["plots"]]
    assert titles == ["com_distance_0_1", "kinetic_energy", "mean_density", "max_abs_J_minus_1"]
    sm = {p["title"]: p for p in tables["surface_metrics.csv"]["plots"]}
    assert [s["name"] for s in sm["volume"]["series"]] == ["volume_0", "volume_1"]  # grouped per spheroid
    morph = {p["title"]: p for p in tables["morphology.csv"]["plots"]}
    # the 3D measure and its silhouette twin share a plot; fusion classes become ordinal codes 0..3
    fc = "fusion_class (0 none, 1 low, 2 medium, 3 complete)"
    assert list(morph) == ["doublet_length", "sin2_theta", fc]
    assert [s["name"] for s in morph["doublet_length"]["series"]] == ["3D", "silhouette"]
    assert morph[fc]["series"][0]["y"] == [0.0] * 6 + [1.0] * 6


def test_report_scenario_and_provenance(report):
    text, _ = embedded(report)
    for needle in (
        "materials.cells.young_modulus",
        "spheroids[1].radius",
        "git_commit",
        "seed",
        "numpy",
        "200 µm",
        "run.log",
        "spherofuse report: run",
    ):
        assert needle in text, needle
    assert scenario_rows("a = 1\n[b]\nc = [1, 2]\n[[d]]\ne = 'x'\n") == [
        ("a", "1"),
        ("b.c", "[1, 2]"),
        ("d[0].e", "x"),
    ]
    assert "not valid TOML" in scenario_rows("= broken")[0][1]


def test_quantise_roundtrip_and_constant():
    a = np.linspace(-3, 5, 1000)
    assert np.abs(dequantise(quantise(a)) - a).max() <= 8 / 65535 / 2 + 1e-12
    c = np.full(10, 2.5)
    assert np.allclose(dequantise(quantise(c)), 2.5)


def test_report_refuses_existing_and_bad_input(report, viz_run, viz_empty_run, tmp_path, capsys):
    with pytest.raises(InputError, match="force"):
        write_report(viz_run, report)
    for args, match in (
        ([str(viz_run), "--field", "pressure"], "allowed: spheroid, velocity"),
        ([str(viz_run), "--camera", "iso"], "allowed: side, top, front, oblique, orbit"),
        ([str(viz_empty_run)], "holds no frames"),
        ([str(tmp_path)], "holds no trajectory.h5"),
    ):
        assert main(["report", *args, "--out", str(tmp_path / "r.html"), "-q"]) == 2
        err = capsys.readouterr().err
        assert match in err and err.count("\n") == 1
    assert not (tmp_path / "r.html").exists()
    assert main(["report", str(viz_run), "--out", str(tmp_path / "ok.html"), "--max-frames", "3"]) == 0
    assert "ok.html" in capsys.readouterr().out


def test_payload_frames_fit_the_size_budget(viz_run):
    from spherofuse.viz.report import build_payload
    from spherofuse.viz.scene import RunData

    with RunData(viz_run) as run:
        # 176 particles x (3 coordinates + 5 fields) x 2 bytes x 4/3 = 3755 bytes per frame: 5 frames in 20 kB
        p = build_payload(run, max_particle_mb=0.02, max_mesh_mb=0)
        assert p["particles"]["frames"] == [0, 3, 6, 8, 11]
        assert len(build_payload(run, max_mesh_mb=0)["particles"]["frames"]) == 12


def test_embedded_meshes_are_decimated(tmp_path):
    """A fine surface (20,480 triangles) is embedded with at most MAX_EMBEDDED_FACES, still closed."""
    import trimesh

    from spherofuse.surface.mesh import Mesh, check_watertight, volume_area
    from spherofuse.viz.report import MAX_EMBEDDED_FACES, mesh_payload
    from spherofuse.viz.scene import MeshSet

    sphere = trimesh.creation.icosphere(subdivisions=5)
    assert len(sphere.faces) > 4 * MAX_EMBEDDED_FACES
    path = tmp_path / "construct_00000.ply"
    sphere.export(path)

    class Run:
        meshes = {0: MeshSet(path, {})}

        def positions(self, frame):
            return np.asarray(sphere.vertices[::50], np.float64)

    payload = mesh_payload(Run(), [0], 8e6)
    part = payload["items"][0]["parts"][0]
    assert 0.8 * MAX_EMBEDDED_FACES <= part["n_faces"] <= MAX_EMBEDDED_FACES
    verts = dequantise(part["vertices"], 3).reshape(-1, 3)
    faces = dequantise(part["faces"]).astype(np.int64).reshape(-1, 3)
    small = Mesh(verts, faces)
    assert check_watertight(small)
    assert abs(volume_area(small)[0] / sphere.volume - 1) < 0.01          # the shape is kept


def test_report_plots_the_fused_body(tmp_path):
    """A real run's metrics.csv carries the fused body's volume ratio and overlap fraction; the page plots both."""
    from spherofuse.scenario import Scenario
    from spherofuse.simulation import Simulation
    from spherofuse.viz.report import read_tables

    sc = Scenario.default().with_overrides({"solver.frames": 2, "solver.steps_per_frame": 2})
    run = Simulation(sc).run(tmp_path / "run", progress=False)
    met = {t["name"]: t for t in read_tables(run)}["metrics.csv"]
    plots = {p["title"]: p for p in met["plots"]}
    for col in ("body_volume_ratio", "overlap_fraction"):
        assert col in plots, list(plots)
        y = plots[col]["series"][0]["y"]
        assert len(y) == 3 and all(v is not None and np.isfinite(v) for v in y)
    assert plots["body_volume_ratio"]["series"][0]["y"][0] == pytest.approx(1.0, abs=0.02)
