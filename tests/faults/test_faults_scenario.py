"""Bad scenario files: every key of the schema given wrong values, resource limits, and files that are not
files.  ``check`` must refuse each with exit 2 and one line, writing nothing (``run`` refuses the same way
and leaves no output folder)."""

from __future__ import annotations

import os
import stat

import pytest
from fault_tools import TINY_SCENARIO, assert_one_line, run_entry_point

from spherofuse import scenario as sc_mod
from spherofuse.schema import Key


def _bad_values(key: Key) -> list[str]:
    """TOML texts of values ``key`` must refuse (wrong type, non-finite, out of range, unknown choice)."""
    k = key.kind
    out = ['[1, 2]', '{ a = 1 }']
    if k in ("float", "float_or_auto"):
        out += ['"x"', "true", "nan", "inf", "-inf"]
        if key.lo is not None:
            out.append(repr(key.lo - 1.0))
        if key.hi is not None:
            out.append(repr(key.hi + 1.0))
    elif k == "int":
        out += ['"x"', "true", "1.5", "nan"]
        if key.lo is not None:
            out.append(str(int(key.lo) - 1))
        if key.hi is not None:
            out.append(str(int(key.hi) + 1))
    elif k == "bool":
        out += ["1", '"yes"']
    elif k == "str":
        out += ["1", "true"]
        if key.choices:
            out.append('"no-such-choice"')
    elif k == "str_list":
        out += ['"density"', "[1]", '["no-such-field"]']
    elif k == "vec3":
        out += ["[1.0, 2.0]", '"x"', "[nan, 0.0, 0.0]", "[1.0, 2.0, 3.0, 4.0]"]
    return out


def _set(text: str, section: str, key: str, value: str) -> str:
    """The tiny scenario with ``section.key = value`` (section "" = top level, "spheroid" = the first one)."""
    if section == "":
        return f"{key} = {value}\n" + "\n".join(ln for ln in text.splitlines() if not ln.startswith(f"{key} = "))
    if section == "spheroid":
        first = {"centre": "[-1.05, 0.0, 0.0]", "radius": "1.0", "particles": "20", "material": '"cells"'}
        old = "[[spheroids]]\n" + "".join(f"{k} = {v}\n" for k, v in first.items())
        first[key] = value
        return text.replace(old, "[[spheroids]]\n" + "".join(f"{k} = {v}\n" for k, v in first.items()), 1)
    if section == "materials.cells":
        body = {"model": '"solid"', key: value}
        return text.replace('[materials.cells]\nmodel = "solid"\n',
                            "[materials.cells]\n" + "".join(f"{k} = {v}\n" for k, v in body.items()))
    if section == "solver":
        text = "\n".join(ln for ln in text.splitlines() if not ln.startswith(f"{key} = ")) + "\n"
        return text.replace("[solver]\n", f"[solver]\n{key} = {value}\n")
    return text + f"\n[{section}]\n{key} = {value}\n"


def _sections():
    """Every scenario table with its keys: the core ones and each registered term's (built from the registry)."""
    from spherofuse import registry

    core = [("", {k: v for k, v in sc_mod.TOP_KEYS.items() if k != "name" and k != "description"}),
            ("solver", sc_mod.SOLVER_KEYS), ("sampling", sc_mod.SAMPLING_KEYS),
            ("units", sc_mod.UNITS_KEYS), ("materials.cells", sc_mod.MATERIAL_KEYS),
            ("spheroid", {k: v for k, v in sc_mod.SPHEROID_KEYS.items() if k != "name"})]
    terms = [(table, cls.keys) for table, cls in registry.tables().items() if registry.is_builtin(cls)]
    return core + sorted(terms)


SECTIONS = _sections()

SCHEMA_CASES = [(section, name, value) for section, keys in SECTIONS for name, key in keys.items()
                for value in _bad_values(key)]

LIMIT_CASES = {
    "frames 2^70": ("solver", "frames", str(2**70)),
    "frames 10^8": ("solver", "frames", "100000000"),
    "steps 10^12": ("solver", "steps_per_frame", "1000000000000"),
    "frames x steps": ("solver", "steps_per_frame", "5000000000"),
    "particles 10^9": ("spheroid", "particles", "1000000000"),
    "particles 6x10^7": ("spheroid", "particles", "60000000"),
    "radius 1e300": ("spheroid", "radius", "1e300"),
    "radius 1e-300": ("spheroid", "radius", "1e-300"),
    "centre 1e300": ("spheroid", "centre", "[1e300, 0.0, 0.0]"),
    "seed 2^64": ("", "seed", str(2**64)),
    "seed 10^30": ("", "seed", str(10**30)),
    "seed 4000 digits": ("", "seed", "9" * 4000),
    "fields duplicated": ("solver", "fields", '["density", "density"]'),
}

LAYOUT_LIMITS = {
    "line 10^9": 'kind = "line"\ncount = 1000000000',
    "hexagonal 10^6": 'kind = "hexagonal"\ncount = 1000000',
    "random 10^9": 'kind = "random"\ncount = 1000000000',
    "layers 10^4 x 10^4": 'kind = "layers"\nlayers = 10000\ncount = 10000',
    "ring radius 1e300": 'kind = "ring"\nradius = 1e300',
    "pair radius 1e-300": 'kind = "pair"\nradius = 1e-300',
    "particles 10^9": 'kind = "pair"\nparticles = 1000000000',
}


def _layout(body: str) -> str:
    head = TINY_SCENARIO.split("[[spheroids]]")[0]
    return head + f'\n[layout]\nmaterial = "cells"\nradius = 1.0\n{body}\n'.replace(
        'radius = 1.0\nkind = "ring"\nradius = 1e300', 'kind = "ring"\nradius = 1e300').replace(
        'radius = 1.0\nkind = "pair"\nradius = 1e-300', 'kind = "pair"\nradius = 1e-300')


def _check(verb, tmp_path, text: str | bytes):
    path = tmp_path / "s.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return verb.refused(["check", path, "-q"], watch=[tmp_path])


def test_the_tiny_scenario_is_valid(verb, tmp_path):
    (tmp_path / "s.toml").write_text(TINY_SCENARIO)
    assert verb(["check", tmp_path / "s.toml", "-q"])[0] == 0


@pytest.mark.parametrize("section,name,value", SCHEMA_CASES)
def test_schema_value_refused(verb, tmp_path, section, name, value):
    text = _set(TINY_SCENARIO, section, name, value)
    if section == "units":  # units need all three keys; the others are valid
        text += "".join(f"{k} = 1.0\n" for k in sc_mod.UNITS_KEYS if k != name)
    line = _check(verb, tmp_path, text)
    assert "error" in line


@pytest.mark.parametrize("case", sorted(LIMIT_CASES))
def test_resource_limit_refused_at_check(verb, tmp_path, case):
    section, name, value = LIMIT_CASES[case]
    line = _check(verb, tmp_path, _set(TINY_SCENARIO, section, name, value))
    assert len(line) < 400
    if "particles" in case:
        assert "memory" in line or "at most" in line


def test_memory_limit_names_the_estimate():
    """The particle bound follows the memory available (here told: 1 GiB) and the message gives the estimate."""
    from spherofuse.errors import InputError
    from spherofuse.limits import check_scenario
    from spherofuse.scenario import Scenario

    data = Scenario.from_toml_string(TINY_SCENARIO).to_dict()
    data["spheroids"][0]["particles"] = 1_000_000
    with pytest.raises(InputError, match=r"^spheroids: 1,000,020 particles in all need about 3.81 GiB .* 1 GiB"):
        check_scenario(data, memory=1024**3)
    check_scenario(data, memory=8 * 1024**3)


@pytest.mark.parametrize("case", sorted(LAYOUT_LIMITS))
def test_layout_limit_refused_before_generation(verb, tmp_path, case):
    line = _check(verb, tmp_path, _layout(LAYOUT_LIMITS[case]))
    assert "layout." in line or "spheroids" in line


STRUCTURE_CASES = {
    "invalid TOML": "= nope",
    "unclosed table": "[solver\nframes = 3",
    "empty file": "",
    "top-level array": "x = [",
    "arrays nested 5000 deep": "x = " + "[" * 5000 + "]" * 5000,
    "inline tables nested 5000 deep": "x = " + "{a = " * 5000 + "1" + "}" * 5000,
    "unknown top-level key": TINY_SCENARIO + "\nbogus = 1\n",
    "unknown section key": TINY_SCENARIO + "\n[medium]\nbogus = 1\n",
    "materials missing": TINY_SCENARIO.replace('[materials.cells]\nmodel = "solid"\n', ""),
    "material unknown": TINY_SCENARIO.replace('material = "cells"', 'material = "nope"', 1),
    "spheroids overlap": TINY_SCENARIO.replace("centre = [1.05, 0.0, 0.0]", "centre = [0.5, 0.0, 0.0]"),
    "no spheroids": TINY_SCENARIO.split("[[spheroids]]")[0],
    "spheroids not a list": TINY_SCENARIO.split("[[spheroids]]")[0] + "spheroids = 3\n",
    "interactions not a table": TINY_SCENARIO.replace("[solver]", "interactions = 3\n[solver]"),
    "unknown interaction": TINY_SCENARIO + "\n[interactions.gravity]\nstrength = 1\n",
    "layout unknown kind": _layout('kind = "spiral"'),
    "layout not a table": TINY_SCENARIO.replace("[solver]", "layout = 3\n[solver]"),
    "layout and spheroids disagree": TINY_SCENARIO + '\n[layout]\nkind = "pair"\nmaterial = "cells"\nradius = 1.0\n',
    "layout no material": TINY_SCENARIO.split("[[spheroids]]")[0].replace('[materials.cells]', '[materials.c]')
    + '\n[layout]\nkind = "pair"\nradius = 1.0\n',
    "layout csv missing file": _layout('kind = "csv"\nfile = "nope.csv"').replace("radius = 1.0\n", ""),
}


@pytest.mark.parametrize("case", sorted(STRUCTURE_CASES))
def test_structural_fault_refused(verb, tmp_path, case):
    _check(verb, tmp_path, STRUCTURE_CASES[case])


@pytest.mark.parametrize("data", [b"\xff\xfe\x00bad", b"name = \"\xe9\"\n", b"\x00" * 64],
                         ids=["utf16-bom", "latin1", "nul-bytes"])
def test_not_utf8_refused(verb, tmp_path, data):
    _check(verb, tmp_path, data)


def test_folder_device_missing_and_huge_refused(verb, tmp_path):
    verb.refused(["check", tmp_path, "-q"], watch=[tmp_path], contains="folder")
    verb.refused(["check", tmp_path / "missing.toml", "-q"], watch=[tmp_path], contains="does not exist")
    if os.path.exists("/dev/zero"):
        verb.refused(["check", "/dev/zero", "-q"], contains="device")
    huge = tmp_path / "huge.toml"
    with open(huge, "wb") as fh:  # sparse: no disk used
        fh.truncate(65 * 1024**2)
    verb.refused(["check", huge, "-q"], watch=[tmp_path], contains="MB")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_fifo_refused_without_blocking(verb, tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    verb.refused(["check", fifo, "-q"], watch=[tmp_path], contains="FIFO")


def test_run_refuses_before_creating_the_folder(verb, tmp_path):
    bad = tmp_path / "s.toml"
    bad.write_text(_set(TINY_SCENARIO, "solver", "frames", str(2**70)))
    verb.refused(["run", bad, "--out", tmp_path / "out", "-q"], absent=[tmp_path / "out"])


def test_entry_point_faults_are_one_line(tmp_path):
    """The real entry point: a device, a FIFO and a deeply nested file end quickly in one line."""
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 100000 + "]" * 100000)
    assert "nested" in assert_one_line(run_entry_point(["check", deep], timeout=60), 2)
    if os.path.exists("/dev/zero"):
        assert "device" in assert_one_line(run_entry_point(["check", "/dev/zero"], timeout=30), 2)
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / "p.toml"
        os.mkfifo(fifo)
        assert "FIFO" in assert_one_line(run_entry_point(["check", fifo], timeout=30), 2)
