"""Bad study input: one-line InputErrors (exit status 2), nothing started or written; design generation."""

import socket
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.studies.execute import check_reachable
from spherofuse.studies.spec import load_study

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "studies"


def write(tmp_path, text):
    p = tmp_path / "study.toml"
    p.write_text(textwrap.dedent(text), encoding="utf-8")
    return p


def run_cli(args, capsys):
    status = main(args)
    err = capsys.readouterr().err.strip().splitlines()
    return status, err


def test_unknown_parameter_lists_valid_ones(tmp_path, capsys):
    p = write(tmp_path, """
    [[axes]]
    parameter = "materials.cells.youngs_modulu"
    values = [1.0, 2.0]
    """)
    with pytest.raises(InputError) as e:
        load_study(p)
    msg = str(e.value)
    assert "materials.cells.youngs_modulu: no such parameter" in msg
    assert "materials.cells.youngs_modulus" in msg and "more" in msg  # the close match first; a short list
    out = tmp_path / "out"
    status, err = run_cli(["sweep", str(p), "--out", str(out), "--in-process"], capsys)
    assert status == 2 and len(err) == 1 and err[0].startswith("spherofuse sweep: error: axes.0.parameter")
    assert not out.exists()


@pytest.mark.parametrize("axis, message", [
    ("min = 2.0\nmax = 1.0\nstep = 0.5", "empty range"),
    ("values = []", "empty list"),
    ("min = 1.0\nmax = 1.0", "empty range"),
    ("min = 1.0\nmax = 2.0\nstep = 0.0", "axes.0.step: got 0.0; allowed: a finite number > 0"),
    ("min = 1.0\nmax = 2.0", "continuous range"),     # factorial needs levels
])
def test_empty_or_bad_ranges(tmp_path, capsys, axis, message):
    p = write(tmp_path, '[[axes]]\nparameter = "materials.cells.youngs_modulus"\n' + axis + "\n")
    out = tmp_path / "out"
    status, err = run_cli(["sweep", str(p), "--out", str(out), "--in-process"], capsys)
    assert status == 2 and len(err) == 1 and message in err[0]
    assert not out.exists()


def test_invalid_point_and_bad_output_are_input_errors(tmp_path, capsys):
    p = write(tmp_path, """
    [[axes]]
    parameter = "spheroids.1.centre"
    values = [[1.05, 0.0, 0.0], [0.5, 0.0, 0.0]]
    """)
    status, err = run_cli(["sweep", str(p), "--out", str(tmp_path / "o1"), "--in-process"], capsys)
    assert status == 2 and "point 1" in err[0] and "overlaps" in err[0]
    p = write(tmp_path, """
    [[axes]]
    parameter = "medium.damping"
    values = [0.01]
    [outputs]
    final = ["doublet_lenght"]
    """)
    status, err = run_cli(["sweep", str(p), "--out", str(tmp_path / "o2"), "--in-process"], capsys)
    assert status == 2 and "doublet_lenght: not a metrics.csv column" in err[0] and "com_distance_0_1" in err[0]
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()


def test_unreachable_scheduler_fails_fast(tmp_path, capsys):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    p = write(tmp_path, '[[axes]]\nparameter = "medium.damping"\nvalues = [0.01]\n')
    out = tmp_path / "out"
    t0 = time.perf_counter()
    status, err = run_cli(["sweep", str(p), "--out", str(out), "--scheduler", f"tcp://127.0.0.1:{port}"], capsys)
    assert time.perf_counter() - t0 < 5.0
    assert status == 2 and len(err) == 1 and "cannot reach a Dask scheduler" in err[0]
    assert not out.exists()
    # something listens but is not a Dask scheduler (it never answers): cut after the stated timeout
    mute = socket.socket()
    mute.bind(("127.0.0.1", 0))
    mute.listen(4)
    try:
        t0 = time.perf_counter()
        with pytest.raises(InputError, match="did not answer as a Dask scheduler"):
            check_reachable(f"tcp://127.0.0.1:{mute.getsockname()[1]}", timeout=1.0)
        assert time.perf_counter() - t0 < 4.0
    finally:
        mute.close()
    for bad in ("nonsense", "http://host:1", "tcp://host"):
        with pytest.raises(InputError, match="^scheduler: "):
            check_reachable(bad)


def test_unknown_keys_and_designs(tmp_path):
    with pytest.raises(InputError, match="study.sampling: unknown value 'grid'; allowed: one of 'factorial'"):
        load_study(write(tmp_path, '[study]\nsampling = "grid"\n'))
    with pytest.raises(InputError, match="axes.0.stepp: unknown key"):
        load_study(write(tmp_path, '[[axes]]\nparameter = "medium.damping"\nmin = 0.0\nmax = 0.1\nstepp = 1\n'))
    with pytest.raises(InputError, match="needs the number of samples"):
        load_study(write(tmp_path, '[study]\nsampling = "sobol"\n'))


def test_designs(tmp_path):
    # ranges with steps; include_max appends an end the step misses (table 1: Poisson 0.35-0.49 step 0.04)
    st = load_study(write(tmp_path, """
    [[axes]]
    parameter = "materials.cells.poisson_ratio"
    min = 0.35
    max = 0.49
    step = 0.04
    include_max = true
    [[axes]]
    parameter = "spheroids.*.particles"
    values = [20, 30]
    """))
    assert st.axes[0].levels == [0.35, 0.39, 0.43, 0.47, 0.49]
    pts = st.points()
    assert len(pts) == 10 and len({p.digest for p in pts}) == 10
    assert all(p.scenario.get("spheroids.0.particles") == p.scenario.get("spheroids.1.particles") for p in pts)
    # Latin hypercube: one sample in each of the n equal bins of every continuous axis; integers rounded
    st = load_study(write(tmp_path, """
    [study]
    sampling = "latin_hypercube"
    samples = 8
    seed = 4
    [[axes]]
    parameter = "materials.cells.youngs_modulus"
    min = 0.5
    max = 3.5
    [[axes]]
    parameter = "interactions.pull.strength"
    min = 0.001
    max = 0.1
    scale = "log"
    [[axes]]
    parameter = "spheroids.0.particles"
    min = 20
    max = 40
    """))
    d = st.design()
    e = np.array([p["materials.cells.youngs_modulus"] for p in d])
    assert sorted(np.floor((e - 0.5) / 3.0 * 8).astype(int)) == list(range(8))
    g = np.log10([p["interactions.pull.strength"] for p in d])
    assert sorted(np.floor((g + 3) / 2 * 8).astype(int)) == list(range(8))
    assert all(isinstance(p["spheroids.0.particles"], int) for p in d)
    # Sobol: within bounds, deterministic for a seed
    st2 = load_study(write(tmp_path, """
    [study]
    sampling = "sobol"
    samples = 16
    [[axes]]
    parameter = "materials.cells.youngs_modulus"
    min = 0.5
    max = 3.5
    """))
    a = [p["materials.cells.youngs_modulus"] for p in st2.design()]
    assert a == [p["materials.cells.youngs_modulus"] for p in st2.design()]
    assert min(a) >= 0.5 and max(a) <= 3.5 and len(set(a)) == 16
    # one at a time: the base plus each level of each axis, others at base values (base duplicates dropped)
    st3 = load_study(write(tmp_path, """
    [study]
    sampling = "one_at_a_time"
    [[axes]]
    parameter = "materials.cells.youngs_modulus"
    values = [0.5, 1.0, 2.0]
    [[axes]]
    parameter = "materials.cells.plastic_limit"
    values = [0.0, 0.1, 0.5]
    """))
    assert len(st3.design()) == 1 + 2 + 2


def test_examples_parse():
    t1 = load_study(EXAMPLES / "table1.toml")
    assert len(t1.points()) == 46
    oat = load_study(EXAMPLES / "table1_one_at_a_time.toml")
    assert len(oat.points()) > 20
    iv = load_study(EXAMPLES / "invitro_design.toml")
    pts = iv.points()
    assert len(pts) == 4 * 3 * 3 * 3 and len({p.digest for p in pts}) == len(pts)
    sens = load_study(EXAMPLES / "table1_sensitivity.toml")
    assert [a.name for a in sens.axes] == ["YM", "PR", "VolC", "PL", "RD"] and sens.outputs.morphology
    from spherofuse.studies.calibrate import load_calibration

    cal = load_calibration(EXAMPLES / "calibrate_doublet.toml")
    assert [a.name for a in cal.params] == ["G", "E"] and cal.targets[0].times == [5.0, 10.0, 25.0, 50.0]


def test_sensitivity_morphology_output_checked_before_running(tmp_path, capsys):
    """A misspelled morphology output is refused (from a one-step probe run) before any point runs."""
    p = write(tmp_path, """
    [fixed]
    "spheroids.*.particles" = 20
    [[axes]]
    parameter = "materials.cells.youngs_modulus"
    min = 0.5
    max = 3.5
    [outputs]
    morphology = true
    [outputs.analyze]
    silhouette = false
    [sensitivity]
    method = "morris"
    samples = 2
    outputs = ["final_doublet_lenght"]
    """)
    out = tmp_path / "out"
    status, err = run_cli(["sensitivity", str(p), "--out", str(out), "--in-process"], capsys)
    assert status == 2 and len(err) == 1
    assert "final_doublet_lenght: not a column of the results table" in err[0] and "final_doublet_length" in err[0]
    assert not out.exists()
