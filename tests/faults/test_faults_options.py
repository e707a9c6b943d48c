"""Bad command-line options and in-vitro tables: refused before any work, one line naming the flag, nothing
written.  (``measure`` options belong to ``test_faults_measure.py``, study verbs to ``test_faults_studies.py``.)"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

RENDER = {
    "crf 99": ["--crf", "99"], "crf -1": ["--crf", "-1"],
    "range reversed": ["--field", "density", "--range", "1", "0"],
    "range empty": ["--field", "density", "--range", "1", "1"],
    "range nan": ["--field", "density", "--range", "nan", "1"],
    "range inf": ["--field", "density", "--range", "0", "inf"], "surface-alpha 5": ["--surface-alpha", "5"],
    "surface-alpha -0.1": ["--surface-alpha", "-0.1"], "surface-alpha nan": ["--surface-alpha", "nan"],
    "fps 0": ["--fps", "0"], "fps nan": ["--fps", "nan"], "fps inf": ["--fps", "inf"], "fps 1e9": ["--fps", "1e9"],
    "ssaa 9": ["--ssaa", "9"], "ssaa 0": ["--ssaa", "0"], "size 0x0": ["--size", "0x0"],
    "size huge": ["--size", "99999x10"], "size text": ["--size", "big"], "size long": ["--size", "9" * 5000],
    "zoom 0": ["--zoom", "0"], "zoom nan": ["--zoom", "nan"], "zoom inf": ["--zoom", "inf"],
    "particle-scale -1": ["--particle-scale", "-1"], "particle-scale nan": ["--particle-scale", "nan"],
    "frames out of range": ["--frames", "99"], "frames text": ["--frames", "abc"], "frames empty": ["--frames", "5:5"],
    "frames long": ["--frames", "x" * 5000], "field unknown": ["--field", "nope"],
    "cmap unknown": ["--cmap", "nope"], "camera unknown": ["--camera", "nope"], "show unknown": ["--show", "nope"],
    "background unknown": ["--background", "nope"], "nothing to write": ["--no-png", "--no-video"],
    "crf text": ["--crf", "high"],
}
REPORT = {
    "max-mesh-mb -1": ["--max-mesh-mb", "-1"], "max-mesh-mb nan": ["--max-mesh-mb", "nan"],
    "max-mesh-mb inf": ["--max-mesh-mb", "inf"], "max-mesh-mb 1e9": ["--max-mesh-mb", "1e9"],
    "max-frames 0": ["--max-frames", "0"], "max-frames -5": ["--max-frames", "-5"],
    "field unknown": ["--field", "nope"], "cmap unknown": ["--cmap", "nope"], "camera unknown": ["--camera", "x"],
}
ANALYZE = {
    "silhouette-pixels 10^9": ["--silhouette-pixels", "1000000000"],
    "silhouette-pixels 0": ["--silhouette-pixels", "0"],
    "silhouette-pixels -1": ["--silhouette-pixels", "-1"], "silhouette-pixels 31": ["--silhouette-pixels", "31"],
    "every 0": ["--every", "0"], "particle-radius nan": ["--particle-radius", "nan"],
    "particle-radius inf": ["--particle-radius", "inf"], "particle-radius -1": ["--particle-radius", "-1"],
    "particle-radius 0": ["--particle-radius", "0"], "radius-um nan": ["--radius-um", "nan"],
    "radius-um inf": ["--radius-um", "inf"], "radius-um -1": ["--radius-um", "-1"],
    "hours-per-time 0": ["--hours-per-time", "0"], "view zero vector": ["--view", "0,0,0"],
    "view text": ["--view", "q"],
    "thresholds two": ["--thresholds", "0.1,0.2"], "thresholds decreasing": ["--thresholds", "0.5,0.2,0.1"],
    "thresholds text": ["--thresholds", "a,b,c"], "thresholds above 1": ["--thresholds", "0.1,0.5,2"],
}
MESH = {
    "spacing 0": ["--spacing", "0"], "spacing -1": ["--spacing", "-1"], "spacing nan": ["--spacing", "nan"],
    "spacing inf": ["--spacing", "inf"], "spacing tiny (memory)": ["--spacing", "1e-6"], "band 1": ["--band", "1"],
    "simplify 1": ["--simplify", "1"], "simplify -0.5": ["--simplify", "-0.5"], "simplify nan": ["--simplify", "nan"],
    "format unknown": ["--format", "xyz"], "format empty": ["--format", ","], "frames out of range": ["--frames", "99"],
    "frames text": ["--frames", "x:y"], "method unknown": ["--method", "x"],
    "max-memory-gb 0": ["--max-memory-gb", "0"],
    "max-memory-gb nan": ["--max-memory-gb", "nan"],
}
VIEW = {"port -1": ["--port", "-1"], "port 70000": ["--port", "70000"], "seconds nan": ["--seconds", "nan"],
        "seconds -1": ["--seconds", "-1"]}
COMPARE = {
    "alpha 0": ["--alpha", "0"], "alpha 1": ["--alpha", "1"], "alpha nan": ["--alpha", "nan"],
    "length-scale -1": ["--length-scale", "-1"], "length-scale nan": ["--length-scale", "nan"],
    "types unknown": ["--in-silico-types", "huge"], "types count": ["--in-silico-types", "low", "low"],
}

#: The flag each case must name (the library names the argument, the command line its flag).
FLAG = re.compile(r"(--[a-z][a-z-]+|RUN_DIR|SCENARIO|IMAGES|RUN_DIR\|SCENARIO.toml)")


def _cases(table, verb_name):
    return [(verb_name, name, args) for name, args in table.items()]


ALL = (_cases(RENDER, "render") + _cases(REPORT, "report") + _cases(ANALYZE, "analyze") + _cases(MESH, "mesh")
       + _cases(VIEW, "view") + _cases(COMPARE, "compare"))


@pytest.fixture()
def vitro(tmp_path):
    from test_faults_runs import VITRO

    p = tmp_path / "vitro.csv"
    p.write_text(VITRO)
    return p


@pytest.mark.parametrize("verb_name,name,args", ALL, ids=[f"{v}-{n}" for v, n, _ in ALL])
def test_bad_option_refused(verb, synthetic_run, tmp_path, vitro, verb_name, name, args):
    out = tmp_path / "out"
    base = {
        "render": ["render", synthetic_run, "--out", out, "-q", "--size", "64x64", "--no-video"],
        "report": ["report", synthetic_run, "--out", out / "r.html", "-q"],
        "analyze": ["analyze", synthetic_run, "--out", out, "-q"],
        "mesh": ["mesh", synthetic_run, "--out", out, "-q"],
        "view": ["view", synthetic_run, "-q"],
        "compare": ["compare", "--in-vitro", vitro, "--in-silico", synthetic_run, "--out", out, "-q"],
    }[verb_name]
    if args == ["--no-png", "--no-video"]:
        base = [a for a in base if a != "--no-video"]
    line = verb.refused(base + args, watch=[synthetic_run], absent=[out])
    assert FLAG.search(line) or "field" in line or "frames" in line, line
    flag = args[0]
    if flag.startswith("--") and flag not in ("--field", "--no-png", "--range", "--max-mesh-mb", "--frames"):
        assert flag in line or flag == "--in-silico-types" and "types" in line, line


def test_library_names_arguments_the_command_line_names_flags(verb, synthetic_run, tmp_path):
    """``report --max-mesh-mb -1`` says --max-mesh-mb; the library's own message says max_mesh_mb."""
    from spherofuse.errors import InputError
    from spherofuse.viz.report import write_report

    line = verb.refused(["report", synthetic_run, "--max-mesh-mb", "-1", "--out", tmp_path / "r.html"])
    assert "--max-mesh-mb: -1" in line
    with pytest.raises(InputError, match=r"^max_mesh_mb: -1"):
        write_report(synthetic_run, tmp_path / "r.html", max_mesh_mb=-1)
    line = verb.refused(["render", synthetic_run, "--field", "density", "--range", "1", "0", "--out", tmp_path / "o"])
    assert line.split(": error: ")[1].startswith("--range:")


def test_no_library_error_names_a_flag():
    """Outside the command-line modules no error message starts with a flag (issue 10, item 4)."""
    src = Path(__file__).resolve().parents[2] / "src" / "spherofuse"
    offenders = []
    pattern = re.compile(r"""Error\(\s*f?["']--""")
    for p in src.rglob("*.py"):
        if p.name in ("cli.py", "commands.py") or p.name == "image.py":  # image.py: the measure verb's own
            continue
        text = p.read_text(encoding="utf-8")
        offenders += [f"{p.relative_to(src)}: {m.group(0)}" for m in pattern.finditer(text)]
        offenders += [f"{p.relative_to(src)}: pass --" for _ in re.finditer(r"pass --[a-z]", text)]
    assert not offenders, offenders


VITRO_CASES = {
    "non-numeric": "fusion_type,doublet_length_um,doublet_width_um,contact_length_um\nlow,big,200,60\n",
    "header only": "fusion_type,doublet_length_um,doublet_width_um,contact_length_um\n",
    "all NaN": "fusion_type,doublet_length_um,doublet_width_um,contact_length_um\nlow,nan,,NaN\nmedium,,,\n",
    "infinite": "fusion_type,doublet_length_um,doublet_width_um,contact_length_um\nlow,inf,200,60\n",
    "no fusion type": "doublet_length_um,doublet_width_um,contact_length_um\n400,200,60\n",
    "missing variable": "fusion_type,doublet_length_um,doublet_width_um\nlow,400,200\n",
    "empty": "",
    "binary": "\x00\x01\x02\x03" * 50,
    "no ok rows": "status,fusion_type,doublet_length_um,doublet_width_um,contact_length_um\nfailed,low,1,2,3\n",
    "long garbage": "fusion_type,doublet_length_um,doublet_width_um,contact_length_um\nlow," + "x" * 5000 + ",1,1\n",
}


@pytest.mark.parametrize("case", sorted(VITRO_CASES))
def test_bad_in_vitro_table_refused(verb, synthetic_run, tmp_path, case):
    table = tmp_path / "vitro.csv"
    table.write_text(VITRO_CASES[case])
    out = tmp_path / "out"
    line = verb.refused(["compare", "--in-vitro", table, "--in-silico", synthetic_run, "--out", out, "-q"],
                        watch=[synthetic_run], absent=[out])
    assert "--in-vitro" in line and "x" * 100 not in line


def test_in_vitro_that_is_not_a_file_refused(verb, synthetic_run, tmp_path):
    out = tmp_path / "out"
    for target in [tmp_path, tmp_path / "missing.csv"] + (["/dev/zero"] if os.path.exists("/dev/zero") else []):
        verb.refused(["compare", "--in-vitro", target, "--in-silico", synthetic_run, "--out", out, "-q"],
                     absent=[out], contains="--in-vitro")
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "pipe.csv")
        verb.refused(["compare", "--in-vitro", tmp_path / "pipe.csv", "--in-silico", synthetic_run, "--out", out],
                     absent=[out], contains="FIFO")


def test_in_silico_that_is_missing_refused(verb, tmp_path, vitro):
    out = tmp_path / "out"
    line = verb.refused(["compare", "--in-vitro", vitro, "--in-silico", tmp_path / "nope", "--out", out],
                        absent=[out])
    assert "--in-silico" in line
