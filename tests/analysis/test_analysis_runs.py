"""``analyze`` and ``plot`` on run folders written with the real trajectory writer."""

from __future__ import annotations

import analysis_synth as sy
import numpy as np
import pandas as pd
import pytest

from spherofuse.cli import main


def test_analyze_doublet_run(doublet_run, capsys):
    run, thetas = doublet_run
    assert main(["analyze", str(run), "--particle-radius", "0.1", "-q"]) == 0
    df = pd.read_csv(run / "morphology.csv")
    assert len(df) == 3 and list(df["frame"]) == [0, 1, 2]
    for k, th in enumerate(thetas):
        t = sy.truth(1.0, th)
        r = df.iloc[k]
        for col, key in (("doublet_length", "length"), ("doublet_width", "width"), ("contact_length", "contact")):
            assert abs(r[col] / t[key] - 1) < 0.02                            # 3D
            assert abs(r["silhouette_" + col] / t[key] - 1) < 0.02            # silhouette along z
            assert r[col + "_um"] == pytest.approx(150.0 * r[col], rel=1e-5)  # physical units
        assert r["sin2_theta"] == pytest.approx(np.sin(np.radians(th)) ** 2, abs=0.02)
    assert list(df["fusion_class"]) == ["low", "medium", "complete"]
    assert list(df["time_h"]) == [0.0, 2.0, 4.0]
    assert (df["volume_source"] == "particles").all() and (df["volume"] > 0).all()
    assert df["mean_density"].tolist() == pytest.approx([1.0, 1.1, 1.2])
    assert np.allclose(df["volume_um3"], df["volume"] * 150.0 ** 3, rtol=1e-5)
    assert np.allclose(df["silhouette_volume_um3"], df["silhouette_volume"] * 150.0 ** 3, rtol=1e-5)
    assert np.allclose(df["silhouette_area_um2"], df["silhouette_area"] * 150.0 ** 2, rtol=1e-5)
    for k, th in enumerate(thetas):
        assert df["silhouette_volume"][k] == pytest.approx(sy.truth(1.0, th)["volume"], rel=0.02)
    # kept unless --force
    assert main(["analyze", str(run), "-q"]) == 2
    assert "--force" in capsys.readouterr().err


def test_analyze_uses_meshes(doublet_run, tmp_path):
    import trimesh

    run, _ = doublet_run
    (run / "surfaces").mkdir()
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    box.export(run / "surfaces" / "construct_00001.ply")
    out = tmp_path / "elsewhere"
    assert main(["analyze", str(run), "--particle-radius", "0.1", "--no-silhouette", "--out", str(out),
                 "-q"]) == 0
    df = pd.read_csv(out / "morphology.csv")
    assert list(df["volume_source"]) == ["particles", "mesh", "particles"]
    assert df["volume"][1] == pytest.approx(6.0) and df["area"][1] == pytest.approx(22.0)
    assert "silhouette_doublet_length" not in df.columns


def test_analyze_three_spheroids(tmp_path, make_run):
    pts, lab = sy.doublet_ball_cloud(1.0, 45.0, 0.1, 0.08)
    third = pts[lab == 0] + [0.0, 5.0, 0.0]                  # far from the others: not touching
    pts3 = np.concatenate([pts, third])
    lab3 = np.concatenate([lab, np.full(len(third), 2)])
    run = make_run(tmp_path / "r3", [(pts3, lab3)], density=False)
    assert main(["analyze", str(run), "--particle-radius", "0.1", "-q"]) == 0
    df = pd.read_csv(run / "morphology.csv")
    r = df.iloc[0]
    assert r["pair_0_1_touching"] == 1 and r["pair_0_2_touching"] == 0 and r["pair_1_2_touching"] == 0
    assert r["n_touching_pairs"] == 1
    assert r["pair_0_1_contact_length"] == pytest.approx(2 * np.sin(np.radians(45.0)), rel=0.02)
    assert r["pair_0_2_fusion_class"] == "none"
    assert r["extent_1"] > 5.0 and np.isnan(r["mean_density"])
    assert "time_h" not in df.columns                           # simulation units
    # the spheroid radius in µm and the time scale give physical columns
    assert main(["analyze", str(run), "--particle-radius", "0.1", "--no-silhouette", "--radius-um", "120",
                 "--hours-per-time", "0.5", "--force", "-q"]) == 0
    df = pd.read_csv(run / "morphology.csv")
    assert df["pair_0_1_contact_length_um"][0] == pytest.approx(120 * df["pair_0_1_contact_length"][0], rel=1e-5)
    assert df["time_h"][0] == 0.0 and "extent_1_um" in df.columns


def test_run_without_frames(tmp_path, capsys, make_run):
    pts, lab = sy.doublet_ball_cloud(1.0, 30.0, 0.1, 0.2)
    run = tmp_path / "empty"
    make_run(run, [(pts, lab)])
    import h5py
    with h5py.File(run / "trajectory.h5", "a") as f:
        f["frames/time"].resize(0, axis=0)
    for verb in ("analyze", "plot"):
        assert main([verb, str(run)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no frames" in err[0]
    assert main(["analyze", str(tmp_path / "nothing")]) == 2
    assert main(["analyze", str(run), "--view", "diagonal"]) == 2
    assert "--view" in capsys.readouterr().err


def test_plot(tmp_path, make_run):
    frames = [sy.doublet_lattice(1.0, th, 0.25) for th in (10.0, 10.0)]
    frames[1][0][frames[1][1] == 1] -= [0.3, 0.0, 0.0]         # the second spheroid moved in: fusing
    run = make_run(tmp_path / "run", frames, units={"system": "physical", "length_um": 150.0, "time_h": 2.0})
    # the engine's fused-body columns (metrics.csv, issue 11) get their own panel
    pd.DataFrame({"frame": [0, 1], "time": [0.0, 1.0], "body_volume_ratio": [1.0, 0.97],
                  "overlap_fraction": [0.0, 0.015]}).to_csv(run / "metrics.csv", index=False)
    out = tmp_path / "plots"
    assert main(["plot", str(run), "--out", str(out), "--svg", "-q"]) == 0   # analyses in memory
    import imageio.v3 as iio
    for stem in ("sin2_theta", "mean_density", "dimensions", "volume_area", "body"):
        png = out / f"{stem}.png"
        assert png.stat().st_size > 10_000 and (out / f"{stem}.svg").stat().st_size > 10_000
        img = iio.imread(png)[..., :3].astype(float)
        # non-empty: besides white background and black axes, coloured data lines are drawn
        coloured = np.ptp(img, axis=2) > 60
        assert coloured.sum() > 300, stem
    assert main(["plot", str(run), "--out", str(out), "-q"]) == 2          # kept unless --force


def test_mean_density_from_metrics(tmp_path, make_run):
    frames = [sy.doublet_lattice(1.0, 30.0, 0.25)] * 2
    run = make_run(tmp_path / "r", frames, density=False)
    pd.DataFrame({"frame": [0, 1], "time": [0.0, 1.0], "mean_density": [0.9, 0.95]}).to_csv(
        run / "metrics.csv", index=False)
    assert main(["analyze", str(run), "--no-silhouette", "-q"]) == 0
    assert pd.read_csv(run / "morphology.csv")["mean_density"].tolist() == [0.9, 0.95]


def test_run_summary_names_its_volume_source(tmp_path, make_run):
    # right after `run` the volume is the particles' iso-surface; once surfaces/ holds the frame's mesh,
    # analyze (and the summary) use the mesh, whose volume differs: the line says which one it is
    import trimesh

    from spherofuse.analysis.summary import run_summary

    run = make_run(tmp_path / "run", [sy.doublet_ball_cloud(1.0, 30.0, 0.1, 0.1)])
    line = run_summary(run)
    assert "(particle iso-surface)" in line and "surface mesh" not in line, line
    (run / "surfaces").mkdir()
    trimesh.creation.icosphere(subdivisions=3, radius=1.0).export(run / "surfaces" / "construct_00000.ply")
    line = run_summary(run)
    assert "(surface mesh)" in line and "iso-surface" not in line, line
    assert "volume 4.1" in line  # the unit sphere's mesh (4.19 less the facets' shortfall)


def test_plot_single_spheroid_skips_the_panels_without_data(tmp_path, make_run, capsys):
    # one spheroid has no neck or doublet lengths: those plots are skipped, said in one line, and no
    # matplotlib warning ("No artists with labels found to put in legend") reaches stderr
    import warnings

    pts, labels = sy.doublet_lattice(1.0, 10.0, 0.25)
    one = (pts[labels == 0], labels[labels == 0])
    run = make_run(tmp_path / "run", [one, one])
    out = tmp_path / "plots"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["plot", str(run), "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    # (no metrics.csv in this folder: no fused-body columns either)
    assert [ln for ln in err if ln.startswith("skipped")] == [
        "skipped sin2_theta, dimensions: no data for this run", "skipped body: metrics.csv not found"]
    assert not [ln for ln in err if "Warning" in ln], err
    assert sorted(p.name for p in out.glob("*.png")) == ["mean_density.png", "volume_area.png"]


@pytest.mark.parametrize("body, overlap, says", [
    (["abc", "abc"], ["", ""], "skipped body: metrics.csv column 'body_volume_ratio' holds 2 value(s) that are "
                               "not numbers (first 'abc'): left out; metrics.csv column 'overlap_fraction' is empty"),
    ([1.0, 0.97], [0.0, "x"], "body: metrics.csv column 'overlap_fraction' holds 1 value(s) that "
                              "are not numbers (first 'x'): left out"),
])
def test_plot_says_which_metrics_column_is_not_numeric(tmp_path, make_run, capsys, body, overlap, says):
    # a metrics.csv column that is not numbers: no traceback, every plot written, and the file and column named
    # even with -q (a warning, not progress)
    frames = [sy.doublet_lattice(1.0, 10.0, 0.25)] * 2
    run = make_run(tmp_path / "run", frames)
    pd.DataFrame({"frame": [0, 1], "time": [0.0, 1.0], "body_volume_ratio": body,
                  "overlap_fraction": overlap}).to_csv(run / "metrics.csv", index=False)
    out = tmp_path / "plots"
    assert main(["plot", str(run), "--out", str(out), "-q"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["warning: " + says]
    assert (out / "body.png").exists() == (not says.startswith("skipped"))
    assert (out / "volume_area.png").exists()


def test_add_engine_metrics_maps_the_body_columns_by_frame(tmp_path):
    from spherofuse.analysis.plots import add_engine_metrics

    df = pd.DataFrame({"frame": [0, 5], "time": [0.0, 5.0]})
    assert add_engine_metrics(df, tmp_path / "missing.csv") is df           # no metrics: nothing added
    pd.DataFrame({"frame": range(6), "body_volume_ratio": np.linspace(1.0, 0.95, 6),
                  "overlap_fraction": np.linspace(0.0, 0.05, 6)}).to_csv(tmp_path / "m.csv", index=False)
    got = add_engine_metrics(df, tmp_path / "m.csv")
    assert got["body_volume_ratio"].tolist() == pytest.approx([1.0, 0.95])
    assert got["overlap_fraction"].tolist() == pytest.approx([0.0, 0.05])


@pytest.mark.parametrize("verb", ["analyze", "mesh", "plot"])
def test_a_blown_up_frame_is_one_error_not_a_grid_of_the_universe(verb, tmp_path, make_run, capsys):
    # a run whose velocity guard was switched off flings particles 10^7 lengths away: every verb that grids a
    # frame refuses it in one line (exit 2) naming the frame, instead of failing to allocate the grid
    pts, lab = sy.doublet_ball_cloud(1.0, 45.0, 0.1, 0.08)
    flung = pts.copy()
    flung[0] = [1e7, 0.0, 0.0]
    run = make_run(tmp_path / "run", [(pts, lab), (flung, lab)])
    capsys.readouterr()
    assert main([verb, str(run), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "frame 1: its particles span 1e+07 lengths" in err[0] and "blew up" in err[0]


def test_analyze_on_threads_gives_the_same_table_in_frame_order(tmp_path, make_run, monkeypatch):
    """``analyze_run(workers=2)`` measures frames on two threads: the same table, row for row, as one; an error
    in one frame's measurement reaches the caller."""
    from spherofuse.analysis import morphology
    from spherofuse.analysis.morphology import analyze_run

    frames = [sy.doublet_ball_cloud(1.0, th, 0.1, 0.05) for th in (15.0, 25.0, 35.0, 45.0, 55.0, 65.0, 75.0)]
    run = make_run(tmp_path / "run", frames)
    one, two = analyze_run(run), analyze_run(run, workers=2)
    assert list(two["frame"]) == list(range(7))
    assert one.equals(two)

    def broken(points, *args, **kwargs):
        raise RuntimeError("frame measure failed")

    monkeypatch.setattr(morphology, "analyze_frame", broken)
    with pytest.raises(RuntimeError, match="frame measure failed"):
        analyze_run(run, workers=2)
