"""``--force`` removes only what spherofuse wrote: the marker lists the entries each verb wrote, and a user's
own file dropped into a spherofuse folder is never deleted (refused with one line, nothing changed).  Names the
run folder's files cannot hold are refused at validation, and dotted paths never raise a traceback."""

from __future__ import annotations

from pathlib import Path

from fault_tools import TINY_SCENARIO

from spherofuse.io.files import MARKER, marker_of, prepare_output_dir, record_prepared
from spherofuse.scenario import Scenario


def test_prepared_folder_records_what_was_written_and_force_keeps_foreign_files(verb, tmp_path):
    out = prepare_output_dir(tmp_path / "res", purpose="plot")
    (out / "fig.svg").write_text("<svg/>")
    record_prepared()
    assert marker_of(out)["entries"] == ["fig.svg"]
    (out / "my_fig.svg").write_text("mine")  # the user's own, written later
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    line = verb.refused(["run", scen, "--out", out, "--force", "-q"], watch=[out])
    assert "my_fig.svg" in line and "not written by spherofuse" in line
    (out / "my_fig.svg").unlink()
    code, _, err = verb(["run", scen, "--out", out, "--force", "-q"])  # only ours left: replaced
    assert code == 0, err
    assert not (out / "fig.svg").exists()
    assert {"trajectory.h5", "metrics.csv", "run.log", "scenario.toml"} <= set(marker_of(out)["entries"])


def test_measure_force_keeps_a_users_files_in_overlays(verb, tmp_path):
    import numpy as np
    import tifffile

    yy, xx = np.mgrid[0:120, 0:180].astype(float)
    disc = (np.hypot(xx - 65, yy - 60) < 32) | (np.hypot(xx - 115, yy - 60) < 32)
    img = tmp_path / "d.tif"
    tifffile.imwrite(img, np.where(disc, 200, 20).astype(np.uint8))
    out = tmp_path / "m"
    code, _, err = verb(["measure", img, "--pixel-size", "1", "--out", out, "-q"])
    assert code == 0, err
    assert marker_of(out / "overlays")["entries"] == ["d_overlay.png"]
    (out / "overlays" / "user_notes.png").write_bytes(b"mine")
    (out / "overlays" / "keep").mkdir()
    (out / "overlays" / "keep" / "k.txt").write_text("mine")
    line = verb.refused(["measure", img, "--pixel-size", "1", "--out", out, "--force", "-q"], watch=[out])
    assert "overlays/user_notes.png" in line and "overlays/keep/" in line, line
    (out / "overlays" / "user_notes.png").unlink()
    (out / "overlays" / "keep" / "k.txt").unlink()
    (out / "overlays" / "keep").rmdir()
    code, _, err = verb(["measure", img, "--pixel-size", "1", "--out", out, "--force", "-q"])
    assert code == 0, err
    assert sorted(p.name for p in (out / "overlays").glob("*.png")) == ["d_overlay.png"]


def test_run_folder_keeps_a_users_file_in_its_render_folder(verb, tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    run = tmp_path / "run"
    code, _, err = verb(["run", scen, "--out", run, "-q"])
    assert code == 0, err
    sub = prepare_output_dir(run / "render", purpose="render")  # a verb's sub-folder of the run folder
    (sub / "frame_0000.png").write_bytes(b"png")
    record_prepared()
    assert "render" in marker_of(run)["entries"]
    (sub / "notes.txt").write_text("x")
    line = verb.refused(["run", scen, "--out", run, "--force", "-q"], watch=[run])
    assert "render/" in line
    (sub / "notes.txt").unlink()
    code, _, err = verb(["run", scen, "--out", run, "--force", "-q"])
    assert code == 0, err
    assert not (run / "render").exists()


def test_marker_without_a_list_replaces_nothing(verb, tmp_path):
    """A marker that lists nothing (written by hand, or an older spherofuse) never lets force delete files."""
    out = tmp_path / "old"
    out.mkdir()
    (out / MARKER).write_text('{"written_by": "spherofuse", "purpose": "run"}\n')
    (out / "data.csv").write_text("a\n")
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    verb.refused(["run", scen, "--out", out, "--force", "-q"], watch=[out], contains="data.csv")


def _with_material(name_toml: str) -> str:
    return TINY_SCENARIO.replace("[materials.cells]", f"[materials.{name_toml}]").replace(
        'material = "cells"', f"material = {name_toml}")


def test_dotted_material_name_resolves_for_set_and_star(verb, tmp_path):
    """[materials."a.b"]: the dotted path matches the longest name; no traceback, no contradiction."""
    scen = tmp_path / "m_dot.toml"
    scen.write_text(_with_material('"a.b"'))
    for path in ("materials.a.b.youngs_modulus", "materials.*.youngs_modulus"):
        code, out, err = verb(["check", scen, "--set", f"{path}=2"])
        assert code == 0, err
        assert Scenario.from_toml_string(out).materials["a.b"]["youngs_modulus"] == 2.0
    verb.refused(["check", scen, "--set", "materials.a.youngs_modulus=2"], contains="no such parameter")


def test_control_character_in_a_name_is_refused_before_a_run(verb, tmp_path):
    scen = tmp_path / "nul.toml"
    scen.write_text(_with_material('"a\\u0000b"'))
    verb.refused(["check", scen], contains="control character")
    verb.refused(["run", scen, "--out", tmp_path / "r", "-q"], absent=[tmp_path / "r"], contains="control")
    scen.write_text(TINY_SCENARIO.replace('particles = 20\nmaterial = "cells"\n',
                                          'particles = 20\nmaterial = "cells"\nname = "x\\ty"\n', 1))
    verb.refused(["check", scen], contains="spheroids.0.name")


def test_unknown_parameter_message_is_short(verb, tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(TINY_SCENARIO)
    line = verb.refused(["check", scen, "--set", "materials.nope.youngs_modulus=2"])
    assert "more" in line and line.count(",") <= 12
    sc = Scenario.from_toml(scen)
    try:
        sc.with_overrides({"materials.nope.x": 1})
    except Exception as exc:  # noqa: BLE001
        assert type(exc).__name__ == "InputError" and "more" in str(exc)
    else:
        raise AssertionError("unknown path accepted")


def test_view_with_set_never_replaces_the_inputs_folder(verb, tmp_path):
    vf = tmp_path / "vf2"
    vf.mkdir()
    (vf / "scenario.toml").write_text(TINY_SCENARIO)
    (vf / "trajectory.h5").write_bytes(b"keep")
    (vf / MARKER).write_text('{"written_by": "spherofuse", "purpose": "run", "entries": ["trajectory.h5", '
                             '"scenario.toml"]}\n')
    import tempfile

    before = set(Path(tempfile.gettempdir()).glob("spherofuse-view-*"))
    verb.refused(["view", vf / "scenario.toml", "--out", vf, "--force", "--set", "solver.frames=3",
                  "--seconds", "0", "--port", "0", "-q"], watch=[vf], contains="holds the input")
    assert set(Path(tempfile.gettempdir()).glob("spherofuse-view-*")) == before


def test_view_validates_the_scenario_before_creating_anything(verb, tmp_path):
    ws = tmp_path / "ws"
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY_SCENARIO.replace('model = "solid"', 'model = "solid"\nyoungs_modulus = -1.0'))
    args = ["--out", ws, "--seconds", "0", "--port", "0", "-q"]
    verb.refused(["view", bad, *args], absent=[ws], contains="youngs_modulus")
    good = tmp_path / "s.toml"
    good.write_text(TINY_SCENARIO)
    (tmp_path / "notpy.txt").write_text("x")
    verb.refused(["view", good, "--plugin", tmp_path / "notpy.txt", *args], absent=[ws], contains="plugin")
    (tmp_path / "boom.py").write_text("raise RuntimeError('boom')\n")
    verb.refused(["view", good, "--plugin", tmp_path / "boom.py", *args], absent=[ws], contains="boom")


def test_view_loads_plugins_before_set_and_needs_them(verb, tmp_path):
    plugins = Path(__file__).resolve().parents[2] / "examples" / "plugins"
    scen = plugins / "uniform_field.toml"
    verb.refused(["view", scen, "--out", tmp_path / "ws0", "--seconds", "0", "--port", "0", "-q"],
                 absent=[tmp_path / "ws0"], contains="uniform_field")
    code, _, err = verb(["view", scen, "--plugin", plugins / "uniform_field.py", "--set", "solver.frames=3",
                         "--out", tmp_path / "ws1", "--seconds", "0", "--port", "0", "-q"])
    assert code == 0, err
    assert "frames = 3" in (tmp_path / "ws1" / "run-1.input.toml").read_text()
