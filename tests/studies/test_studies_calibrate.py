"""Calibration recovers a known parameter from a synthetic target made by the simulator; sensitivity ranks."""

import json
import textwrap

import pandas as pd
import pytest

from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.scenario import Scenario
from spherofuse.simulation import run_scenario
from spherofuse.studies.calibrate import load_calibration, run_calibration
from spherofuse.studies.sensitivity import run_sensitivity

TRUE_PULL = 0.05
TIMES = [0.5, 1.0, 2.0]


@pytest.fixture(scope="module")
def synthetic_target(tmp_path_factory):
    """com distance at three times of a tiny doublet with pull strength 0.05 (20 frames of 10 steps)."""
    tmp = tmp_path_factory.mktemp("truth")
    sc = Scenario.default().with_overrides({"spheroids.0.particles": 20, "spheroids.1.particles": 20,
                                            "solver.frames": 20, "interactions.pull.strength": TRUE_PULL})
    m = pd.read_csv(run_scenario(sc, tmp / "truth") / "metrics.csv").set_index("time")
    return [float(m.com_distance_0_1.loc[t]) for t in TIMES], float(m.com_distance_0_1.iloc[-1])


def target_file(tmp_path, values, final, trials=16):
    p = tmp_path / "target.toml"
    p.write_text(textwrap.dedent(f"""
    [calibration]
    name = "pull"
    trials = {trials}
    seed = 3

    [fixed]
    "spheroids.*.particles" = 20
    "solver.frames" = 20

    [[parameters]]
    parameter = "interactions.pull.strength"
    min = 0.01
    max = 0.1

    [[targets]]            # measurements at given times
    metric = "com_distance_0_1"
    times = {TIMES}
    values = {values}
    sd = 0.002

    [[targets]]            # and a final shape
    metric = "com_distance_0_1"
    final = {final}
    sd = 0.002
    """), encoding="utf-8")
    return p


def test_calibration_recovers_pull_strength(tmp_path, synthetic_target, capsys):
    values, final = synthetic_target
    path = target_file(tmp_path, values, final)
    report = run_calibration(path, tmp_path / "cal", in_process=True, quiet=True)
    best = report["best_parameters"]["interactions.pull.strength"]
    # 16 CMA-ES trials (the default sampler) over a tenfold range: the best trial within 5 % of the truth, and
    # the quadratic fit of chi^2 over the best trials within 2 % (the target is noise-free: the fit is near exact)
    assert best == pytest.approx(TRUE_PULL, rel=0.05)
    c = report["constraints"]["interactions.pull.strength"]
    assert c["quadratic"]["centre"] == pytest.approx(TRUE_PULL, rel=0.02)
    assert c["verdict"] == "well constrained" and c["quadratic"]["sd"] < 0.005
    assert report["complete"] == 16
    for name in ("calibration.json", "best_scenario.toml", "trials.csv", "trials.parquet", "fit.png"):
        assert (tmp_path / "cal" / name).stat().st_size > 0
    assert Scenario.from_toml(tmp_path / "cal" / "best_scenario.toml").get("interactions.pull.strength") == best
    # a restart restores the finished trials and runs only the extra ones
    report2 = run_calibration(path, tmp_path / "cal", trials=18, in_process=True, quiet=True)
    assert report2["complete"] == 18
    log = (tmp_path / "cal" / "study.log").read_text()
    assert log.count(" chi2 ") == 18
    assert json.loads((tmp_path / "cal" / "calibration.json").read_text())["trials"] == 18


def test_calibration_bad_input(tmp_path, synthetic_target, capsys):
    values, final = synthetic_target
    p = target_file(tmp_path, values, final)
    p.write_text(p.read_text().replace('metric = "com_distance_0_1"\ntimes', 'metric = "lenght"\ntimes'))
    with pytest.raises(InputError, match="targets.0.metric: lenght: not a metrics.csv column"):
        load_calibration(p)
    p.write_text(p.read_text().replace("max = 0.1", "max = 0.001"))
    assert main(["calibrate", str(p), "--out", str(tmp_path / "o"), "--in-process"]) == 2
    assert "empty range" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("parameter, lo, hi, message", [
    ("interactions.contact.stiffness", 1.0, 20.0, "allowed: a finite number in (0, 10]"),
    ("interactions.pull.stop_at_merged", 0.0, 1.0, "allowed: a boolean"),                     # no range at all
    ("solver.threads", -4.0, 2.0, "solver.threads: got -4"),
])
def test_calibration_ranges_checked_against_the_scenario_before_any_trial(tmp_path, synthetic_target, capsys,
                                                                          parameter, lo, hi, message):
    """A range the scenario does not allow is refused up front (exit 2, nothing written), as sweep does,
    instead of trials failing one by one (hostile review)."""
    values, final = synthetic_target
    p = target_file(tmp_path, values, final)
    p.write_text(p.read_text().replace('parameter = "interactions.pull.strength"\n    min = 0.01\n    max = 0.1',
                                       f'parameter = "{parameter}"\n    min = {lo}\n    max = {hi}')
                 .replace('parameter = "interactions.pull.strength"\nmin = 0.01\nmax = 0.1',
                          f'parameter = "{parameter}"\nmin = {lo}\nmax = {hi}'))
    assert parameter in p.read_text()
    assert main(["calibrate", str(p), "--out", str(tmp_path / "o"), "--in-process"]) == 2
    err = capsys.readouterr().err
    assert "parameters.0" in err and message in err, err
    assert not (tmp_path / "o").exists()


def test_sensitivity_ranks_pull_above_stiffness(tmp_path):
    p = tmp_path / "sens.toml"
    p.write_text(textwrap.dedent("""
    [study]
    name = "sens"

    [fixed]
    "spheroids.*.particles" = 20
    "solver.frames" = 5
    "solver.dt" = 0.01     # a fixed step: with "auto" the stiffness would also change the step (a numerical effect)

    [[axes]]
    parameter = "materials.cells.youngs_modulus"
    name = "E"
    min = 0.5
    max = 3.5

    [[axes]]
    parameter = "interactions.pull.strength"
    name = "G"
    min = 0.01
    max = 0.1

    [sensitivity]
    method = "morris"
    samples = 4
    outputs = ["final_com_distance_0_1"]
    """), encoding="utf-8")
    table = run_sensitivity(p, tmp_path / "morris", in_process=True, quiet=True)
    row = table.set_index("parameter")
    # over 0.5 time units the approach is driven by the pull; the stiffness barely moves the centres
    assert row.loc["G", "mu_star"] > 100 * row.loc["E", "mu_star"]
    assert row.loc["G", "mu"] < 0  # more pull, smaller final distance
    assert (tmp_path / "morris" / "sensitivity.png").stat().st_size > 1000
    table = run_sensitivity(p, tmp_path / "sobol", method="sobol", samples=4, in_process=True, quiet=True)
    row = table.set_index("parameter")
    # N = 4 base samples leave the estimators' error at a few tenths (SALib's ST_conf): test the ranking and
    # that the stiffness' index is nil, not the exact value 1 of the pull's total index
    assert row.loc["G", "ST"] > 0.3 and row.loc["E", "ST"] < 0.01
    res = pd.read_csv(tmp_path / "sobol" / "results.csv")
    assert len(res) == 4 * (2 + 2)  # Saltelli: N (d + 2) runs without second-order indices


def test_search_explores_then_refines_with_cmaes():
    """Optuna's samplers on a cheap objective: TPE explores, then CMA-ES (warm-started) refines; CMA-ES alone."""
    import optuna

    from spherofuse.studies.calibrate.search import Search, run_search
    from spherofuse.studies.spec import Axis

    params = [Axis(name="G", paths=["interactions.pull.strength"], lo=0.01, hi=0.1, scale="log"),
              Axis(name="E", paths=["materials.cells.youngs_modulus"], lo=0.5, hi=3.5)]

    def chi2(p):  # a narrow valley, minimum 0 at G = 0.03, E = 1
        return (1e3 * (p["G"] / (0.6 + 0.4 * p["E"]) - 0.03)) ** 2 + (p["E"] - 1.0) ** 2

    mixed = Search(params, 30, "tpe", seed=2, refine=0.4)
    study = run_search(mixed, chi2, 30, parallel=2)
    assert mixed.n_explore == 18 and mixed.refining
    assert isinstance(study.sampler, optuna.samplers.CmaEsSampler) and len(study.trials) == 30
    cma = Search(params, 30, "cmaes", seed=2)
    run_search(cma, chi2, 30, parallel=2)
    assert not cma.refining and cma.best_value < 2.0
    # a restored trial must lie in the search space; failed ones are kept as failed
    assert mixed.inside({"G": 0.05, "E": 1.0}) and not mixed.inside({"G": 0.5, "E": 1.0})
    assert not mixed.inside({"G": 0.05})
    fresh = Search(params, 5, "tpe", seed=1)
    fresh.restore({"G": 0.05, "E": 1.0}, 3.0)
    fresh.restore({"G": 0.02, "E": 2.0}, None)
    assert fresh.best_value == 3.0 and [t.state.name for t in fresh.study.trials] == ["COMPLETE", "FAIL"]
