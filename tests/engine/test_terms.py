"""Physical terms: the registry, a half-registered term, plug-ins (the uniform field), run after step."""

import re
from pathlib import Path

import numpy as np
import pytest

from spherofuse import registry
from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.forces.base import HOOKS, Term
from spherofuse.plugins import load_plugin
from spherofuse.scenario import Scenario, reference_markdown
from spherofuse.schema import Key
from spherofuse.simulation import Simulation, TermError

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "examples" / "plugins" / "uniform_field.py"
PLUGIN_SCENARIO = ROOT / "examples" / "plugins" / "uniform_field.toml"


@pytest.fixture
def clean_registry():
    """Restore the registry (and the plug-ins loaded) after the test."""
    from spherofuse import plugins

    registry.terms()
    terms, loaded = list(registry._TERMS), dict(plugins._LOADED)
    yield
    registry._TERMS[:] = terms
    plugins._LOADED.clear()
    plugins._LOADED.update(loaded)


def test_every_registered_term_is_complete_and_documented():
    page = reference_markdown()
    default = Scenario.default()
    names, tables = set(), set()
    for cls in registry.terms():
        assert registry._problem(cls) is None, cls
        assert cls.name not in names and cls.table not in tables or cls.table is None
        names.add(cls.name)
        tables.add(cls.table)
        if cls.table is None:
            continue
        assert f"## {cls.title or '[' + cls.table + ']'}\n" in page  # on the reference page ...
        assert cls.options(default) is not None  # ... and resolved with its defaults in every scenario
        assert set(cls.options(default)) == set(cls.keys)
        for key in cls.keys:
            assert f"| `{key}` |" in page
    assert {"solid", "fluid", "pull", "lennard_jones", "collisions", "links", "hydrogel"} <= names


def test_reference_page_names_the_tables_the_parser_accepts():
    # the [link] heading bug: every "## [interactions.X]" heading must be a table the scenario accepts
    page = reference_markdown()
    for line in page.splitlines():
        if line.startswith("## [interactions."):
            name = line[len("## [interactions."):].split("]")[0]
            Scenario.from_dict({**Scenario.default().to_dict(), "interactions": {name: {}}})
    assert "## [link]" not in page
    with pytest.raises(InputError, match="link: unknown key"):
        Scenario.from_dict({**Scenario.default().to_dict(), "link": {"enabled": True}})
    with pytest.raises(InputError, match="interactions.link: unknown interaction; allowed: pull, lennard_jones"):
        Scenario.from_dict({**Scenario.default().to_dict(), "interactions": {"link": {"enabled": True}}})


class _Complete(Term):
    name = "complete_term"
    table = "interactions.complete_term"
    keys = {"strength": Key("float", 0.0, "1", "A strength.")}

    @classmethod
    def setup(cls, scenario, state):
        return None

    def add_forces(self, state, force):
        pass


@pytest.mark.parametrize("change, why", [
    ({"setup": None}, "does not implement setup"),
    ({"add_forces": None}, "implements none of the stage hooks"),
    ({"name": "Bad Name"}, "must be lower-case"),
    ({"table": "forces.x"}, "must be 'interactions.NAME' or a top-level NAME"),
    ({"table": "solver"}, "belongs to the core scenario schema"),
    ({"keys": {}}, "declares no keys"),
    ({"keys": {"strength": 1.0}}, "keys must be a dict of spherofuse.schema.Key"),
    ({"table": None}, "declares keys but no table"),
    ({"metric_defaults": {"my_column": 0.0}}, "does not implement metrics"),
    ({"field_names": ("my_field",)}, "does not implement fields"),
    ({"name": "links"}, "name 'links' is already registered by spherofuse"),
    ({"table": "interactions.links"}, "table [interactions.links] is already registered"),
    ({"order": "first"}, "order 'first' must be an integer"),
    ({"order": True}, "order True must be an integer"),
    ({"keys": {"strength": Key("float", "notafloat")}}, "default of key 'strength' is invalid"),
    ({"keys": {"strength": Key("nonsense_type", 1.0)}},
     "kind 'nonsense_type' is unknown; allowed kinds: float, int, bool, str, vec3, float_or_auto, str_list"),
    ({"keys": {"strength": Key("number", 1.0)}}, "kind 'number' is unknown"),
    ({"metric_defaults": ["a"], "metrics": lambda self, st: {}}, "metric_defaults must be a dict"),
    ({"metric_defaults": {"my_column": "zero"}, "metrics": lambda self, st: {}}, "must be a number, got 'zero'"),
    ({"field_names": "my_field", "fields": lambda self, st: {}}, "must be a tuple of lower-case names"),
    ({"field_names": (3,), "fields": lambda self, st: {}}, "must be a tuple of lower-case names"),
    # a plug-in may not take over the engine's or another term's outputs
    ({"metric_defaults": {"kinetic_energy": 0.0}, "metrics": lambda self, st: {}},
     "metrics column 'kinetic_energy' belongs to the engine"),
    ({"metric_defaults": {"volume_ratio_0": 0.0}, "metrics": lambda self, st: {}},
     "metrics column 'volume_ratio_0' belongs to the engine"),
    ({"metric_defaults": {"n_links": 0}, "metrics": lambda self, st: {}},
     "metrics column 'n_links' is already reported by term 'links' (spherofuse)"),
    ({"field_names": ("density",), "fields": lambda self, st: {}}, "field 'density' belongs to the engine"),
])
def test_a_half_registered_term_is_refused(clean_registry, change, why):
    attrs = {}
    for k, v in change.items():
        if v is None:  # drop the hook: fall back to the base class
            attrs[k] = getattr(Term, k) if k != "setup" else Term.__dict__["setup"]
        else:
            attrs[k] = v
    cls = type("Broken", (_Complete,), attrs)
    with pytest.raises(InputError, match=re.escape(why)):
        registry.register_term(cls)
    assert cls not in registry.terms()


def test_a_registered_term_becomes_a_scenario_section(clean_registry):
    registry.register_term(_Complete)
    raw = {**Scenario.default().to_dict(), "interactions": {"complete_term": {"strength": 2.0}}}
    assert Scenario.from_dict(raw).interactions["complete_term"] == {"strength": 2.0}
    with pytest.raises(InputError, match="interactions.complete_term.strength: got 'x'"):
        Scenario.from_dict({**raw, "interactions": {"complete_term": {"strength": "x"}}})
    # a plug-in's table is resolved only where given: other scenarios are unchanged by loading it
    assert "complete_term" not in Scenario.default().interactions
    assert "## [interactions.complete_term]" in reference_markdown(include_plugins=True)
    assert "complete_term" not in reference_markdown()
    assert HOOKS[1] == "add_forces"


def test_uniform_field_plugin_moves_the_centre_of_mass_by_g_t2_over_2(clean_registry):
    assert load_plugin(PLUGIN) == ["uniform_field"]
    assert load_plugin(PLUGIN) == ["uniform_field"]  # loading again is harmless
    sc = Scenario.from_toml(PLUGIN_SCENARIO)
    g = np.asarray(sc.interactions["uniform_field"]["acceleration"])

    def fall(scenario, steps):
        sim = Simulation(scenario)
        assert [t.name for t in sim.terms] == ["solid", "uniform_field"]
        c0 = (sim.m[:, None] * sim.x).sum(0) / sim.m.sum()
        sim.step(steps)
        return sim, (sim.m[:, None] * sim.x).sum(0) / sim.m.sum() - c0

    # the integrator's exact discrete law (semi-implicit Euler): g dt^2 n (n + 1) / 2
    sim, moved = fall(sc, 500)
    dt = sim.state.dt
    np.testing.assert_allclose(moved, g * dt * dt * 500 * 501 / 2, rtol=1e-10, atol=1e-15)
    # the continuum law g t^2 / 2 to 1e-6 (the discrete one differs by g t dt / 2: take a small dt)
    g2 = [0.3, -0.2, -1.0]
    fine = sc.with_overrides({"solver.dt": 2e-5, "interactions.uniform_field.acceleration": g2})
    sim, moved = fall(fine, 2000)
    t = sim.time
    assert np.abs(moved[2]) > 5e-4
    np.testing.assert_allclose(moved, np.asarray(g2) * t * t / 2, atol=1e-6, rtol=0)


def test_plugin_errors_name_the_file(clean_registry, tmp_path):
    missing = tmp_path / "nowhere.py"
    with pytest.raises(InputError, match=f"plugin {missing}: does not exist"):
        load_plugin(missing)
    broken = tmp_path / "broken.py"
    broken.write_text("import math\n\nx = 1 / 0\n")
    with pytest.raises(InputError, match=rf"plugin {broken}, line 3: ZeroDivisionError"):
        load_plugin(broken)
    empty = tmp_path / "empty.py"
    empty.write_text("X = 1\n")
    with pytest.raises(InputError, match=f"plugin {empty}: defines no term"):
        load_plugin(empty)
    clash = tmp_path / "clash.py"
    clash.write_text(PLUGIN.read_text().replace('name = "uniform_field"', 'name = "pull"'))
    with pytest.raises(InputError, match=f"plugin {clash}: term 'pull': name 'pull' is already registered"):
        load_plugin(clash)
    failing = tmp_path / "failing.py"
    failing.write_text(PLUGIN.read_text().replace("add_uniform_field(state.m,", "raise ValueError('bad field')\n"
                                                  "        add_uniform_field(state.m,"))
    load_plugin(failing)
    sim = Simulation(Scenario.from_toml(PLUGIN_SCENARIO))
    with pytest.raises(TermError, match=f"term 'uniform_field' \\(plugin {failing}\\) failed in add_forces: "
                                        "ValueError: bad field"):
        sim.step(1)


def test_cli_plugin_flag_on_check_and_run(clean_registry, tmp_path, capsys):
    assert main(["check", str(PLUGIN_SCENARIO), "-q"]) == 2  # without the plug-in its table is unknown
    assert "interactions.uniform_field: unknown interaction" in capsys.readouterr().err
    assert main(["check", str(PLUGIN_SCENARIO), "--plugin", str(PLUGIN)]) == 0
    assert "[interactions.uniform_field]" in capsys.readouterr().out
    out = tmp_path / "run"
    small = tmp_path / "small.toml"
    small.write_text(PLUGIN_SCENARIO.read_text().replace("frames = 50", "frames = 2"))
    assert main(["run", str(small), "--out", str(out), "-q", "--plugin", str(PLUGIN)]) == 0
    log = (out / "run.log").read_text()
    digest = __import__("hashlib").sha256(PLUGIN.read_bytes()).hexdigest()
    assert f"uniform_field: acceleration [0.0, 0.0, -0.01] (plugin {PLUGIN}, sha256 {digest})" in log
    with __import__("h5py").File(out / "trajectory.h5", "r") as f:  # provenance: the plug-in file and its digest
        assert __import__("json").loads(f.attrs["plugins"]) == {str(PLUGIN): digest}
    assert "[interactions.uniform_field]" in (out / "scenario.toml").read_text()
    assert main(["run", str(small), "--out", str(tmp_path / "r2"), "-q", "--plugin", str(tmp_path / "no.py")]) == 2
    assert f"plugin {tmp_path / 'no.py'}: does not exist" in capsys.readouterr().err
    assert not (tmp_path / "r2").exists()


def test_run_after_step_is_refused(tmp_path):
    sc = Scenario.default().with_overrides({"solver.frames": 1, "solver.steps_per_frame": 2,
                                            "spheroids.0.particles": 30, "spheroids.1.particles": 30})
    sim = Simulation(sc)
    sim.step(3)
    with pytest.raises(InputError, match="already taken 3 steps .* run Simulation\\(sim.scenario\\).run"):
        sim.run(tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()
    assert Simulation(sim.scenario).run(tmp_path / "fresh", progress=False).is_dir()


def test_how_to_add_a_force_in_the_architecture_page_works(clean_registry):
    # the dozen lines of docs/architecture.md register and push the centre of mass as the plug-in example does
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    code = page.split("## How to add a force", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    namespace = {}
    exec(compile(code.replace('name = "uniform_field"', 'name = "doc_field"')
                 .replace("interactions.uniform_field", "interactions.doc_field"), "architecture.md", "exec"),
         namespace)
    registry.register_term(namespace["UniformField"])
    text = PLUGIN_SCENARIO.read_text().replace("uniform_field]", "doc_field]")
    sim = Simulation(Scenario.from_toml_string(text).with_overrides({"solver.dt": 0.01}))
    assert [t.name for t in sim.terms] == ["solid", "doc_field"]
    sim.step(10)
    c = (sim.m[:, None] * sim.x).sum(0) / sim.m.sum()
    dt = sim.scenario.solver["dt"]
    np.testing.assert_allclose(c[2], -0.01 * dt * dt * 10 * 11 / 2, rtol=1e-9)


def test_plugin_flag_on_demo_and_view(tmp_path):
    from spherofuse.cli import build_parser
    from spherofuse.viz.view import default_run_command

    parser = build_parser()
    for argv in (["demo", "--out", "x", "--plugin", "a.py", "--plugin", "b.py"],
                 ["view", "s.toml", "--plugin", "a.py", "--plugin", "b.py"]):
        assert parser.parse_args(argv).plugin == ["a.py", "b.py"]
    # the live view's child run loads the same plug-ins (the viewer itself never imports them)
    cmd = default_run_command(Path("s.toml"), Path("out"), plugins=[str(PLUGIN)])
    assert cmd[-2:] == ["--plugin", str(PLUGIN.resolve())] and cmd[2:4] == ["spherofuse", "run"]


# ---- a hostile plug-in: every way of breaking the contract is one line naming the term and the file -------------
HOSTILE_SCENARIO = PLUGIN_SCENARIO.read_text().replace("uniform_field]", "hostile]").replace(
    "acceleration = [0.0, 0.0, -0.01]", "strength = 1.0").replace("frames = 50", "frames = 3").replace(
    "particles = 100", "particles = 40")


def _hostile(**attrs):
    """A registered plug-in term 'hostile' (source hostile.py) with the given hooks and attributes."""
    def add_forces(self, state, force):
        pass

    def setup(cls, scenario, state):
        return cls() if cls.options(scenario) is not None else None

    body = {"name": "hostile", "table": "interactions.hostile", "keys": {"strength": Key("float", 1.0)},
            "setup": classmethod(setup), "add_forces": add_forces, **attrs}
    return registry.register_term(type("Hostile", (Term,), body), source="hostile.py")


def _set_x_none(self, state):
    state.x = None


@pytest.mark.parametrize("attrs, call, why", [
    ({"setup": classmethod(lambda cls, sc, st: 42)}, None,
     "broke the contract of setup: must return an instance of the term or None, got int"),
    ({"metric_defaults": {"hostile_m": 0.0}, "metrics": lambda self, st: "str"}, "metrics",
     "broke the contract of metrics: must return a dict"),
    ({"metric_defaults": {"hostile_m": 0.0}, "metrics": lambda self, st: {"hostile_m": "x"}}, "metrics",
     "column 'hostile_m' must be a number"),
    ({"field_names": ("hostile_f",), "fields": lambda self, st: {"hostile_f": np.zeros(3)}}, "fields",
     "field 'hostile_f' must have shape (40,)"),
    ({"prepare": _set_x_none}, "step", "broke the contract of prepare: state.x must stay a C-contiguous"),
    ({"prepare": lambda self, st: setattr(st, "v", st.v.astype(np.float32))}, "step", "state.v must stay"),
    ({"add_forces": lambda self, st, f: f.__setitem__(0, np.nan)}, "step",
     "added non-finite (NaN/inf) forces in add_forces at step 1"),
    ({"describe": lambda self: 1 / 0}, "describe", "failed in describe: ZeroDivisionError"),
    ({"describe": lambda self: 5}, "describe", "broke the contract of describe: must return a string"),
    ({"stable_dt": lambda self, st: "big"}, None, "broke the contract of stable_dt"),
    ({"add_forces": lambda self, st, f: (_ for _ in ()).throw(SystemExit(0))}, "step",
     "failed in add_forces: called sys.exit(0)"),
])
def test_a_hook_breaking_its_contract_names_the_plugin(clean_registry, attrs, call, why):
    _hostile(**attrs)
    sc = Scenario.from_toml_string(HOSTILE_SCENARIO)
    if "field_names" in attrs:
        sc = sc.with_overrides({"solver.fields": ["hostile_f"]})
    with pytest.raises(TermError) as caught:
        sim = Simulation(sc)
        {"metrics": sim.metrics, "fields": sim.fields, "describe": sim.describe,
         "step": lambda: sim.step(1)}[call]()
    assert "term 'hostile' (plugin hostile.py) " in str(caught.value)
    assert why in str(caught.value)
    assert "\n" not in str(caught.value)


def _plugin_file(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_sys_exit_in_a_plugin_is_an_error_naming_the_file(clean_registry, tmp_path, capsys):
    for code, shown in (("0", "sys.exit(0)"), ('"bye"', "sys.exit('bye')")):
        p = _plugin_file(tmp_path, f"quits{len(code)}.py", f"import sys\nsys.exit({code})\n")
        assert main(["check", str(PLUGIN_SCENARIO), "-q", "--plugin", str(p)]) == 2
        err = capsys.readouterr().err
        assert f"plugin {p}, line 2: called {shown}" in err and len(err.strip().splitlines()) == 1
    # a hook raising SystemExit(0) ends the run with status 1 and the term named, not status 0 after frame 1
    hook = PLUGIN.read_text().replace("add_uniform_field(state.m,",
                                      "raise SystemExit(0)\n        add_uniform_field(state.m,")
    p = _plugin_file(tmp_path, "exits_in_hook.py", hook)
    small = _plugin_file(tmp_path, "small.toml", PLUGIN_SCENARIO.read_text().replace("frames = 50", "frames = 3"))
    assert main(["run", str(small), "--out", str(tmp_path / "run"), "-q", "--plugin", str(p)]) == 1
    err = capsys.readouterr().err
    assert f"term 'uniform_field' (plugin {p}) failed in add_forces: called sys.exit(0)" in err
    assert len(err.strip().splitlines()) == 1


def test_a_bad_key_in_a_plugin_file_is_refused_at_check(clean_registry, tmp_path, capsys):
    p = _plugin_file(tmp_path, "badkey.py", PLUGIN.read_text().replace('Key("vec3", [0.0, 0.0, 0.0]',
                                                                       'Key("vec3", "notavector"'))
    assert main(["check", str(PLUGIN_SCENARIO), "-q", "--plugin", str(p)]) == 2
    err = capsys.readouterr().err
    assert f"plugin {p}: term 'uniform_field': default of key 'acceleration' is invalid" in err
    assert "uniform_field" not in [cls.name for cls in registry.terms()]


def test_plugin_path_reasons(clean_registry, tmp_path):
    folder = tmp_path / "x.py"
    folder.mkdir()
    with pytest.raises(InputError, match=f"plugin {folder}: is a folder"):
        load_plugin(folder)
    if hasattr(__import__("os"), "mkfifo"):
        fifo = tmp_path / "pipe.py"
        __import__("os").mkfifo(fifo)
        with pytest.raises(InputError, match=f"plugin {fifo}: is not a regular file"):
            load_plugin(fifo)
    upper = _plugin_file(tmp_path, "UP.PY", PLUGIN.read_text())
    assert load_plugin(upper) == ["uniform_field"]
    with pytest.raises(InputError, match="expected a Python file"):
        load_plugin(tmp_path / "notes.txt")


def test_a_failing_describe_writes_no_run_folder(clean_registry, tmp_path):
    _hostile(describe=lambda self: 1 / 0)
    with pytest.raises(TermError, match="failed in describe"):
        Simulation(Scenario.from_toml_string(HOSTILE_SCENARIO)).run(tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
