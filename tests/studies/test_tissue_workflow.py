"""A tissue run downstream: mesh, analyze (µm and hours), plot, render, report, view, sweep; and calibrate γ/η.

One tiny tissue doublet (2 x 120 particles, 3 τ, a few seconds) is shared by the tests of this module.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from spherofuse.cli import main
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation
from spherofuse.studies.calibrate.tissue import fit_rescaling

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "sintering_doublet.toml"
TINY = {"spheroids.0.particles": 120, "spheroids.1.particles": 120, "tissue.duration": 3.0, "solver.frames": 12}


def tiny_run(out: Path, **overrides) -> Path:
    sc = Scenario.from_toml(EXAMPLE).with_overrides({**TINY, **overrides})
    return Simulation(sc).run(out, progress=False)


@pytest.fixture(scope="module")
def tissue_run(tmp_path_factory) -> Path:
    return tiny_run(tmp_path_factory.mktemp("tissue") / "run")


def test_chain_on_a_tissue_run(tissue_run, tmp_path):
    run = tissue_run
    assert main(["mesh", str(run), "-q"]) == 0
    assert (run / "surfaces" / "construct_00000.ply").is_file()
    assert main(["analyze", str(run), "-q"]) == 0
    df = pd.read_csv(run / "morphology.csv")
    units = Scenario.from_toml(run / "scenario.toml").units
    # hours from γ, η and length_um (0.656 h per τ for the example's constants), lengths in µm
    assert units["time_h"] == pytest.approx(1e5 * 118e-6 / 5e-3 / 3600)
    np.testing.assert_allclose(df["time_h"], df["time"] * units["time_h"], rtol=1e-5)
    np.testing.assert_allclose(df["contact_length_um"], df["contact_length"] * 118.0, rtol=1e-5)
    np.testing.assert_allclose(df["doublet_length_um"], df["doublet_length"] * 118.0, rtol=1e-5)
    assert df["time_h"].iloc[-1] == pytest.approx(3.0 * units["time_h"], rel=1e-5)
    assert df["fusion_angle_deg"].iloc[-1] > df["fusion_angle_deg"].iloc[0] + 10  # it sinters
    assert main(["plot", str(run), "-q"]) == 0
    assert (run / "plots" / "sin2_theta.png").is_file()
    assert main(["render", str(run), "-q", "--frames", "0,-1", "--size", "160x120", "--no-video"]) == 0
    assert len(list((run / "render").rglob("*.png"))) == 2
    assert main(["report", str(run), "-q"]) == 0
    assert "time (h)" in (run / "report.html").read_text(encoding="utf-8")
    assert main(["view", str(run), "--port", "0", "--seconds", "0.5", "-q"]) == 0
    # sweep with the run's resolved scenario as base: η is varied and the hours follow (time_h re-derived)
    study = tmp_path / "study.toml"
    study.write_text(f'[study]\nname = "eta"\nbase = "{(run / "scenario.toml").as_posix()}"\n'
                     '[fixed]\n"tissue.duration" = 0.05\n"solver.frames" = 2\n'
                     '[[axes]]\nparameter = "materials.tissue.viscosity"\nvalues = [1.0e5, 2.0e5]\n'
                     '[outputs]\nfinal = ["time_h", "com_distance_0_1"]\n', encoding="utf-8")
    assert main(["sweep", str(study), "--out", str(tmp_path / "sweep"), "--in-process", "-q"]) == 0
    res = pd.read_csv(tmp_path / "sweep" / "results.csv")
    res = res.sort_values("materials.tissue.viscosity")
    hours = res["final_time_h"].to_numpy()
    assert hours[1] == pytest.approx(2 * hours[0], rel=1e-6)        # Stokes: the same run, twice the hours
    dist = res["final_com_distance_0_1"].to_numpy()
    assert dist[0] == pytest.approx(dist[1], rel=1e-9)


def test_fit_rescaling_recovers_a_known_factor():
    t_run = np.linspace(0, 10, 201)
    y_run = 90 * (1 - np.exp(-t_run / 2))
    t = np.array([0.3, 0.9, 1.7, 2.2, 3.1])
    y = 90 * (1 - np.exp(-t * 1.7 / 2))
    k, chi2, (lo, hi) = fit_rescaling(t_run, y_run, t, y, np.full_like(y, 0.5))
    assert k == pytest.approx(1.7, rel=1e-3) and chi2 < 1e-2 and lo <= k <= hi


def test_calibrate_recovers_gamma_over_eta(tissue_run, tmp_path):
    """Synthetic data: a run of another tissue (γ = 12 mN/m, η = 4e5 Pa·s, spheroids of 150 µm instead of 118).

    Its angle and neck, sampled between its frames with noise of known sd, are fitted by rescaling the example
    tissue's run (γ/η 4e-8 m/s): γ/η = 3e-8 m/s comes back within 3 % (from the angle and from the neck in µm,
    whose length scale the radius gives).
    """
    other = tiny_run(tmp_path / "other", **{"materials.tissue.surface_tension": 12.0,
                                             "materials.tissue.viscosity": 4.0e5,
                                             "units.length_um": 150.0})
    assert main(["analyze", str(other), "-q"]) == 0
    df = pd.read_csv(other / "morphology.csv")
    t = np.linspace(0.25, 0.95, 8) * df["time_h"].iloc[-1]        # between frames, not at them
    rng = np.random.default_rng(3)
    truth = 12e-3 / 4e5
    for metric, column, sd in (("fusion_angle_deg", "silhouette_fusion_angle_deg", 0.5),
                               ("contact_length_um", "silhouette_contact_length_um", 2.0)):
        y = np.interp(t, df["time_h"], df[column]) + rng.normal(0, sd, t.size)
        csv = tmp_path / f"{metric}.csv"
        pd.DataFrame({"time_h": t, metric: y, "sd": sd}).to_csv(csv, index=False)
        out = tmp_path / f"cal_{metric}"
        assert main(["calibrate", "--run", str(tissue_run), "--measured", str(csv), "--out", str(out),
                     "--radius-um", "150", "--surface-tension", "12", "-q"]) == 0
        rep = json.loads((out / "calibration.json").read_text(encoding="utf-8"))
        best = rep["best"]
        assert best["gamma_over_eta_m_per_s"] == pytest.approx(truth, rel=0.03), metric
        assert best["viscosity_pa_s"] == pytest.approx(4e5, rel=0.03), metric
        low, high = (rep["interval_68"][s]["gamma_over_eta_m_per_s"] for s in ("low", "high"))
        assert low <= best["gamma_over_eta_m_per_s"] <= high
        assert rep["chi2"] < 4 * len(t)
        assert not any("poor fit" in w for w in rep["warnings"]), metric
        sc = Scenario.from_toml(out / "best_scenario.toml")
        assert sc.materials["tissue"]["viscosity"] == pytest.approx(4e5, rel=0.03)
        assert sc.units["length_um"] == pytest.approx(150.0)
        assert (out / "fit.png").is_file()
    assert math.isclose(Scenario.from_toml(other / "scenario.toml").units["time_h"],
                        4e5 * 150e-6 / 12e-3 / 3600, rel_tol=1e-9)


def test_calibrate_warns_when_the_curve_cannot_follow_the_data(tissue_run, tmp_path, capsys):
    """Errors given, yet no time factor fits (a curve the run's shape cannot take): a warning, even with -q."""
    df = pd.read_csv(tissue_run / "morphology.csv")
    t = np.linspace(0.2, 0.9, 6) * df["time_h"].iloc[-1]
    csv = tmp_path / "zigzag.csv"  # an angle that jumps up and down by 40° between neighbouring times
    pd.DataFrame({"time_h": t, "fusion_angle_deg": [10, 50, 10, 50, 10, 50], "sd": 1.0}).to_csv(csv, index=False)
    out = tmp_path / "cal"
    assert main(["calibrate", "--run", str(tissue_run), "--measured", str(csv), "--out", str(out), "-q"]) == 0
    rep = json.loads((out / "calibration.json").read_text(encoding="utf-8"))
    assert any(w.startswith("poor fit") for w in rep["warnings"])
    assert "warning: poor fit" in capsys.readouterr().err


def test_calibrate_bad_input_is_one_line(tissue_run, tmp_path, capsys):
    csv = tmp_path / "m.csv"
    csv.write_text("time_h,area\n0.5,1\n1.0,2\n", encoding="utf-8")
    out = tmp_path / "cal"
    assert main(["calibrate", "--run", str(tissue_run), "--measured", str(csv), "--out", str(out)]) == 2
    assert "measured:" in capsys.readouterr().err and not out.exists()
    assert main(["calibrate", "--measured", str(csv), "--out", str(out)]) == 2
    assert "--run" in capsys.readouterr().err and not out.exists()
    two = tmp_path / "two.csv"
    two.write_text("time_h,fusion_angle_deg,series\n0.5,10,a\n0.5,12,b\n1.0,20,a\n", encoding="utf-8")
    assert main(["calibrate", "--run", str(tissue_run), "--measured", str(two), "--out", str(out)]) == 2
    assert "several rows at one time_h" in capsys.readouterr().err and not out.exists()
    assert main(["calibrate", "--run", str(tissue_run), "--measured", str(csv), "--out", str(out),
                 "--surface-tension", "5", "--viscosity", "1e5"]) == 2
    assert "at most one" in capsys.readouterr().err and not out.exists()


def test_overrides_of_a_resolved_tissue_scenario_rederive_its_hours(tissue_run):
    """A run folder's scenario.toml stores time_h and stress_pa; new γ, η or length_um re-derive them."""
    from spherofuse.errors import InputError

    sc = Scenario.from_toml(tissue_run / "scenario.toml")
    assert sc.with_overrides({"materials.tissue.viscosity": 2e5}).units["time_h"] == pytest.approx(
        2 * sc.units["time_h"], rel=1e-12)
    bigger = sc.with_overrides({"units.length_um": 236.0, "materials.tissue.surface_tension": 10.0})
    assert bigger.units["time_h"] == pytest.approx(sc.units["time_h"], rel=1e-12)
    assert bigger.units["stress_pa"] == pytest.approx(sc.units["stress_pa"], rel=1e-12)
    with pytest.raises(InputError, match="units.time_h: derived"):  # a value given with the overrides is checked
        sc.with_overrides({"materials.tissue.viscosity": 2e5, "units.time_h": sc.units["time_h"]})
