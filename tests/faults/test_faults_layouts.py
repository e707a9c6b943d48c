"""Bad deposition plans (``[layout] kind = "csv"``): every fault is one line naming the file and line, quoting at
most a short excerpt of it (the path may name any file)."""

from __future__ import annotations

import os

import pytest
from fault_tools import TINY_SCENARIO

HEAD = TINY_SCENARIO.split("[[spheroids]]")[0]
GOOD = "x,y,z,radius\n-1.05,0,0,1\n1.05,0,0,1\n"
LONG = "9" * 5000

CSV_CASES = {
    "empty": "",
    "comments only": "# nothing\n\n",
    "header only": "x,y,z,radius\n",
    "no size column": "x,y,z\n0,0,0\n",
    "two size columns": "x,y,z,radius,cells\n0,0,0,1,100\n",
    "missing z": "x,y,radius\n0,0,1\n",
    "unknown column": "x,y,z,radius,colour\n0,0,0,1,red\n",
    "duplicate column": "x,y,z,radius,x\n0,0,0,1,0\n",
    "long header": "x,y,z,radius," + "q" * 5000 + "\n0,0,0,1,2\n",
    "too few fields": "x,y,z,radius\n0,0,1\n",
    "too many fields": "x,y,z,radius\n0,0,0,1,5\n",
    "not a number": "x,y,z,radius\nabc,0,0,1\n",
    "long not a number": f"x,y,z,radius\n{'a' * 5000},0,0,1\n",
    "nan": "x,y,z,radius\nnan,0,0,1\n",
    "inf": "x,y,z,radius\n0,inf,0,1\n",
    "radius zero": "x,y,z,radius\n0,0,0,0\n",
    "radius negative": "x,y,z,radius\n0,0,0,-1\n",
    "radius 1e300": "x,y,z,radius\n0,0,0,1e300\n",
    "radius 1e-300": "x,y,z,radius\n0,0,0,1e-300\n",
    "centre 1e300": "x,y,z,radius\n1e300,0,0,1\n",
    "overlap": "x,y,z,radius\n0,0,0,1\n0.5,0,0,1\n",
    "particles not integer": "x,y,z,radius,particles\n0,0,0,1,many\n",
    "particles 10^9": "x,y,z,radius,particles\n0,0,0,1,1000000000\n",
    "particles too few": "x,y,z,radius,particles\n0,0,0,1,5\n",
    "cells without units": "x,y,z,cells\n0,0,0,10000\n",
    "long name": "x,y,z,radius,name\n0,0,0,1," + "n" * 500 + "\n",
    "unknown material": "x,y,z,radius,material\n0,0,0,1,stone\n",
    "long material": "x,y,z,radius,material\n0,0,0,1," + "m" * 500 + "\n",
    "long huge number": f"x,y,z,radius\n{LONG},0,0,1\n",
    "unclosed quote": 'x,y,z,radius\n"0,0,0,1\n',
}


def _scenario(tmp_path, csv_text: str | bytes | None, file_name: str = "plan.csv") -> object:
    if csv_text is not None:
        data = csv_text if isinstance(csv_text, bytes) else csv_text.encode()
        (tmp_path / file_name).write_bytes(data)
    path = tmp_path / "s.toml"
    path.write_text(HEAD + f'\n[layout]\nkind = "csv"\nfile = "{file_name}"\nmaterial = "cells"\n')
    return path


def test_good_plan_is_valid(verb, tmp_path):
    assert verb(["check", _scenario(tmp_path, GOOD), "-q"])[0] == 0


@pytest.mark.parametrize("case", sorted(CSV_CASES))
def test_bad_plan_refused(verb, tmp_path, case):
    line = verb.refused(["check", _scenario(tmp_path, CSV_CASES[case]), "-q"], watch=[tmp_path])
    assert "9" * 100 not in line and "a" * 100 not in line and "q" * 100 not in line  # short excerpts only
    assert len(line) < 400


@pytest.mark.parametrize("data", [b"x,y,z,radius\n\xff\xfe,0,0,1\n", b"\x00\x01\x02" * 100],
                         ids=["latin1", "binary"])
def test_binary_plan_refused(verb, tmp_path, data):
    verb.refused(["check", _scenario(tmp_path, data), "-q"], watch=[tmp_path])


def test_plan_naming_other_files_quotes_only_an_excerpt(verb, tmp_path):
    """A layout path naming some other file (here a long secret line) quotes at most a short excerpt."""
    secret = "token=" + "s3cr3t" * 200
    (tmp_path / "notes.txt").write_text(f"{secret}\nmore {secret}\n")
    line = verb.refused(["check", _scenario(tmp_path, None, "notes.txt"), "-q"], watch=[tmp_path])
    assert "s3cr3t" * 10 not in line


def test_plan_that_is_not_a_file_refused(verb, tmp_path):
    (tmp_path / "dir.csv").mkdir()
    verb.refused(["check", _scenario(tmp_path, None, "dir.csv"), "-q"], watch=[tmp_path], contains="folder")
    verb.refused(["check", _scenario(tmp_path, None, "missing.csv"), "-q"], watch=[tmp_path])
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "pipe.csv")
        verb.refused(["check", _scenario(tmp_path, None, "pipe.csv"), "-q"], watch=[tmp_path], contains="FIFO")
    if os.path.exists("/dev/zero"):
        verb.refused(["check", _scenario(tmp_path, None, "/dev/zero"), "-q"], watch=[tmp_path], contains="device")
