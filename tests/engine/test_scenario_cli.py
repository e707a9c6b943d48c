"""Scenario validation and the core command line: one-line errors, exit status 2, nothing written."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tiny_scenarios import TINY_DOUBLET

from spherofuse import __version__
from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.io.trajectory import load_trajectory
from spherofuse.scenario import Scenario, reference_markdown

GOOD = TINY_DOUBLET

BAD = [
    ("bogus = 1\n", "bogus: unknown key"),
    ("[solver]\ndtt = 0.1\n", "solver.dtt: unknown key; did you mean 'dt'? allowed keys: dt,"),
    ("[solver]\ndt = 0\n", 'solver.dt: got 0.0; allowed: "auto" or a finite number > 0'),
    ("[solver]\ndt = -0.01\n", "solver.dt"),
    ("[solver]\ndt = nan\n", "NaN and infinity are not allowed"),
    ("[solver]\nframes = 2.5\n", "solver.frames: got 2.5; allowed: an integer >= 1"),
    ("[solver]\nframes = \"many\"\n", "solver.frames"),
    ("[solver]\nframes = 2024-01-01\n", "solver.frames: got 2024-01-01; allowed"),      # as written, no repr
    ("[materials.cells]\npoisson_ratio = 0.5\n",
     "materials.cells.poisson_ratio: got 0.5; allowed: a finite number in (-1, 0.5)"),
    ("[materials.cells]\npoisson_ratio = -1.2\n", "materials.cells.poisson_ratio"),
    ("[materials.cells]\nyoungs_modulus = inf\n", "materials.cells.youngs_modulus"),
    ("[materials.cells]\nmodel = \"gel\"\n", "materials.cells.model: unknown value 'gel'; allowed: one of 'solid'"),
    ("[materials.cells]\nrest_density = true\n", "materials.cells.rest_density"),
]


def scenario_text(extra=""):
    # TOML tables may be reopened only once; merge the extra table into GOOD by replacing its header
    text = GOOD
    for line in extra.splitlines()[1:]:  # drop keys of GOOD that the extra table sets
        key = line.split("=")[0].strip()
        text = "\n".join(t for t in text.splitlines() if t.split("=")[0].strip() != key) + "\n"
    if extra.startswith("[solver]"):
        text = text.replace("[solver]\n", extra, 1)
    elif extra.startswith("[materials.cells]"):
        text = text.replace("[materials.cells]\n", extra, 1)
    else:
        text = extra + text
    return text


def test_good_scenario_resolves_with_defaults():
    sc = Scenario.from_toml_string(GOOD)
    assert sc.solver["dt"] == "auto"
    assert sc.materials["cells"]["poisson_ratio"] == 0.45
    # the resolved TOML round-trips exactly
    assert Scenario.from_toml_string(sc.to_toml()).data == sc.data


@pytest.mark.parametrize("extra,message", BAD)
def test_bad_scenarios_give_one_line_errors(extra, message):
    with pytest.raises(InputError) as err:
        Scenario.from_toml_string(scenario_text(extra))
    text = str(err.value)
    assert message in text
    assert "\n" not in text


@pytest.mark.parametrize("mutate,message", [
    (lambda d: d["spheroids"][0].update(radius=-1.0), "spheroids.0.radius"),
    (lambda d: d["spheroids"][0].update(radius=0.0), "spheroids.0.radius"),
    (lambda d: d["spheroids"][1].update(particles=10), "spheroids.1.particles: got 10; allowed: an integer >= 20"),
    (lambda d: d["spheroids"][1].update(material="bone"), "spheroids.1.material: unknown material 'bone'"),
    (lambda d: d["spheroids"][1].pop("centre"), "spheroids.1.centre: missing required key"),
    (lambda d: d["spheroids"][1].update(centre=[0.5, 0, 0]), "spheroids.1.centre: spheroid 1"),
    (lambda d: d["spheroids"][1].update(centre=[1, 2]), "spheroids.1.centre"),
    (lambda d: d.pop("materials"), "materials: at least one material"),
    (lambda d: d.update(spheroids=[]), "spheroids: at least one"),
])
def test_bad_spheroids(mutate, message):
    d = Scenario.default().to_dict()
    mutate(d)
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        Scenario.from_dict(d)


def test_with_overrides_rejects_unknown_parameter():
    with pytest.raises(InputError, match="materials.cells.youngs: no such parameter; valid: "):
        Scenario.default().with_overrides({"materials.cells.youngs": 2.0})


def test_reference_page_is_current():
    page = Path(__file__).resolve().parents[2] / "docs" / "scenario-reference.md"
    assert page.read_text(encoding="utf-8") == reference_markdown(), \
        "regenerate with: python -m spherofuse.scenario > docs/scenario-reference.md"


def run_cli(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_bad_input_exit_2_nothing_written(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(scenario_text("[solver]\ndt = -1\n"))
    out = tmp_path / "out"
    code, _, err = run_cli(["run", str(bad), "--out", str(out), "-q"], capsys)
    assert code == 2
    assert err.count("\n") == 1 and "solver.dt" in err and "Traceback" not in err
    assert not out.exists()
    code, _, err = run_cli(["run", str(tmp_path / "missing.toml"), "--out", str(out)], capsys)
    assert code == 2 and "does not exist" in err


def test_cli_check_prints_resolved(tmp_path, capsys):
    good = tmp_path / "good.toml"
    good.write_text(GOOD)
    code, out, err = run_cli(["check", str(good)], capsys)
    assert code == 0
    assert "youngs_modulus = 1.0" in out and "poisson_ratio = 0.45" in out
    assert "valid" in err
    assert list(tmp_path.iterdir()) == [good]


def test_cli_run_writes_run_folder_and_refuses_overwrite(tmp_path, capsys):
    good = tmp_path / "good.toml"
    good.write_text(GOOD)
    out = tmp_path / "run"
    code, _, err = run_cli(["run", str(good), "--out", str(out)], capsys)
    assert code == 0, err
    assert {p.name for p in out.iterdir()} == {".spherofuse", "scenario.toml", "trajectory.h5", "metrics.csv",
                                               "run.log"}
    traj = load_trajectory(out)
    assert traj.n_frames == 4 and traj.positions.shape == (4, 60, 3)
    assert traj.attrs["spherofuse_version"] == __version__
    assert traj.attrs["seed"] == 1 and "git_commit" in traj.attrs
    assert Scenario.from_toml_string(traj.attrs["scenario_toml"]).data == Scenario.from_toml(out / "scenario.toml").data
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    for col in ("frame", "time", "com_distance_0_1", "kinetic_energy", "mean_density", "max_abs_J_minus_1"):
        assert col in header
    before = (out / "trajectory.h5").stat().st_mtime_ns
    code, _, err = run_cli(["run", str(good), "--out", str(out), "-q"], capsys)
    assert code == 2 and "--force" in err
    assert (out / "trajectory.h5").stat().st_mtime_ns == before
    code, _, err = run_cli(["run", str(good), "--out", str(out), "-q", "--force"], capsys)
    assert code == 0


def test_physical_units_are_reported(tmp_path, capsys):
    good = tmp_path / "units.toml"
    good.write_text(GOOD + "\n[units]\nlength_um = 150.0\ntime_h = 0.5\nstress_pa = 200.0\n")
    out = tmp_path / "run"
    assert run_cli(["run", str(good), "--out", str(out), "-q"], capsys)[0] == 0
    header = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "time_h" in header and "com_distance_0_1_um" in header
    assert load_trajectory(out).units == {"system": "physical", "length_um": 150.0, "time_h": 0.5, "stress_pa": 200.0}


def test_too_large_dt_is_refused_before_running(tmp_path, capsys):
    bad = tmp_path / "unstable.toml"
    bad.write_text(scenario_text("[solver]\ndt = 2.0\n").replace("youngs_modulus = 1.0", "youngs_modulus = 50.0"))
    out = tmp_path / "run"
    code, _, err = run_cli(["run", str(bad), "--out", str(out), "-q"], capsys)
    assert code == 2 and err.count("\n") <= 1 and "solver.dt: 2 is above the stable step" in err
    assert not out.exists()


def test_unstable_run_stops_with_frame_and_cause(tmp_path, capsys):
    # below the stable step a run goes unstable only through a check: here the runaway-energy one
    bad = tmp_path / "unstable.toml"
    bad.write_text(scenario_text("[solver]\nmax_kinetic_energy = 1e-9\n"))
    out = tmp_path / "run"
    code, _, err = run_cli(["run", str(bad), "--out", str(out), "-q"], capsys)
    assert code == 1
    assert "frame" in err and "dt" in err and "kept" in err
    traj = load_trajectory(out)
    assert 1 <= traj.n_frames < 4  # the frames before the failure are kept and readable
    assert np.isfinite(traj.positions).all()
    assert "UNSTABLE" in (out / "run.log").read_text()


def test_version_and_help():
    done = subprocess.run([sys.executable, "-m", "spherofuse", "--version"], capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == f"spherofuse {__version__}"
    done = subprocess.run([sys.executable, "-m", "spherofuse", "run"], capture_output=True, text=True)
    assert done.returncode == 2 and "Traceback" not in done.stderr


def test_resolved_scenario_with_awkward_names_parses_back_and_reproduces(tmp_path):
    from spherofuse.simulation import run_scenario

    names = ["my cells", "a.b", 'q"uote', "Zellen ü 細胞"]
    raw = {"name": "names: \"quoted\" & ü", "solver": {"frames": 2, "steps_per_frame": 2},
           "materials": {n: {"youngs_modulus": 1.0 + k} for k, n in enumerate(names)},
           "spheroids": [{"name": f"s {n}", "centre": [3.0 * k, 0.0, 0.0], "radius": 1.0, "particles": 30,
                          "material": n} for k, n in enumerate(names)]}
    sc = Scenario.from_dict(raw)
    first = run_scenario(sc, tmp_path / "a")
    back = Scenario.from_toml(first / "scenario.toml")
    assert back.data == sc.data and list(back.materials) == names
    second = run_scenario(back, tmp_path / "b")
    ta, tb = load_trajectory(first), load_trajectory(second)
    assert np.array_equal(ta.positions, tb.positions) and np.array_equal(ta.velocities, tb.velocities)


def test_threads_above_the_available_are_capped_and_said(tmp_path, capsys):
    """solver.threads beyond NUMBA_NUM_THREADS runs on what is there and says so (stderr and run.log)."""
    import numba

    good = tmp_path / "good.toml"
    good.write_text(GOOD)
    out = tmp_path / "run"
    asked = numba.config.NUMBA_NUM_THREADS + 3
    code, _, err = run_cli(["run", str(good), "--out", str(out), "--set", f"solver.threads={asked}"], capsys)
    assert code == 0, err
    assert f"solver.threads {asked} asked, {numba.config.NUMBA_NUM_THREADS} used" in err
    assert f"({asked} asked; NUMBA_NUM_THREADS" in (out / "run.log").read_text()


def test_spheroids_sampled_at_very_different_spacings_are_refused():
    # the interactions take one spacing (the median): a spheroid sampled 100x finer sat inside the others'
    # Lennard-Jones core and the forces diverged at the automatic step; within 4x is allowed
    base = Scenario.default().to_dict()
    base["spheroids"][1].update(radius=0.01, particles=20, centre=[1.02, 0.0, 0.0])
    with pytest.raises(InputError, match=r"^spheroids\.0\.particles: spheroid 1 \(radius 0\.01, 20 particles\) is "
                                         r"sampled 58\.5x finer than spheroid 0 .* within 4x"):
        Scenario.from_dict(base)
    base["spheroids"][1].update(radius=0.5, particles=100, centre=[1.6, 0.0, 0.0])  # 2x finer: accepted
    Scenario.from_dict(base)
