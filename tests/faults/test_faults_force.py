"""``--force`` replaces only what spherofuse made: never the working folder, a parent of it or of an input, home,
or a folder (or file) with other contents; without ``--force`` the refusal says what the folder holds."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from fault_tools import TINY_SCENARIO, snapshot

from spherofuse.io.files import MARKER, marker_of, write_marker

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _project(tmp_path) -> Path:
    """A user's project folder: sources, notes and a scenario."""
    p = tmp_path / "project"
    (p / "src").mkdir(parents=True)
    (p / "src" / "model.py").write_text("print('my work')\n")
    (p / "notes.md").write_text("do not delete\n")
    (p / "s.toml").write_text(TINY_SCENARIO)
    return p


def test_force_in_the_working_folder_deletes_nothing(verb, tmp_path, monkeypatch):
    """The reported disaster: ``cd myproject && spherofuse run s.toml --out . --force``."""
    project = _project(tmp_path)
    monkeypatch.chdir(project)
    line = verb.refused(["run", "s.toml", "--out", ".", "--force", "-q"], watch=[project])
    assert "not written by spherofuse" in line or "working folder" in line
    write_marker(project, "run")  # even a marked working folder is never emptied
    line = verb.refused(["run", "s.toml", "--out", ".", "--force", "-q"], watch=[project])
    assert "working folder" in line


def test_refusal_without_force_says_what_the_folder_holds(verb, tmp_path):
    project = _project(tmp_path)
    line = verb.refused(["run", project / "s.toml", "--out", project, "-q"], watch=[project])
    assert "notes.md" in line and "s.toml" in line and "src/" in line and "--force" not in line
    run = tmp_path / "old"
    run.mkdir()
    (run / "trajectory.h5").write_bytes(b"x")
    write_marker(run, "run")
    line = verb.refused(["run", project / "s.toml", "--out", run, "-q"], watch=[run])
    assert "results of spherofuse run" in line and "trajectory.h5" in line and "--force" in line


def test_force_never_replaces_home_or_a_parent_of_the_working_folder(verb, tmp_path, monkeypatch):
    home = tmp_path / "home"
    (home / "work").mkdir(parents=True)
    (home / ".bashrc").write_text("# mine\n")
    write_marker(home)
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    monkeypatch.setenv("HOME", str(home))
    line = verb.refused(["run", scen, "--out", home, "--force", "-q"], watch=[home])
    assert "home" in line
    monkeypatch.chdir(home / "work")
    line = verb.refused(["run", scen, "--out", home, "--force", "-q"], watch=[home])
    assert "holds the working folder" in line or "home" in line


def test_force_never_replaces_a_folder_holding_an_input(verb, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    write_marker(run, "run")
    (run / "s.toml").write_text(TINY_SCENARIO)
    line = verb.refused(["run", run / "s.toml", "--out", run, "--force", "-q"], watch=[run])
    assert "holds the input" in line


def test_force_never_replaces_a_folder_with_a_layout_input(verb, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    write_marker(run, "run")
    (run / "plan.csv").write_text("x,y,z,radius\n-1.05,0,0,1\n1.05,0,0,1\n")
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO.split("[[spheroids]]")[0]
                    + f'\n[layout]\nkind = "csv"\nfile = "{run / "plan.csv"}"\nmaterial = "cells"\n')
    line = verb.refused(["run", scen, "--out", run, "--force", "-q"], watch=[run])
    assert "holds the input" in line


def test_force_replaces_a_folder_spherofuse_made(verb, tmp_path):
    """Positive control: a run folder written by ``run`` is replaced by ``run --force``."""
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    out = tmp_path / "run"
    assert verb(["run", scen, "--out", out, "-q"])[0] == 0
    assert marker_of(out)["purpose"] == "run"
    (out / "render").mkdir()  # results of later verbs inside it are spherofuse's too
    write_marker(out / "render", "render")
    code, _, err = verb(["run", scen, "--out", out, "-q", "--force"])
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "scenario.toml", "trajectory.h5",
                                                            "metrics.csv", "run.log"])


def _foreign(tmp_path) -> Path:
    d = tmp_path / "foreign"
    d.mkdir()
    (d / "thesis.tex").write_text("\\documentclass{article}\n")
    return d


WRITERS = {
    "run": lambda run, d, s: ["run", s, "--out", d, "-q"],
    "demo": lambda run, d, s: ["demo", "--out", d, "-q"],
    "render": lambda run, d, s: ["render", run, "--out", d, "-q", "--no-video", "--size", "64x64"],
    "plot": lambda run, d, s: ["plot", run, "--out", d, "-q"],
    "compare": lambda run, d, s: ["compare", "--in-vitro", d.parent / "vitro.csv", "--in-silico", run, "--out", d],
    "view": lambda run, d, s: ["view", s, "--out", d, "--port", "0", "--seconds", "0", "-q"],
    "sweep": lambda run, d, s: ["sweep", EXAMPLES / "studies" / "table1.toml", "--out", d, "--in-process", "-q"],
    "sensitivity": lambda run, d, s: ["sensitivity", EXAMPLES / "studies" / "table1_sensitivity.toml", "--out", d,
                                      "--in-process", "-q"],
    "calibrate": lambda run, d, s: ["calibrate", EXAMPLES / "studies" / "calibrate_doublet.toml", "--out", d,
                                    "--in-process", "-q"],
}


@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
@pytest.mark.parametrize("name", sorted(WRITERS))
def test_every_writing_verb_keeps_a_foreign_folder(verb, synthetic_run, tmp_path, name, force):
    from test_faults_runs import VITRO

    (tmp_path / "vitro.csv").write_text(VITRO)
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    d = _foreign(tmp_path)
    argv = WRITERS[name](synthetic_run, d, scen) + (["--force"] if force else [])
    line = verb.refused(argv, watch=[d, synthetic_run])
    assert "not written by spherofuse" in line and "thesis.tex" in line


def test_single_file_outputs_replace_only_their_own(verb, synthetic_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(synthetic_run, run)
    mine = tmp_path / "page.html"
    mine.write_text("<html>my own page</html>")
    verb.refused(["report", run, "--out", mine, "--force", "-q"], watch=[tmp_path], contains="not written by")
    assert verb(["report", run, "--out", tmp_path / "r.html", "-q"])[0] == 0
    assert verb(["report", run, "--out", tmp_path / "r.html", "-q", "--force"])[0] == 0  # its own: replaced
    (run / "morphology.csv").write_text("my,own,table\n1,2,3\n")
    verb.refused(["analyze", run, "--force", "-q"], watch=[run], contains="not written by")
    (run / "morphology.csv").unlink()
    (run / "surfaces").mkdir(exist_ok=True)
    (run / "surfaces" / "mine.obj").write_text("v 0 0 0\n")
    before = snapshot(run / "surfaces")
    verb.refused(["mesh", run, "--force", "-q"], watch=[run / "surfaces"], contains="not written by")
    assert snapshot(run / "surfaces") == before


def test_view_replaces_only_its_own_workspace(verb, tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    ws = tmp_path / "ws"
    ws.mkdir()
    write_marker(ws, "view")
    (ws / "run-1.input.toml").write_text(TINY_SCENARIO)
    verb.refused(["view", scen, "--out", ws, "--port", "0", "--seconds", "0", "-q"], watch=[ws],
                 contains="--force")
    line = verb.refused(["view", scen, "--out", tmp_path, "--force", "--port", "0", "--seconds", "0", "-q"],
                        watch=[tmp_path])
    assert "not written by" in line or "holds the input" in line


def test_force_keeps_the_previous_results_when_the_new_run_fails(verb, tmp_path):
    """``--force`` over a finished run, then the new run blows up: the finished run is put back unchanged and the
    failed run's frames are kept beside it in ``<out>.failed`` (nothing lost)."""
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    run = tmp_path / "run"
    code, _, err = verb(["run", scen, "--out", run, "-q"])
    assert code == 0, err
    before = snapshot(run)
    contents = {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}
    # a pull far too strong for the solid: the run fails in its first frames (exit 1, not an input error)
    code, _, err = verb(["run", scen, "--out", run, "--force", "-q", "--set", "interactions.pull.strength=1e6"])
    assert code == 1 and err.count("\n") == 1, err
    assert f"kept in {run}.failed" in err and f"{run} holds its previous results again" in err
    assert snapshot(run) == before
    assert {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()} == contents
    failed = Path(f"{run}.failed")
    assert (failed / "trajectory.h5").is_file() and marker_of(failed) is not None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "run.failed", "s.toml"]  # no backup left behind
    # a run that succeeds replaces the results, and leaves no hidden copy of the old ones
    code, _, err = verb(["run", scen, "--out", run, "--force", "-q", "--set", "solver.frames=2"])
    assert code == 0, err
    assert snapshot(run) != before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "run.failed", "s.toml"]
