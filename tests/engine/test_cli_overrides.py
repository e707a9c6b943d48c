"""``--set PATH=VALUE`` on run, check, demo and view, and what ``run`` says when it finishes."""

from __future__ import annotations

import tomllib

import pytest
from tiny_scenarios import TINY_DOUBLET

from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.overrides import apply_overrides, parse_value
from spherofuse.scenario import Scenario

TINY = TINY_DOUBLET

SETS = ["--set", "spheroids.*.particles=40", "--set", "materials.cells.youngs_modulus=2",
        "--set", "solver.frames=2"]


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def test_values_are_read_as_toml():
    assert parse_value("400") == 400 and parse_value("2.5") == 2.5 and parse_value("true") is True
    assert parse_value("[0, 0, 1]") == [0, 0, 1] and parse_value('"a b"') == "a b"
    assert parse_value("my_run") == "my_run"          # not TOML: a bare string


def test_wildcards_resolve_like_study_files(tiny):
    sc = apply_overrides(Scenario.from_toml(tiny), ["spheroids.*.radius=0.9", "spheroids.1.radius=0.8"])
    assert [s["radius"] for s in sc.spheroids] == [0.9, 0.8]      # later items win


def test_run_records_the_values_and_round_trips(tiny, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(out), *SETS]) == 0
    err = capsys.readouterr().err
    resolved = tomllib.loads((out / "scenario.toml").read_text())
    assert [s["particles"] for s in resolved["spheroids"]] == [40, 40]
    assert resolved["materials"]["cells"]["youngs_modulus"] == 2
    assert resolved["solver"]["frames"] == 2
    # the run folder's scenario.toml reproduces the overridden scenario exactly; check --set prints the same
    assert Scenario.from_toml(out / "scenario.toml").data == apply_overrides(
        Scenario.from_toml(tiny), [SETS[i] for i in range(1, len(SETS), 2)]).data
    assert main(["check", str(tiny), *SETS]) == 0
    printed = capsys.readouterr().out
    assert tomllib.loads(printed) == resolved
    # the run says its result: centre distance, contact, class and volume
    last = err.strip().splitlines()[-1]
    assert last.startswith("final state (frame 2, time ")
    for word in ("centre distance", "contact", "fusion class", "volume"):
        assert word in last, last


def test_demo_takes_set(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "-q", "--set", "solver.frames=1", "--set", "spheroids.*.particles=20"]) == 0
    resolved = tomllib.loads((out / "scenario.toml").read_text())
    assert resolved["solver"]["frames"] == 1 and resolved["spheroids"][0]["particles"] == 20


@pytest.mark.parametrize("item, message", [
    ("materials.cells.youngs_moduls=2", "--set: materials.cells.youngs_moduls: no such parameter; valid:"),
    ("spheroids.*.particlez=4", "--set: spheroids.*.particlez: no such parameter"),
    ("materials.cells.youngs_modulus=-1", "materials.cells.youngs_modulus"),
    ("solver.frames=many", "solver.frames"),
    ("solver.frames", "--set: 'solver.frames' is not PATH=VALUE"),
])
def test_bad_values_exit_2_and_write_nothing(tiny, tmp_path, capsys, item, message):
    out = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(out), "-q", "--set", item]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()
    with pytest.raises(InputError):
        apply_overrides(Scenario.from_toml(tiny), [item])


def test_view_set_needs_a_scenario(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    assert main(["view", str(run), "--set", "solver.frames=2", "--seconds", "0"]) == 2
    assert "--set" in capsys.readouterr().err


def test_view_set_runs_the_overridden_scenario(tiny, tmp_path):
    import argparse

    from spherofuse.viz.cli import _view_target

    args = argparse.Namespace(target=str(tiny), overrides=["materials.cells.youngs_modulus=3"], out=None,
                              plugin=[])
    target, text = _view_target(args)
    assert target == tiny                # the real input: force never replaces its folder; no temporary copy
    assert Scenario.from_toml_string(text).materials["cells"]["youngs_modulus"] == 3
    assert args.out is None              # the workspace defaults to view_runs/<the user's file name>


def test_first_run_says_it_compiles(tmp_path, monkeypatch):
    """A cold Numba cache (no index file for the neighbour search or the material's forces) is announced."""
    from spherofuse.commands import _compile_notice

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    package = tmp_path / "pkg"
    (package / "forces").mkdir(parents=True)
    for f in ("neighbors.py", "forces/elastic.py", "forces/fluid.py"):
        (package / f).write_text("")
    solid = Scenario.default()
    assert "compiling the numerical kernels once" in _compile_notice(solid, package)
    (package / "__pycache__").mkdir()
    (package / "__pycache__" / "neighbors.neighbour_list-90.py311.nbi").write_bytes(b"")
    assert _compile_notice(solid, package)                      # the solid's forces are not cached yet
    (package / "forces" / "__pycache__").mkdir()
    (package / "forces" / "__pycache__" / "elastic.compute-12.py311.nbi").write_bytes(b"")
    assert _compile_notice(solid, package) == ""
    fluid = solid.with_overrides({"materials.cells.model": "fluid"})
    assert _compile_notice(fluid, package)                      # a fluid run compiles its own kernels


def test_result_sentence_for_doublets_and_sheets():
    from spherofuse.analysis.summary import describe

    doublet = {"n_spheroids": 2, "com_distance_0_1": 1.5, "contact_length": 1.2, "fusion_angle_deg": 40.0,
               "fusion_class": "medium", "volume": 7.5}
    assert describe(doublet) == ("centre distance 1.5 length units, contact 1.2 length units, fusion angle 40.0°, "
                                 "fusion class medium, volume 7.5 length units³")
    physical = dict(doublet, contact_length_um=120.0, volume_um3=7.5e6)
    assert "contact 120 µm" in describe(physical) and "volume 7.5e+06 µm³" in describe(physical)
    sheet = {"n_spheroids": 3, "n_touching_pairs": 2, "pair_0_1_fusion_class": "complete",
             "pair_0_2_fusion_class": "low", "pair_1_2_fusion_class": "none", "com_distance_0_1": 1.1,
             "com_distance_0_2": 1.9, "volume": 12.0}
    assert describe(sheet) == ("3 spheroids, 2 pairs in contact, fused pairs: 1 complete, 1 low, closest centre "
                               "distance 1.1 length units, volume 12 length units³")


def test_cold_cache_compiles_first_and_says_so(tiny, tmp_path, capsys, monkeypatch):
    """With a cold cache the run compiles on one unwritten frame first, then runs as usual."""
    from spherofuse import commands

    monkeypatch.setattr(commands, "_compile_notice", lambda scenario: "compiling the numerical kernels once ...")
    calls = []
    real = commands._warm_up
    monkeypatch.setattr(commands, "_warm_up", lambda sc: calls.append(sc.digest()) or real(sc))
    out = tmp_path / "run"
    assert main(["run", str(tiny), "--out", str(out), "--set", "solver.frames=2"]) == 0
    err = capsys.readouterr().err
    assert "compiling the numerical kernels once ... done in" in err
    assert calls == [Scenario.from_toml(out / "scenario.toml").digest()]     # the scenario that was run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "tiny.toml"]      # the warm-up writes nothing
    assert main(["run", str(tiny), "--out", str(tmp_path / "quiet"), "-q", "--set", "solver.frames=2"]) == 0
    assert len(calls) == 1                                                  # -q: no notice, no warm-up
