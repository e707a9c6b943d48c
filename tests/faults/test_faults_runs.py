"""Corrupt run folders: every reading verb (mesh, analyze, plot, render, report, view, compare) refuses each
fault with one line naming the file and the fault, and writes nothing."""

from __future__ import annotations

import os
import shutil

import h5py
import numpy as np
import pytest

VITRO = ("fusion_type,doublet_length_um,doublet_width_um,contact_length_um\n"
         "low,400,210,60\nlow,410,205,70\nlow,395,200,65\nmedium,380,230,150\nmedium,370,240,160\n")


def _h5(run, fn):
    with h5py.File(run / "trajectory.h5", "r+") as f:
        fn(f)


def _replace(f, name, data):
    del f[name]
    f[name] = data


def _nan_frame(value):
    def fn(f):
        ds = f["frames/positions"]
        last = ds.shape[0] - 1  # the last frame: every reading verb reads it (compare samples only that one)
        x = ds[last]
        x[3, 1] = value
        ds[last] = x
    return fn


def _truncate(run):
    p = run / "trajectory.h5"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 3])


def _spheroid_table_rows(f):
    _replace(f, "spheroids/radius", np.array([1.0]))


#: name -> (corrupt(run) , structural: detected when the folder is opened, not only when a frame is read)
CORRUPTIONS = {
    "nan position": (lambda r: _h5(r, _nan_frame(np.nan)), False),
    "infinite position": (lambda r: _h5(r, _nan_frame(np.inf)), False),
    "positions wrong particle count": (lambda r: _h5(r, lambda f: _replace(
        f, "frames/positions", np.zeros((4, f["particles/spheroid"].shape[0] + 1, 3), np.float32))), True),
    "positions two-dimensional": (lambda r: _h5(r, lambda f: _replace(f, "frames/positions", np.zeros((4, 3)))),
                                  True),
    "positions as text": (lambda r: _h5(r, lambda f: _replace(f, "frames/positions", np.array([b"x"] * 4))), True),
    "time longer than frames": (lambda r: _h5(r, lambda f: _replace(f, "frames/time", np.arange(9.0))), True),
    "time nan": (lambda r: _h5(r, lambda f: _replace(f, "frames/time", np.array([0.0, np.nan, 0.2, 0.3]))), True),
    "time backwards": (lambda r: _h5(r, lambda f: _replace(f, "frames/time", np.array([0.3, 0.2, 0.1, 0.0]))),
                       True),
    "time two-dimensional": (lambda r: _h5(r, lambda f: _replace(f, "frames/time", np.zeros((4, 2)))), True),
    "format_version 2": (lambda r: _h5(r, lambda f: f.attrs.__setitem__("format_version", 2)), True),
    "format_version text": (lambda r: _h5(r, lambda f: f.attrs.__setitem__("format_version", "one")), True),
    "spheroid id negative": (lambda r: _h5(r, lambda f: _replace(
        f, "particles/spheroid", np.full(f["particles/spheroid"].shape, -1, np.int32))), True),
    "spheroid id out of range": (lambda r: _h5(r, lambda f: _replace(
        f, "particles/spheroid", np.full(f["particles/spheroid"].shape, 99, np.int32))), True),
    "spheroid ids as floats": (lambda r: _h5(r, lambda f: _replace(
        f, "particles/spheroid", np.zeros(f["particles/spheroid"].shape))), True),
    "fewer spheroid rows than ids": (lambda r: _h5(r, _spheroid_table_rows), True),
    "spheroid radius nan": (lambda r: _h5(r, lambda f: _replace(f, "spheroids/radius", np.array([np.nan, 1.0]))),
                            True),
    "mass wrong shape": (lambda r: _h5(r, lambda f: _replace(f, "particles/mass", np.ones(3))), True),
    "mass nan": (lambda r: _h5(r, lambda f: _replace(
        f, "particles/mass", np.full(f["particles/spheroid"].shape, np.nan))), True),
    "rest positions wrong shape": (lambda r: _h5(r, lambda f: _replace(f, "particles/rest_position",
                                                                          np.zeros((2, 3)))), True),
    "velocities wrong shape": (lambda r: _h5(r, lambda f: _replace(f, "frames/velocities", np.zeros((4, 2, 3)))),
                               True),
    "field shorter than frames": (lambda r: _h5(r, lambda f: _replace(
        f, "frames/density", np.ones((2, f["particles/spheroid"].shape[0])))), True),
    "positions missing": (lambda r: _h5(r, lambda f: f.__delitem__("frames/positions")), True),
    "particles missing": (lambda r: _h5(r, lambda f: f.__delitem__("particles")), True),
    "truncated file": (_truncate, True),
    "empty file": (lambda r: (r / "trajectory.h5").write_bytes(b""), True),
    "text instead of HDF5": (lambda r: (r / "trajectory.h5").write_text("not hdf5\n" * 100), True),
    "trajectory is a folder": (lambda r: ((r / "trajectory.h5").unlink(), (r / "trajectory.h5").mkdir()), True),
    "no trajectory": (lambda r: (r / "trajectory.h5").unlink(), True),
}

#: Faults of the files beside the trajectory that a verb reads (refused by the verbs that read them).
SIDE_FILES = {
    "scenario.toml not UTF-8": (lambda r: (r / "scenario.toml").write_bytes(b"name = \"\xe9\xff\"\n"), ("report",)),
}

READERS = ("mesh", "analyze", "plot", "render", "report", "view", "compare")


def _argv(verb_name, run, out, vitro):
    return {
        "mesh": ["mesh", run, "--out", out, "-q", "--format", "ply"],
        "analyze": ["analyze", run, "--out", out, "-q"],
        "plot": ["plot", run, "--out", out, "-q"],
        "render": ["render", run, "--out", out, "-q", "--no-video", "--size", "64x64", "--ssaa", "1"],
        "report": ["report", run, "--out", out / "report.html", "-q"],
        "view": ["view", run, "--port", "0", "--seconds", "0", "-q"],
        "compare": ["compare", "--in-vitro", vitro, "--in-silico", run, "--out", out, "-q"],
    }[verb_name]


@pytest.fixture()
def vitro(tmp_path):
    p = tmp_path / "vitro.csv"
    p.write_text(VITRO)
    return p


def _corrupt_copy(synthetic_run, tmp_path, corrupt):
    run = tmp_path / "run"
    shutil.copytree(synthetic_run, run)
    (run / "morphology.csv").unlink(missing_ok=True)
    corrupt(run)
    return run


CASES = [(name, v) for name, (_, structural) in CORRUPTIONS.items() for v in READERS
         if structural or v != "view"]


@pytest.mark.parametrize("name,verb_name", CASES)
def test_corrupt_run_refused(verb, synthetic_run, tmp_path, vitro, name, verb_name):
    run = _corrupt_copy(synthetic_run, tmp_path, CORRUPTIONS[name][0])
    out = tmp_path / "out"
    line = verb.refused(_argv(verb_name, run, out, vitro), watch=[run], absent=[out])
    assert "trajectory" in line or "RUN_DIR" in line or "run" in line


@pytest.mark.parametrize("name,verb_name", [(n, v) for n, (_, vs) in SIDE_FILES.items() for v in vs])
def test_corrupt_side_file_refused(verb, synthetic_run, tmp_path, vitro, name, verb_name):
    run = _corrupt_copy(synthetic_run, tmp_path, SIDE_FILES[name][0])
    out = tmp_path / "out"
    verb.refused(_argv(verb_name, run, out, vitro), watch=[run], absent=[out], contains="UTF-8")


@pytest.mark.parametrize("verb_name", ["analyze", "report", "render"])
def test_the_intact_copy_is_accepted(verb, synthetic_run, tmp_path, vitro, verb_name):
    """Positive control: the same copy, uncorrupted, passes (so each refusal above is the fault's)."""
    run = _corrupt_copy(synthetic_run, tmp_path, lambda r: None)
    code, _, err = verb(_argv(verb_name, run, tmp_path / "out", vitro))
    assert code == 0, err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_trajectory_fifo_refused_without_blocking(verb, synthetic_run, tmp_path, vitro):
    run = _corrupt_copy(synthetic_run, tmp_path, lambda r: ((r / "trajectory.h5").unlink(),
                                                            os.mkfifo(r / "trajectory.h5")))
    for name in ("analyze", "mesh", "report"):
        verb.refused(_argv(name, run, tmp_path / "out", vitro), absent=[tmp_path / "out"], contains="FIFO")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
@pytest.mark.parametrize("table,verb_name", [("metrics.csv", "report"), ("morphology.csv", "plot"),
                                             ("morphology.csv", "compare")])
def test_table_fifo_in_a_run_folder_refused(verb, synthetic_run, tmp_path, vitro, table, verb_name):
    def fifo(r):
        (r / table).unlink(missing_ok=True)
        os.mkfifo(r / table)

    run = _corrupt_copy(synthetic_run, tmp_path, fifo)
    out = tmp_path / "out"
    verb.refused(_argv(verb_name, run, out, vitro), absent=[out], contains="FIFO")
