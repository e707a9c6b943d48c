"""Sweeps: rows equal single runs, restart skips finished points, failures are recorded, Dask = in process."""

import textwrap

import numpy as np
import pandas as pd
import pytest

from spherofuse.scenario import Scenario
from spherofuse.simulation import run_scenario
from spherofuse.studies.spec import load_study
from spherofuse.studies.sweep import run_sweep

FIXED = """
[fixed]
"spheroids.*.particles" = 20
"solver.frames" = 5
"""

GRID = """
[study]
name = "grid"

[[axes]]
parameter = "materials.cells.youngs_modulus"
values = [0.5, 2.0]

[[axes]]
parameter = "interactions.pull.strength"
min = 0.02
max = 0.06
step = 0.04

[outputs]
series = ["com_distance_0_1"]
times = [0.2, 0.45]
"""


def write(tmp_path, body, name="study.toml", fixed=FIXED):
    p = tmp_path / name
    p.write_text(textwrap.dedent(fixed) + textwrap.dedent(body), encoding="utf-8")
    return p


def test_rows_equal_single_runs(tmp_path):
    study = load_study(write(tmp_path, GRID))
    df, summary = run_sweep(study, tmp_path / "out", in_process=True, quiet=True)
    assert len(df) == 4 and summary.ran == 4 and (df.status == "ok").all()
    assert sorted(zip(df["materials.cells.youngs_modulus"], df["interactions.pull.strength"], strict=True)) == \
        [(0.5, 0.02), (0.5, 0.06), (2.0, 0.02), (2.0, 0.06)]
    base = Scenario.default().with_overrides({"spheroids.0.particles": 20, "spheroids.1.particles": 20,
                                              "solver.frames": 5})
    for _, row in df.iterrows():
        sc = base.with_overrides({"materials.cells.youngs_modulus": row["materials.cells.youngs_modulus"],
                                  "interactions.pull.strength": row["interactions.pull.strength"]})
        assert sc.digest() == row.digest
        alone = run_scenario(sc, tmp_path / f"alone_{row.point}")
        m = pd.read_csv(alone / "metrics.csv")
        # the same deterministic run: the numbers are identical, not merely close
        for col in m.columns:
            if col not in ("frame", "time"):
                assert row[f"final_{col}"] == m[col].iloc[-1], col
        assert row["com_distance_0_1_at_0.2"] == pytest.approx(m.com_distance_0_1.iloc[2], rel=1e-12)
        assert row["com_distance_0_1_at_0.45"] == pytest.approx(
            0.5 * (m.com_distance_0_1.iloc[4] + m.com_distance_0_1.iloc[5]), rel=1e-9)
        assert row.final_time == pytest.approx(0.5)
    # the table on disk, in both formats, is the returned one
    pq = pd.read_parquet(tmp_path / "out" / "results.parquet")
    csv = pd.read_csv(tmp_path / "out" / "results.csv")
    assert pq.equals(df)
    assert np.allclose(csv.final_com_distance_0_1, df.final_com_distance_0_1, rtol=1e-12)


def test_restart_skips_finished_points(tmp_path):
    path = write(tmp_path, GRID)
    out = tmp_path / "out"
    df1, s1 = run_sweep(load_study(path), out, in_process=True, quiet=True)
    stamps = {d: (out / d / "point.json").stat().st_mtime_ns for d in df1.run_dir}
    df2, s2 = run_sweep(load_study(path), out, in_process=True, quiet=True)
    assert (s2.ran, s2.skipped) == (0, 4)
    assert all((out / d / "point.json").stat().st_mtime_ns == t for d, t in stamps.items())
    cols = [c for c in df1.columns if c not in ("wall_s", "sim_s", "sim_cpu_s")]
    assert df2[cols].equals(df1[cols])
    # an extended study (one more level) runs only the new points
    path.write_text(path.read_text().replace("values = [0.5, 2.0]", "values = [0.5, 2.0, 3.0]"))
    df3, s3 = run_sweep(load_study(path), out, in_process=True, quiet=True)
    assert (s3.ran, s3.skipped, len(df3)) == (2, 4, 6)
    # a half-finished point (folder without point.json, as left by a killed worker) is run again
    victim = out / df1.run_dir[0]
    (victim / "point.json").unlink()
    _, s4 = run_sweep(load_study(path), out, in_process=True, quiet=True)
    assert (s4.ran, s4.skipped) == (1, 5)


FAILING = """
[study]
name = "failing"

[[axes]]
parameter = "solver.dt"
values = [0.01, 50.0]

[[axes]]
parameter = "materials.cells.youngs_modulus"
values = [1.0, 2.0]
"""


def test_failing_point_recorded_and_dask_equals_in_process(tmp_path):
    path = write(tmp_path, FAILING)
    local, s_local = run_sweep(load_study(path), tmp_path / "dask", workers=2, quiet=True)
    assert "Dask" in s_local.where
    serial, _ = run_sweep(load_study(path), tmp_path / "serial", in_process=True, quiet=True)
    for df in (local, serial):
        assert len(df) == 4
        bad = df[df["solver.dt"] == 50.0]
        assert (bad.status == "failed").all()
        assert bad.error.str.startswith("InputError: solver.dt: 50 is above the stable step").all()  # refused
        assert bad.final_com_distance_0_1.isna().all()
        assert (df[df["solver.dt"] == 0.01].status == "ok").all()
    cols = [c for c in serial.columns if c not in ("wall_s", "sim_s", "sim_cpu_s")]
    pd.testing.assert_frame_equal(local[cols], serial[cols])
    # failed points count as finished on restart, and are run again on request
    _, s = run_sweep(load_study(path), tmp_path / "serial", in_process=True, quiet=True)
    assert s.ran == 0
    _, s = run_sweep(load_study(path), tmp_path / "serial", in_process=True, quiet=True, retry_failed=True)
    assert (s.ran, s.failed) == (2, 2)


def test_replicates_use_different_seeds(tmp_path):
    path = write(tmp_path, """
    [study]
    replicates = 3

    [[axes]]
    parameter = "medium.damping"
    values = [0.01]
    """, fixed=FIXED + '"sampling.jitter" = 0.1\n')
    df, _ = run_sweep(load_study(path), tmp_path / "out", in_process=True, quiet=True)
    assert list(df.seed) == [1, 2, 3] and df.digest.nunique() == 3
    assert df.final_com_distance_0_1.nunique() == 3  # jittered lattices differ


def test_failed_points_are_summarised_and_exit_1(tmp_path, capsys):
    from spherofuse.cli import main

    path = write(tmp_path, FAILING)
    out = tmp_path / "cli"
    assert main(["sweep", str(path), "--out", str(out), "--in-process"]) == 1
    err = capsys.readouterr().err
    assert "4 points run now (2 ok, 2 failed)" in err
    # dt = 50 is above the stable step: each such point fails with the refusal that names the limit
    assert "2 of 4 rows failed (2 " in err and "above the stable step" in err and "see the error column" in err
    table = pd.read_csv(out / "results.csv")
    assert len(table) == 4 and (table.status == "failed").sum() == 2  # the table is written all the same
    # resumed: nothing to run, the failures are still said and still exit 1; quiet says them in one line
    assert main(["sweep", str(path), "--out", str(out), "--in-process", "-q"]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("spherofuse sweep: 2 of 4 rows failed")
    ok = write(tmp_path, GRID, name="ok.toml")
    assert main(["sweep", str(ok), "--out", str(tmp_path / "ok"), "--in-process"]) == 0
    err = capsys.readouterr().err
    assert "4 points run now (4 ok, 0 failed)" in err and "all 4 rows ok" in err


def test_morphology_equals_the_analyze_command(tmp_path):
    """The worker measures the morphology through the analysis API: the same file as `spherofuse analyze`."""
    from spherofuse.cli import main

    path = write(tmp_path, """
    [[axes]]
    parameter = "interactions.pull.strength"
    values = [0.05]

    [outputs]
    morphology = true
    final = ["doublet_length", "silhouette_sin2_theta", "com_distance_0_1"]

    [outputs.analyze]
    every = 2
    view = "x"
    silhouette_pixels = 64
    thresholds = [0.05, 0.3, 0.8]
    """)
    df, _ = run_sweep(load_study(path), tmp_path / "out", in_process=True, quiet=True)
    run_dir = tmp_path / "out" / df.run_dir[0]
    assert df.status[0] == "ok" and np.isfinite(df.final_doublet_length[0])
    assert main(["analyze", str(run_dir), "--out", str(tmp_path / "cli"), "-q", "--every", "2", "--view", "x",
                 "--silhouette-pixels", "64", "--thresholds", "0.05,0.3,0.8"]) == 0
    mine = (run_dir / "morphology.csv").read_bytes()
    assert mine == (tmp_path / "cli" / "morphology.csv").read_bytes()
    assert len(pd.read_csv(run_dir / "morphology.csv")) == 3  # frames 0, 2, 4 of 5
    assert df.final_doublet_length[0] == pd.read_csv(run_dir / "morphology.csv").doublet_length.iloc[-1]


def test_sweep_plugin_reaches_the_dask_workers(tmp_path):
    """`sweep --plugin`: the worker processes load the plug-in too (registration is per process), so every
    point of a study whose base scenario uses a plug-in term runs, and equals the same run in this process."""
    import json
    from pathlib import Path

    from spherofuse.cli import main

    examples = Path(__file__).resolve().parents[2] / "examples" / "plugins"
    study = tmp_path / "study.toml"
    study.write_text(textwrap.dedent(f"""
        [study]
        name = "falling"
        base = "{(examples / 'uniform_field.toml').as_posix()}"

        [fixed]
        "solver.frames" = 3

        [[axes]]
        parameter = "spheroids.0.particles"
        values = [30, 40]

        [outputs]
        series = ["kinetic_energy"]
        times = [0.3]
        """), encoding="utf-8")
    plugin = str(examples / "uniform_field.py")
    assert main(["sweep", str(study), "--out", str(tmp_path / "dask"), "--workers", "1", "-q",
                 "--plugin", plugin]) == 0
    dask = pd.read_csv(tmp_path / "dask" / "results.csv")
    assert (dask.status == "ok").all() and len(dask) == 2
    for run in (tmp_path / "dask").rglob("point.json"):
        assert json.loads(run.read_text())["pid"] != __import__("os").getpid()  # ran in a worker process
    assert main(["sweep", str(study), "--out", str(tmp_path / "serial"), "--in-process", "-q",
                 "--plugin", plugin]) == 0
    serial = pd.read_csv(tmp_path / "serial" / "results.csv")
    assert (dask["kinetic_energy_at_0.3"] > 0).all()
    np.testing.assert_array_equal(dask["kinetic_energy_at_0.3"], serial["kinetic_energy_at_0.3"])
