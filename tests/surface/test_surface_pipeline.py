"""The mesh pipeline and the ``spherofuse mesh`` verb: outputs, metrics, exports, bad input."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from surface_synth import doublet_run, lattice_ball, write_trajectory

from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.surface import reconstruct
from spherofuse.surface.mesh import Mesh, check_watertight, volume_area

PHYSICAL = {"system": "physical", "length_um": 100.0, "time_h": 2.0, "stress_pa": 50.0}


@pytest.fixture(scope="module")
def meshed_run(tmp_path_factory):
    run = doublet_run(tmp_path_factory.mktemp("run") / "run", n_frames=6, units=PHYSICAL)
    result = reconstruct(run, method="advect", spacing=0.1, frames="0:6:5", formats=("obj", "ply", "vtk"),
                         per_spheroid=True)
    return run, result


def test_layout_and_metrics(meshed_run):
    run, result = meshed_run
    surf = run / "surfaces"
    for f in (0, 5):
        for stem in ("construct", "spheroid0", "spheroid1"):
            for ext in ("obj", "ply"):
                assert (surf / f"{stem}_{f:05d}.{ext}").is_file()
        assert (surf / f"surfaces_{f:05d}.vtp").is_file()
        assert (surf / f"particles_{f:05d}.vtp").is_file()
    assert not (surf / "construct_00001.obj").exists()          # only the selected frames are written
    assert (surf / "surfaces.pvd").is_file() and (surf / "particles.pvd").is_file()
    assert not list(run.glob(".surface*"))                      # no temporary leftovers
    m = pd.read_csv(run / "surface_metrics.csv")
    head = ["frame", "time", "volume", "area", "n_bodies", "watertight", "volume_0", "area_0", "volume_1",
            "area_1"]
    assert list(m.columns[:10]) == head
    for col in ("volume_um3", "area_um2", "volume_0_um3", "area_1_um2", "time_h"):
        assert col in m.columns
    assert list(m["frame"]) == [0, 5]
    assert m["watertight"].all()
    # frame 0: two exact spheres of radius 1, 0.1 apart -> two bodies; volume within 1 % (h = R/10 here)
    assert m.loc[0, "n_bodies"] == 2
    assert abs(m.loc[0, "volume_0"] / (4 / 3 * np.pi) - 1) < 0.01
    assert np.isclose(m.loc[0, "volume_um3"], m.loc[0, "volume"] * 100.0 ** 3)
    assert np.isclose(m.loc[0, "area_0_um2"], m.loc[0, "area_0"] * 100.0 ** 2)
    # after 5 frames each ball moved 0.1 towards the other: the surfaces touch, one body
    assert m.loc[1, "n_bodies"] == 1
    params = json.loads((surf / "parameters.json").read_text())
    assert params["method"] == "advect" and params["spacing"] == 0.1


def _trimesh(path) -> Mesh:
    import trimesh

    tm = trimesh.load(str(path), process=False)
    return Mesh(np.asarray(tm.vertices, np.float64), np.asarray(tm.faces, np.int64))


def test_obj_and_ply_open_in_trimesh(meshed_run):
    """What Blender users get: trimesh reads both files to the same closed mesh with the measured volume."""
    run, _ = meshed_run
    surf = run / "surfaces"
    obj = _trimesh(surf / "spheroid0_00000.obj")
    ply = _trimesh(surf / "spheroid0_00000.ply")
    assert obj.faces.shape == ply.faces.shape and np.array_equal(obj.faces, ply.faces)
    assert np.allclose(obj.vertices, ply.vertices, atol=1e-5)
    assert check_watertight(obj) and check_watertight(ply)
    m = pd.read_csv(run / "surface_metrics.csv")
    assert np.isclose(volume_area(obj)[0], m.loc[0, "volume_0"], rtol=1e-5)
    construct = _trimesh(surf / "construct_00005.ply")
    assert np.isclose(volume_area(construct)[0], m.loc[1, "volume"], rtol=1e-5)
    assert b"frame 5" in (surf / "construct_00005.ply").read_bytes()[:400]      # the header's comment


def _vtk_array(data, name):
    from vtk.util.numpy_support import vtk_to_numpy

    return vtk_to_numpy(data.GetArray(name))


def test_vtk_series_opens_in_vtk_readers(meshed_run):
    """What ParaView users get: VTK's own XML PolyData and .pvd readers open every file of the series."""
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    run, _ = meshed_run
    surf = run / "surfaces"
    m = pd.read_csv(run / "surface_metrics.csv")
    reader = vtk.vtkXMLPolyDataReader()
    reader.SetFileName(str(surf / "construct_00005.vtp"))
    reader.Update()
    poly = reader.GetOutput()
    assert poly.GetNumberOfPolys() > 0 and poly.GetNumberOfPoints() > 0
    cells = vtk_to_numpy(poly.GetPolys().GetConnectivityArray()).reshape(-1, 3)
    points = vtk_to_numpy(poly.GetPoints().GetData())
    assert np.isclose(volume_area(points, cells)[0], m.loc[1, "volume"], rtol=1e-4)

    reader.SetFileName(str(surf / "surfaces_00000.vtp"))
    reader.Update()
    spheroid = _vtk_array(reader.GetOutput().GetCellData(), "spheroid")
    assert set(np.unique(spheroid)) == {0, 1} and len(spheroid) == reader.GetOutput().GetNumberOfPolys()

    reader.SetFileName(str(surf / "particles_00005.vtp"))
    reader.Update()
    parts = reader.GetOutput()
    assert parts.GetNumberOfVerts() == parts.GetNumberOfPoints() > 0
    density = _vtk_array(parts.GetPointData(), "density")
    assert np.all(density == 5.0)                               # the synthetic field holds the frame index
    assert _vtk_array(parts.GetPointData(), "velocity").shape == (parts.GetNumberOfPoints(), 3)

    # ParaView opens the numbered PLY series with VTK's PLY reader
    ply = vtk.vtkPLYReader()
    ply.SetFileName(str(surf / "construct_00005.ply"))
    ply.Update()
    out = ply.GetOutput()
    cells = vtk_to_numpy(out.GetPolys().GetConnectivityArray()).reshape(-1, 3)
    assert np.isclose(volume_area(vtk_to_numpy(out.GetPoints().GetData()), cells)[0], m.loc[1, "volume"],
                      rtol=1e-4)

    # a .pvd is VTK XML too (its reader is ParaView's): VTK's XML parser reads it, and every file it names opens
    for pvd, n_sets in (("surfaces.pvd", 4), ("particles.pvd", 2)):      # 2 frames: construct + spheroids
        parser = vtk.vtkXMLDataParser()
        parser.SetFileName(str(surf / pvd))
        assert parser.Parse() == 1
        collection = parser.GetRootElement().GetNestedElement(0)
        assert collection.GetName() == "Collection" and collection.GetNumberOfNestedElements() == n_sets
        for i in range(n_sets):
            name = collection.GetNestedElement(i).GetAttribute("file")
            reader.SetFileName(str(surf / name))
            reader.Update()
            assert reader.GetOutput().GetNumberOfPoints() > 0, name


def test_existing_outputs_kept_without_force(meshed_run):
    run, _ = meshed_run
    before = (run / "surface_metrics.csv").read_text()
    with pytest.raises(InputError, match="force"):
        reconstruct(run, spacing=0.1, frames="0")
    assert (run / "surface_metrics.csv").read_text() == before


def test_cli_mesh_force_and_formats(meshed_run, capsys):
    run, _ = meshed_run
    rc = main(["mesh", str(run), "--spacing", "0.1", "--frames", "0", "--format", "ply", "--force", "-q"])
    assert rc == 0
    files = sorted(p.name for p in (run / "surfaces").iterdir())
    assert "construct_00000.ply" in files and not any(f.endswith(".obj") for f in files)
    assert len(pd.read_csv(run / "surface_metrics.csv")) == 1


def test_cli_bad_input_exit_2(tmp_path, capsys):
    assert main(["mesh", str(tmp_path / "nowhere"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "error" in err and len(err.strip().splitlines()) == 1
    run = doublet_run(tmp_path / "r", n_frames=2)
    assert main(["mesh", str(run), "--format", "stl", "-q"]) == 2
    assert main(["mesh", str(run), "--frames", "7", "-q"]) == 2
    assert main(["mesh", str(run), "--band", "1", "-q"]) == 2
    assert not (run / "surfaces").exists() and not (run / "surface_metrics.csv").exists()


def test_memory_estimate_refuses_before_allocating(tmp_path):
    run = doublet_run(tmp_path / "r", n_frames=2)
    with pytest.raises(InputError, match="GiB") as info:
        reconstruct(run, method="advect", spacing=1e-4)          # ~2e11 nodes: far beyond any memory
    assert "spacing" in str(info.value)
    assert not (run / "surfaces").exists() and not list(run.glob(".surface*"))
    with pytest.raises(InputError, match="GiB"):
        reconstruct(run, method="particles", spacing=1e-5)


def test_truncated_and_empty_trajectories(tmp_path):
    run = tmp_path / "empty"
    run.mkdir()
    x = lattice_ball()
    write_trajectory(run / "trajectory.h5", np.zeros((0, len(x), 3)), np.zeros(len(x), int), [1.0],
                     [(0, 0, 0)])
    with pytest.raises(InputError, match="no frames"):
        reconstruct(run)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "trajectory.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)      # a truncated HDF5 file
    with pytest.raises(InputError, match="trajectory"):
        reconstruct(bad)
    assert not (bad / "surfaces").exists()


def test_particles_method(tmp_path):
    run = doublet_run(tmp_path / "p", n_frames=3, gap=0.5)
    result = reconstruct(run, method="particles", frames="0,2", formats="obj", per_spheroid=True)
    m = result["metrics"]
    assert list(m["frame"]) == [0, 2]
    assert (run / "surfaces" / "spheroid1_00002.obj").is_file()
    assert m["watertight"].all() and (m["n_bodies"] == 2).all()
    # splashsurf's surface of a lattice ball of ~100 particles: its volume is the particle volume within 10 %
    n0 = int(np.sum(np.linalg.norm(lattice_ball(), axis=1) < 2))
    assert abs(m.loc[0, "volume_0"] / (n0 * 0.35 ** 3) - 1) < 0.1


def test_global_field_and_simplify(tmp_path):
    run = doublet_run(tmp_path / "g", n_frames=3)
    result = reconstruct(run, method="advect", spacing=0.1, field="global", simplify_ratio=0.5, frames="2",
                         formats="ply", per_spheroid=True)
    m = result["metrics"]
    assert m["watertight"].all()
    assert abs(m.loc[0, "volume_0"] / (4 / 3 * np.pi) - 1) < 0.02


def test_fusing_doublet_stays_closed_and_becomes_one_body(tmp_path):
    from surface_synth import fusing_doublet_frames

    frames, sph = fusing_doublet_frames(n_frames=40)
    run = tmp_path / "fuse"
    run.mkdir()
    write_trajectory(run / "trajectory.h5", frames, sph, [1.0, 1.0], [(-1.05, 0, 0), (1.05, 0, 0)])
    m = reconstruct(run, method="advect", spacing=0.1, frames="0:40:3", formats="ply",
                    per_spheroid=True)["metrics"]
    assert m["watertight"].all() and m["watertight_0"].all() and m["watertight_1"].all()
    assert m["n_bodies"].iloc[0] == 2 and m["n_bodies"].iloc[-1] == 1
    assert (np.diff(m["n_bodies"].to_numpy()) <= 0).all()        # bodies only merge
    # each spheroid is squeezed by (0.9, 1.05, 1.05): volume x 0.99; the surface follows within 2 %
    assert abs(m["volume_0"].iloc[-1] / m["volume_0"].iloc[0] - 0.99225) < 0.02


def test_default_output_is_lean(tmp_path):
    """Defaults a lab can live with: particles, one binary PLY of the construct a frame, no per-spheroid files."""
    run = doublet_run(tmp_path / "lean", n_frames=4)
    result = main(["mesh", str(run), "-q"])
    assert result == 0
    files = sorted(p.name for p in (run / "surfaces").iterdir())
    assert files == ["construct_00000.ply", "construct_00001.ply", "construct_00002.ply", "construct_00003.ply",
                     "parameters.json"]
    params = json.loads((run / "surfaces" / "parameters.json").read_text())
    assert params["method"] == "particles" and params["formats"] == ["ply"] and not params["per_spheroid"]
    m = pd.read_csv(run / "surface_metrics.csv")
    assert "volume_0" not in m.columns and m["watertight"].all()
    size = sum((run / "surfaces" / f).stat().st_size for f in files)
    assert size < 4 * (run / "trajectory.h5").stat().st_size      # a few times the trajectory at most
