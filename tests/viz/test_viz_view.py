"""``spherofuse view``: the server's answers, live frames from a running process, edits between runs."""

from __future__ import annotations

import json
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.viz.live import clear_consistency_flags, lookup3, snapshot
from spherofuse.viz.report import dequantise
from spherofuse.viz.view import edit_scenario, make_state, material_params, start_server

FAKE = Path(__file__).with_name("viz_fake_run.py")

SCENARIO = """# a scenario
seed = 3

[materials.cells]
model = "solid"
youngs_modulus = 1.5   # kPa-ish
poisson_ratio = 0.3

[[spheroids]]
centre = [0.0, 0.0, 0.0]
radius = 1.0
material = "cells"
"""


def fake_command(n_frames=12, pause=0.15):
    return lambda scen, out: [
        sys.executable,
        str(FAKE),
        str(scen),
        "--out",
        str(out),
        str(n_frames),
        str(pause),
    ]


class Server:
    def __init__(self, state):
        self.state = state
        self.httpd = start_server(state, 0)
        self.base = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def get(self, path):
        return json.loads(urllib.request.urlopen(self.base + path, timeout=10).read())

    def post(self, path, obj):
        req = urllib.request.Request(
            self.base + path,
            data=json.dumps(obj).encode(),
            method="POST",
            headers={"Content-Type": "application/json", "X-Spherofuse-Token": self.state.token},
        )
        try:
            return json.loads(urllib.request.urlopen(req, timeout=10).read())
        except urllib.error.HTTPError as exc:
            return {"status": exc.code, **json.loads(exc.read())}

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()
        self.state.stop_run()


def test_params_and_edits_keep_the_text():
    params = material_params(SCENARIO)
    assert [(p["key"], p["value"]) for p in params] == [("youngs_modulus", 1.5), ("poisson_ratio", 0.3)]
    new = edit_scenario(SCENARIO, [{"material": "cells", "key": "youngs_modulus", "value": 4.0}])
    assert "youngs_modulus = 4.0   # kPa-ish" in new and new.replace("4.0", "1.5") == SCENARIO
    with pytest.raises(InputError, match=r"allowed: cells.youngs_modulus, cells.poisson_ratio"):
        edit_scenario(SCENARIO, [{"material": "cells", "key": "model", "value": 1}])
    # a parameter the file leaves to its default (named by the resolved scenario) is added under its table
    added = edit_scenario(
        SCENARIO,
        [{"material": "cells", "key": "elastic_limit", "value": 0.05}],
        defaults=[{"material": "cells", "key": "elastic_limit", "value": 0.02}],
    )
    assert "[materials.cells]\nelastic_limit = 0.05\nmodel" in added
    assert {"material": "cells", "key": "elastic_limit", "value": 0.05} in material_params(added)
    with pytest.raises(InputError, match="finite"):
        edit_scenario(SCENARIO, [{"material": "cells", "key": "poisson_ratio", "value": float("nan")}])


def test_view_run_dir_endpoints(viz_run):
    srv = Server(make_state(viz_run))
    try:
        data = srv.get("/api/data")
        assert data["particles"]["frames"] == list(range(12)) and data["tables"]
        fr = srv.get("/api/frames?from=10")
        assert fr["chunk"]["frames"] == [10, 11] and fr["state"] == "12 frames"
        assert srv.get("/api/frames?from=12")["chunk"] is None
        assert srv.get("/api/params") == {"params": []}
        page = urllib.request.urlopen(srv.base + "/", timeout=10).read().decode()
        assert "window.SF_LIVE = {api: \"/api\", token: " in page and "Provenance" in page
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(srv.base + "/nothing", timeout=10)
        assert srv.post("/api/rerun", {"edits": []})["status"] == 400  # a run folder cannot be re-run
    finally:
        srv.close()


def test_view_scenario_live_and_rerun(tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO)
    srv = Server(make_state(scen, out=tmp_path / "ws", run_command=fake_command(12, 0.15)))
    try:
        seen, got, t0 = set(), 0, time.monotonic()
        while time.monotonic() - t0 < 30:
            j = srv.get(f"/api/frames?from={got}")
            if j["chunk"]:
                got += len(j["chunk"]["frames"])
            seen.add(j["state"].split(":")[0])
            if j["state"].startswith("finished"):
                break
            time.sleep(0.1)
        assert got == 12 and "running" in seen and "finished" in seen  # frames seen while the run went on
        assert srv.get("/api/params")["params"][0] == {
            "material": "cells",
            "key": "youngs_modulus",
            "value": 1.5,
        }
        bad = srv.post("/api/rerun", {"edits": [{"material": "cells", "key": "nope", "value": 1}]})
        assert bad["status"] == 400 and "allowed" in bad["error"]
        r = srv.post("/api/rerun", {"edits": [{"material": "cells", "key": "youngs_modulus", "value": 7.0}]})
        assert r["generation"] == 2 and r["run_dir"].endswith("run-2")
        assert "youngs_modulus = 7.0" in (tmp_path / "ws" / "run-2.input.toml").read_text()
        t0 = time.monotonic()
        while (
            not srv.get("/api/frames?from=0")["state"].startswith("finished") and time.monotonic() - t0 < 30
        ):
            time.sleep(0.2)
        import h5py

        with h5py.File(tmp_path / "ws" / "run-2" / "trajectory.h5", "r") as f:
            assert f.attrs["seed"] == 7.0  # the new run got the edited parameter
        assert (tmp_path / "ws" / "run-1" / "trajectory.h5").exists()  # the earlier run is kept
    finally:
        srv.close()


def test_failed_run_is_reported(tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO)
    st = make_state(
        scen,
        out=tmp_path / "ws",
        run_command=lambda s, o: [
            sys.executable,
            "-c",
            "import sys; print('boom: dt too large'); sys.exit(2)",
        ],
    )
    try:
        st.process.wait(timeout=20)
        state = st.frames(0)["state"]
        assert state.startswith("failed (exit status 2)") and "boom: dt too large" in state
    finally:
        st.stop_run()


def test_snapshot_reads_a_file_open_for_writing(tmp_path):
    import h5py

    from spherofuse.io import TrajectoryReader

    # a trajectory written with a version 3 superblock (libver="latest"), still open for writing
    f = h5py.File(tmp_path / "t.h5", "w", libver="latest")
    try:
        f["particles/spheroid"] = np.zeros(5, np.int32)
        f.create_dataset("frames/time", data=np.arange(3.0), maxshape=(None,), chunks=(16,))
        f.create_dataset(
            "frames/positions",
            data=np.arange(3.0)[:, None, None] * np.ones((3, 5, 3)),
            maxshape=(None, 5, 3),
            chunks=(1, 5, 3),
        )
        f.flush()
        raw = (tmp_path / "t.h5").read_bytes()[:64]
        assert raw[8] == 3 and raw[11] != 0  # consistency flags set while open for writing
        snap = snapshot(tmp_path / "t.h5", tmp_path / "snap" / "t.h5")
        with TrajectoryReader(snap) as r:
            assert r.n_frames == 3 and np.allclose(r.positions(2), 2.0)
    finally:
        f.close()
    # the checksum we write is HDF5's: a closed file's stored superblock checksum equals lookup3 of it
    raw = (tmp_path / "t.h5").read_bytes()[:64]
    end = 12 + 4 * raw[9]
    assert lookup3(raw[:end]) == int.from_bytes(raw[end : end + 4], "little")
    assert clear_consistency_flags(tmp_path / "t.h5") is False  # nothing to clear once closed
    with h5py.File(tmp_path / "t.h5", "r"):
        pass
    # a version 0 superblock keeps its flags at byte 20; clearing them leaves a readable file
    g = tmp_path / "v0.h5"
    with h5py.File(g, "w") as h:
        h["x"] = np.arange(4)
    data = bytearray(g.read_bytes())
    assert data[8] == 0
    data[20] = 1
    g.write_bytes(bytes(data))
    assert clear_consistency_flags(g) is True and g.read_bytes()[20:24] == bytes(4)
    with h5py.File(g, "r") as h:
        assert list(h["x"][...]) == [0, 1, 2, 3]
    assert lookup3(b"") == 0xDEADBEEF and lookup3(b"Four score and seven years ago") == 0x17770551


def test_view_bad_input(viz_run, viz_empty_run, tmp_path, capsys):
    assert main(["view", str(tmp_path / "nothing"), "-q"]) == 2
    assert "neither a run folder nor a .toml" in capsys.readouterr().err
    assert main(["view", str(viz_empty_run), "-q"]) == 2
    assert "holds no frames" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("= nope")
    assert main(["view", str(bad), "-q"]) == 2
    assert "not valid TOML" in capsys.readouterr().err
    state = make_state(viz_run)
    srv = start_server(state, 0)
    try:
        with pytest.raises(InputError, match="cannot listen"):
            start_server(state, srv.server_address[1])
    finally:
        srv.server_close()
    assert main(["view", str(viz_run), "--port", "0", "--seconds", "0.3", "-q"]) == 0


def test_view_data_matches_trajectory(viz_run):
    from spherofuse.io import load_trajectory

    st = make_state(viz_run)
    chunk = st.frames(0)["chunk"]
    pos = dequantise(chunk["positions"], 3).reshape(len(chunk["frames"]), -1, 3)
    traj = load_trajectory(viz_run)
    assert np.allclose(pos, traj.positions, atol=np.ptp(traj.positions) / 65535)
