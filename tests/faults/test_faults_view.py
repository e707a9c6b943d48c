"""The live viewer answers only its own page: checks against a live server on 127.0.0.1 (foreign Host and
Origin, the per-session token, bounded bodies, absurd numbers) -- each answered with a JSON error, never a
traceback, and no run started."""

from __future__ import annotations

import http.client
import json
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

from spherofuse.viz.view import make_state, start_server

SCENARIO = """[materials.cells]
model = "solid"
youngs_modulus = 1.5

[[spheroids]]
centre = [0.0, 0.0, 0.0]
radius = 1.0
material = "cells"
"""
FAKE = Path(__file__).resolve().parents[1] / "viz" / "viz_fake_run.py"


class Live:
    """A viewer served on 127.0.0.1 on a free port; raw requests with any headers."""

    def __init__(self, state):
        self.state = state
        self.httpd = start_server(state, 0)
        self.port = self.httpd.server_address[1]
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def request(self, method, path, body=None, headers=None, host=None):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=15)
        try:
            conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
            conn.putheader("Host", host if host is not None else f"127.0.0.1:{self.port}")
            for k, v in (headers or {}).items():
                conn.putheader(k, v)
            data = b"" if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
            if "Content-Length" not in (headers or {}) and method == "POST":
                conn.putheader("Content-Length", str(len(data)))
            conn.endheaders()
            if data:
                conn.send(data)
            r = conn.getresponse()
            raw = r.read()
            return r.status, (json.loads(raw) if r.getheader("Content-Type") == "application/json" else raw)
        finally:
            conn.close()

    def rerun(self, edits, **headers):
        base = {"Content-Type": "application/json", "X-Spherofuse-Token": self.state.token}
        base.update({k.replace("_", "-"): v for k, v in headers.items()})
        return self.request("POST", "/api/rerun", {"edits": edits}, headers={k: v for k, v in base.items() if v})

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()
        self.state.stop_run()


@pytest.fixture()
def live(tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO)
    cmd = (lambda s, o: [sys.executable, str(FAKE), str(s), "--out", str(o), "3", "0.05"])
    srv = Live(make_state(scen, out=tmp_path / "ws", run_command=cmd))
    yield srv
    srv.close()


@pytest.fixture()
def live_run(synthetic_run):
    srv = Live(make_state(synthetic_run))
    yield srv
    srv.close()


EDIT = [{"material": "cells", "key": "youngs_modulus", "value": 2.0}]


def _runs(ws: Path) -> list[str]:
    return sorted(p.name for p in ws.iterdir() if p.name.endswith(".input.toml"))


def test_own_page_may_rerun(live, tmp_path):
    """Positive control: the page's own request (right Host, Origin and token) starts a run."""
    status, body = live.rerun(EDIT, Origin=f"http://127.0.0.1:{live.port}")
    assert status == 200 and body["generation"] == 2
    assert _runs(tmp_path / "ws") == ["run-1.input.toml", "run-2.input.toml"]
    page = live.request("GET", "/")[1].decode()
    assert live.state.token in page


@pytest.mark.parametrize("headers,host", [
    ({"Origin": "http://evil.example"}, "evil.example"),
    ({"Origin": "http://evil.example"}, None),
    ({}, "evil.example"),
    ({}, "127.0.0.1.evil.example:80"),
    ({"Origin": "null"}, None),
    ({"Origin": "http://127.0.0.1:1"}, None),
    ({"X-Spherofuse-Token": ""}, None),
    ({"X-Spherofuse-Token": "guess"}, None),
], ids=["evil-origin-and-host", "evil-origin", "evil-host", "rebinding-host", "null-origin", "other-port",
        "no-token", "wrong-token"])
def test_foreign_requests_cannot_start_runs(live, tmp_path, headers, host):
    base = {"Content-Type": "application/json", "X-Spherofuse-Token": live.state.token, **headers}
    status, body = live.request("POST", "/api/rerun", {"edits": EDIT}, host=host,
                                headers={k: v for k, v in base.items() if v})
    assert status == 403 and "error" in body
    assert _runs(tmp_path / "ws") == ["run-1.input.toml"]


@pytest.mark.parametrize("path", ["/api/data", "/api/frames?from=0", "/api/tables", "/api/params", "/"])
def test_foreign_host_reads_nothing(live_run, path):
    status, body = live_run.request("GET", path, host="evil.example")
    assert status == 403 and "error" in body
    status, _ = live_run.request("GET", path, host="localhost:" + str(live_run.port))
    assert status == 200


@pytest.mark.parametrize("query", ["-5", "1e999", "99999999999999999999999", "x", "9" * 5000, "0x10"])
def test_absurd_frame_queries_are_errors(live_run, query):
    status, body = live_run.request("GET", f"/api/frames?from={query}")
    assert status == 400 and "from" in body["error"]


BODIES = {
    "negative length": (b"{}", {"Content-Length": "-1"}, 400),
    "length not a number": (b"{}", {"Content-Length": "many"}, 400),
    "length huge": (b"{}", {"Content-Length": str(10**12)}, 413),
    "not JSON": (b"{nope", {}, 400),
    "JSON not an object": (b"[1, 2]", {}, 400),
    "edits not a list": (b'{"edits": 3}', {}, 400),
    "edit not an object": (b'{"edits": [3]}', {}, 400),
    "huge float": (b'{"edits": [{"material": "cells", "key": "youngs_modulus", "value": 1e400}]}', {}, 400),
    "huge integer": (b'{"edits": [{"material": "cells", "key": "youngs_modulus", "value": 1' + b"0" * 400 + b"}]}",
                     {}, 400),
    "integer beyond conversion": (b'{"edits": [{"material": "cells", "key": "youngs_modulus", "value": '
                                  + b"9" * 5000 + b"}]}", {}, 400),
    "deeply nested": (b'{"edits": ' + b"[" * 20000 + b"]" * 20000 + b"}", {}, 400),
    "unknown key": (b'{"edits": [{"material": "cells", "key": "nope", "value": 1}]}', {}, 400),
}


@pytest.mark.parametrize("case", sorted(BODIES))
def test_bad_bodies_are_errors(live, tmp_path, case):
    body, headers, want = BODIES[case]
    base = {"Content-Type": "application/json", "X-Spherofuse-Token": live.state.token, **headers}
    t0 = time.monotonic()
    status, answer = live.request("POST", "/api/rerun", body, headers=base)
    assert status == want and "error" in answer
    assert time.monotonic() - t0 < 10
    assert _runs(tmp_path / "ws") == ["run-1.input.toml"]


def test_a_stalled_client_does_not_hold_the_server(live_run):
    """A body promised but never sent: the other requests are answered meanwhile."""
    s = socket.create_connection(("127.0.0.1", live_run.port), timeout=5)
    try:
        s.sendall(f"POST /api/rerun HTTP/1.1\r\nHost: 127.0.0.1:{live_run.port}\r\nX-Spherofuse-Token: "
                  f"{live_run.state.token}\r\nContent-Length: 100\r\n\r\n{{".encode())
        status, _ = live_run.request("GET", "/api/params")
        assert status == 200
    finally:
        s.close()


def test_a_damaged_frame_is_reported_not_polled_for_ever(tmp_path, synthetic_run):
    import shutil

    import h5py

    run = tmp_path / "run"
    shutil.copytree(synthetic_run, run)
    with h5py.File(run / "trajectory.h5", "r+") as f:
        x = f["frames/positions"][2]
        x[0, 0] = float("nan")
        f["frames/positions"][2] = x
    srv = Live(make_state(run))
    try:
        status, body = srv.request("GET", "/api/frames?from=2")
        assert status == 200 and body["chunk"] is None and "damaged" in body["state"] and "NaN" in body["state"]
        status, body = srv.request("GET", "/api/data")
        assert status == 400 and "NaN" in body["error"]
    finally:
        srv.close()


@pytest.mark.parametrize("value", [-1.0, 1e308])
def test_rerun_with_a_value_the_scenario_refuses_keeps_the_current_run(live, tmp_path, value):
    status, body = live.rerun([{"material": "cells", "key": "youngs_modulus", "value": value}])
    assert status == 400 and "youngs_modulus" in body["error"] and "\n" not in body["error"]
    assert _runs(tmp_path / "ws") == ["run-1.input.toml"] and live.state.run_dir.name == "run-1"
