"""Fault injection for the study verbs (``sweep``, ``sensitivity``, ``calibrate``): generated bad study files,
target files and options.

Every case asserts the promise of the command line for bad input: exit status 2, no traceback, at most one
line on stderr, nothing written (the folder holding the input is unchanged, ``--out`` not created).  The cases
run in this process through :func:`spherofuse.cli.main` (fast); two also run as real processes.
Self-contained: the fixtures are in this file.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from spherofuse.cli import main

MAX_RUNS = 100_000

AXIS = '[[axes]]\nparameter = "materials.cells.youngs_modulus"\n'
TINY = '[fixed]\n"spheroids.*.particles" = 20\n"solver.frames" = 2\n'


def axis(body: str, parameter: str = "materials.cells.youngs_modulus") -> str:
    return f'[[axes]]\nparameter = "{parameter}"\n{textwrap.dedent(body)}\n'


#: (case id, study file text, extra options) of ``sweep``; "{DIR}" is replaced by the input folder.
SWEEP_CASES = [
    ("not-toml", "[[axes]\nparameter = 1\n", []),
    ("unknown-section", "[stduy]\nname = 'x'\n", []),
    ("top-level-not-table-axes", "axes = 5\n", []),
    ("sampling-unknown", '[study]\nsampling = "grid"\n' + axis("values = [1.0]"), []),
    ("samples-zero", '[study]\nsampling = "latin_hypercube"\nsamples = 0\n' + axis("min = 0.5\nmax = 2.0"), []),
    ("samples-billion", '[study]\nsampling = "latin_hypercube"\nsamples = 1000000000\n'
     + axis("min = 0.5\nmax = 2.0"), []),
    ("samples-text", '[study]\nsampling = "sobol"\nsamples = "ten"\n' + axis("min = 0.5\nmax = 2.0"), []),
    ("samples-missing", '[study]\nsampling = "sobol"\n' + axis("min = 0.5\nmax = 2.0"), []),
    ("seed-negative", "[study]\nseed = -1\n" + axis("values = [1.0]"), []),
    ("seed-beyond-32-bits", "[study]\nseed = 1099511627776\n" + axis("values = [1.0]"), []),
    ("replicates-zero", "[study]\nreplicates = 0\n" + axis("values = [1.0]"), []),
    ("replicates-billion", "[study]\nreplicates = 1000000000\n" + axis("values = [1.0]"), []),
    ("name-not-string", "[study]\nname = 5\n" + axis("values = [1.0]"), []),
    ("base-missing-file", '[study]\nbase = "missing.toml"\n' + axis("values = [1.0]"), []),
    ("base-not-string", "[study]\nbase = 3\n" + axis("values = [1.0]"), []),
    ("base-and-inline", '[study]\nbase = "b.toml"\n[scenario]\nseed = 2\n' + axis("values = [1.0]"), []),
    ("fixed-unknown-path", '[fixed]\n"no.such.path" = 1\n' + axis("values = [1.0]"), []),
    ("fixed-bad-value", '[fixed]\n"solver.frames" = -4\n' + axis("values = [1.0]"), []),
    ("axis-no-parameter", "[[axes]]\nvalues = [1.0]\n", []),
    ("axis-both-parameter-kinds", AXIS + 'parameters = ["solver.dt"]\nvalues = [1.0]\n', []),
    ("axis-unknown-parameter", axis("values = [1.0]", "materials.cells.youngs_modulu"), []),
    ("axis-step-tiny", axis("min = 0.5\nmax = 3.5\nstep = 1e-12"), []),
    ("axis-num-billion", axis("min = 0.5\nmax = 3.5\nnum = 1000000000"), []),
    ("axis-step-negative", axis("min = 0.5\nmax = 3.5\nstep = -0.5"), []),
    ("axis-min-nan", axis("min = nan\nmax = 3.5\nstep = 0.5"), []),
    ("axis-max-inf", axis("min = 0.5\nmax = inf\nstep = 0.5"), []),
    ("axis-empty-range", axis("min = 2.0\nmax = 1.0\nstep = 0.5"), []),
    ("axis-values-empty", axis("values = []"), []),
    ("axis-values-text", axis('values = "abc"'), []),
    ("axis-scale-unknown", axis('min = 0.5\nmax = 3.5\nnum = 3\nscale = "cubic"'), []),
    ("axis-log-nonpositive", axis('min = 0.0\nmax = 3.5\nnum = 3\nscale = "log"'), []),
    ("axis-labels-mismatch", axis('values = [1.0, 2.0]\nlabels = ["a"]'), []),
    ("axis-unknown-key", axis("min = 0.5\nmax = 3.5\nstepp = 1"), []),
    ("axis-include-max-text", axis('min = 0.5\nmax = 3.5\nstep = 1.0\ninclude_max = "yes"'), []),
    ("factorial-million-runs", axis("min = 0.5\nmax = 3.5\nnum = 100")
     + axis("min = 0.3\nmax = 0.45\nnum = 100", "materials.cells.poisson_ratio")
     + axis("min = 0.01\nmax = 0.1\nnum = 100", "interactions.pull.strength"), []),
    ("axis-duplicate-name", axis('values = [1.0]\nname = "E"')
     + axis('values = [0.3]\nname = "E"', "materials.cells.poisson_ratio"), []),
    ("axis-same-path-twice", axis("values = [1.0]") + axis('values = [2.0]\nname = "again"'), []),
    ("axis-continuous-in-factorial", axis("min = 0.5\nmax = 3.5"), []),
    ("point-invalid", axis("values = [[1.05, 0.0, 0.0], [0.5, 0.0, 0.0]]", "spheroids.1.centre"), []),
    ("outputs-final-not-list", axis("values = [1.0]") + '[outputs]\nfinal = "com_distance_0_1"\n', []),
    ("outputs-final-unknown", axis("values = [1.0]") + '[outputs]\nfinal = ["doublet_lenght"]\n', []),
    ("outputs-time-column", axis("values = [1.0]") + '[outputs]\ntime_column = "hours"\n', []),
    ("outputs-time-h-without-units", axis("values = [1.0]")
     + '[outputs]\nseries = ["com_distance_0_1"]\ntimes = [1.0]\ntime_column = "time_h"\n', []),
    ("outputs-series-without-times", axis("values = [1.0]") + '[outputs]\nseries = ["com_distance_0_1"]\n', []),
    ("outputs-times-text", axis("values = [1.0]")
     + '[outputs]\nseries = ["com_distance_0_1"]\ntimes = ["a"]\n', []),
    ("outputs-morphology-text", axis("values = [1.0]") + '[outputs]\nmorphology = "yes"\n', []),
    ("outputs-morphology-args", axis("values = [1.0]")
     + '[outputs]\nmorphology = true\nmorphology_args = ["--every", "10"]\n', []),
    ("outputs-analyze-without-morphology", axis("values = [1.0]") + "[outputs.analyze]\nevery = 10\n", []),
    ("outputs-analyze-every-zero", axis("values = [1.0]")
     + "[outputs]\nmorphology = true\n[outputs.analyze]\nevery = 0\n", []),
    ("outputs-analyze-view", axis("values = [1.0]")
     + '[outputs]\nmorphology = true\n[outputs.analyze]\nview = "w"\n', []),
    ("outputs-analyze-view-zero", axis("values = [1.0]")
     + "[outputs]\nmorphology = true\n[outputs.analyze]\nview = [0, 0, 0]\n", []),
    ("outputs-analyze-thresholds", axis("values = [1.0]")
     + "[outputs]\nmorphology = true\n[outputs.analyze]\nthresholds = [0.5, 0.2, 0.9]\n", []),
    ("outputs-analyze-pixels-absurd", axis("values = [1.0]")
     + "[outputs]\nmorphology = true\n[outputs.analyze]\nsilhouette_pixels = 1000000000\n", []),
    ("outputs-analyze-unknown", axis("values = [1.0]")
     + "[outputs]\nmorphology = true\n[outputs.analyze]\nevry = 10\n", []),
    ("outputs-too-many-columns", axis("values = [1.0]") + '[outputs]\nseries = ["com_distance_0_1"]\ntimes = ['
     + ", ".join(str(0.001 * k) for k in range(10_001)) + "]\n", []),
    ("toml-nested-deep", "x = " + "[" * 3000 + "]" * 3000 + "\n", []),
    ("option-workers-zero", axis("values = [1.0]"), ["--workers", "0"]),
    ("option-workers-negative", axis("values = [1.0]"), ["--workers", "-3"]),
    ("option-workers-absurd", axis("values = [1.0]"), ["--workers", "100000"]),
    ("option-workers-text", axis("values = [1.0]"), ["--workers", "two"]),
    ("option-scheduler-nonsense", axis("values = [1.0]"), ["--scheduler", "nonsense"]),
    ("option-scheduler-http", axis("values = [1.0]"), ["--scheduler", "http://host:1"]),
    ("option-scheduler-and-in-process", axis("values = [1.0]"), ["--scheduler", "tcp://127.0.0.1:1",
                                                                   "--in-process"]),
    ("option-workers-and-in-process", axis("values = [1.0]"), ["--workers", "2", "--in-process"]),
    ("option-unknown", axis("values = [1.0]"), ["--frobnicate"]),
]

SENSITIVITY_CASES = [
    ("method-unknown", '[sensitivity]\nmethod = "fast"\n', []),
    ("samples-one", "[sensitivity]\nsamples = 1\n", []),
    ("samples-billion", "[sensitivity]\nsamples = 1000000000\n", []),
    ("outputs-unknown", '[sensitivity]\nmethod = "morris"\nsamples = 2\noutputs = ["final_nope"]\n', []),
    ("outputs-unknown-series", '[sensitivity]\nmethod = "morris"\nsamples = 2\n'
     'outputs = ["com_distance_0_1_at_7"]\n', []),
    ("outputs-empty", "[sensitivity]\noutputs = []\n", []),
    ("levels-one", '[sensitivity]\nmethod = "morris"\nlevels = 1\n', []),
    ("seed-beyond-32-bits", "[sensitivity]\nseed = 1099511627776\n", []),
    ("second-order-text", '[sensitivity]\nsecond_order = "yes"\n', []),
    ("option-samples-zero", '[sensitivity]\nmethod = "morris"\n', ["--samples", "0"]),
    ("option-samples-billion", '[sensitivity]\nmethod = "morris"\n', ["--samples", "1000000000"]),
    ("option-method-unknown", '[sensitivity]\nmethod = "morris"\n', ["--method", "fast"]),
]

CAL_TARGET = '[[targets]]\nmetric = "com_distance_0_1"\ntimes = [0.1, 0.2]\nvalues = [2.0, 1.9]\nsd = 0.01\n'
CAL_PARAM = '[[parameters]]\nparameter = "interactions.pull.strength"\nmin = 0.01\nmax = 0.1\n'
CALIBRATE_CASES = [
    ("trials-zero", "[calibration]\ntrials = 0\n" + CAL_PARAM + CAL_TARGET, []),
    ("trials-billion", "[calibration]\ntrials = 1000000000\n" + CAL_PARAM + CAL_TARGET, []),
    ("sampler-unknown", '[calibration]\nsampler = "grid"\n' + CAL_PARAM + CAL_TARGET, []),
    ("refine-one", "[calibration]\nrefine = 1.0\n" + CAL_PARAM + CAL_TARGET, []),
    ("delta-chi2-zero", "[calibration]\ndelta_chi2 = 0\n" + CAL_PARAM + CAL_TARGET, []),
    ("parallel-zero", "[calibration]\nparallel = 0\n" + CAL_PARAM + CAL_TARGET, []),
    ("seed-beyond-32-bits", "[calibration]\nseed = 1099511627776\n" + CAL_PARAM + CAL_TARGET, []),
    ("time-column-unknown", '[calibration]\ntime_column = "hours"\n' + CAL_PARAM + CAL_TARGET, []),
    ("morphology-args", '[calibration]\nmorphology_args = ["--every", "2"]\n' + CAL_PARAM + CAL_TARGET, []),
    ("no-parameters", CAL_TARGET, []),
    ("no-targets", CAL_PARAM, []),
    ("unknown-section", "[calibrate]\ntrials = 2\n" + CAL_PARAM + CAL_TARGET, []),
    ("parameter-empty-range", CAL_PARAM.replace("max = 0.1", "max = 0.001") + CAL_TARGET, []),
    ("target-metric-unknown", CAL_PARAM + CAL_TARGET.replace("com_distance_0_1", "lenght"), []),
    ("target-times-without-values", CAL_PARAM + '[[targets]]\nmetric = "com_distance_0_1"\ntimes = [0.1]\n', []),
    ("target-values-count", CAL_PARAM + CAL_TARGET.replace("values = [2.0, 1.9]", "values = [2.0]"), []),
    ("target-sd-zero", CAL_PARAM + CAL_TARGET.replace("sd = 0.01", "sd = 0.0"), []),
    ("target-two-kinds", CAL_PARAM + CAL_TARGET + "final = 1.0\n", []),
    ("target-file-missing", CAL_PARAM + '[[targets]]\nmetric = "com_distance_0_1"\nfile = "nope.csv"\n', []),
    ("target-file-columns", CAL_PARAM + '[[targets]]\nmetric = "com_distance_0_1"\nfile = "bad.csv"\n', []),
    ("option-trials-zero", CAL_PARAM + CAL_TARGET, ["--trials", "0"]),
]

SENSITIVITY_BASE = TINY + (axis("min = 0.5\nmax = 3.5")
                           + axis("min = 0.01\nmax = 0.1", "interactions.pull.strength"))


def snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file and folder under ``folder`` with its size and modification time."""
    out = {}
    for p in sorted(folder.rglob("*")):
        st = p.stat()
        out[str(p.relative_to(folder))] = (st.st_size, st.st_mtime_ns if p.is_file() else 0)
    return out


@pytest.fixture
def input_dir(tmp_path):
    """A folder holding what the cases refer to: a base scenario, a CSV without the needed columns."""
    d = tmp_path / "in"
    d.mkdir()
    (d / "b.toml").write_text("seed = 1\n", encoding="utf-8")
    (d / "bad.csv").write_text("t,v\n0.1,2.0\n", encoding="utf-8")
    return d


def assert_refused(capsys, tmp_path: Path, argv: list[str], out: Path) -> str:
    before = snapshot(tmp_path)
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        status = exc.code
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2, (status, captured.err[-2000:])
    assert "Traceback" not in captured.err
    assert len(lines) <= 1, lines
    assert lines and ("error" in lines[0])
    assert not out.exists()
    assert snapshot(tmp_path) == before
    return lines[0]


@pytest.mark.parametrize("case, text, options", SWEEP_CASES, ids=[c[0] for c in SWEEP_CASES])
def test_sweep_refuses(case, text, options, tmp_path, input_dir, capsys):
    study = input_dir / "study.toml"
    own_fixed = case in ("not-toml", "toml-nested-deep") or case.startswith("fixed-")
    study.write_text(text if own_fixed else text + TINY, encoding="utf-8")
    out = tmp_path / "out"
    line = assert_refused(capsys, tmp_path, ["sweep", str(study), "--out", str(out), *options], out)
    if case in ("samples-billion", "replicates-billion", "factorial-million-runs"):
        assert "runs" in line and "memory" in line and str(MAX_RUNS) in line
    if case in ("axis-step-tiny", "axis-num-billion"):
        assert "levels" in line and str(MAX_RUNS) in line


@pytest.mark.parametrize("case, text, options", SENSITIVITY_CASES, ids=[c[0] for c in SENSITIVITY_CASES])
def test_sensitivity_refuses(case, text, options, tmp_path, input_dir, capsys):
    study = input_dir / "sens.toml"
    study.write_text(SENSITIVITY_BASE + text, encoding="utf-8")
    out = tmp_path / "out"
    line = assert_refused(capsys, tmp_path, ["sensitivity", str(study), "--out", str(out), "--in-process",
                                             *options], out)
    if case.startswith("outputs-unknown"):
        assert "not a column of the results table" in line and "final_com_distance_0_1" in line
    if case == "samples-billion":
        assert "runs" in line and "memory" in line


@pytest.mark.parametrize("case, text, options", CALIBRATE_CASES, ids=[c[0] for c in CALIBRATE_CASES])
def test_calibrate_refuses(case, text, options, tmp_path, input_dir, capsys):
    target = input_dir / "target.toml"
    target.write_text(TINY + text, encoding="utf-8")
    out = tmp_path / "out"
    assert_refused(capsys, tmp_path, ["calibrate", str(target), "--out", str(out), "--in-process", *options], out)


@pytest.mark.parametrize("what", ["missing", "folder", "not-utf8"])
def test_unreadable_study_files(what, tmp_path, input_dir, capsys):
    study = input_dir / "study.toml"
    if what == "folder":
        study.mkdir()
    elif what == "not-utf8":
        study.write_bytes(b"[study]\nname = \"\xff\xfe\"\n")
    out = tmp_path / "out"
    for verb in ("sweep", "sensitivity", "calibrate"):
        assert_refused(capsys, tmp_path, [verb, str(study), "--out", str(out), "--in-process"], out)


def test_out_not_a_study_folder_is_kept(tmp_path, input_dir, capsys):
    """A folder with other files is refused and left as it was; a file given as --out too."""
    study = input_dir / "study.toml"
    study.write_text(TINY + axis("values = [1.0]"), encoding="utf-8")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me\n", encoding="utf-8")
    before = snapshot(tmp_path)
    status = main(["sweep", str(study), "--out", str(mine), "--in-process"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "Traceback" not in err[0]
    assert snapshot(tmp_path) == before
    file_out = input_dir / "b.toml"
    status = main(["sweep", str(study), "--out", str(file_out), "--in-process"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "not a folder" in err[0]
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("verb, text", [
    ("sweep", TINY + '[study]\nsampling = "latin_hypercube"\nsamples = 1000000000\n' + axis("min = 0.5\nmax = 2.0")),
    ("sensitivity", SENSITIVITY_BASE + '[sensitivity]\nmethod = "morris"\noutputs = ["final_nope"]\n'),
])
def test_real_process_refuses(verb, text, tmp_path, input_dir):
    """The same promise from a real process: exit 2, one line, no traceback, nothing written."""
    study = input_dir / "study.toml"
    study.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    before = snapshot(tmp_path)
    env = {**os.environ, "PYTHONWARNINGS": "default"}
    r = subprocess.run([sys.executable, "-m", "spherofuse", verb, str(study), "--out", str(out), "--in-process"],
                       capture_output=True, text=True, timeout=120, env=env)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert not out.exists() and snapshot(tmp_path) == before
