"""``spherofuse view``: the interactive viewer, served on localhost.

``view RUN_DIR`` serves the report's 3D view and plots from a small HTTP server on 127.0.0.1; the page polls
the server, so a run still being written shows its new frames as they arrive.  ``view SCENARIO.toml`` starts
``spherofuse run`` on the scenario in a child process (the viewer never imports the solver) and shows it live;
the page lists the scenario's numeric material parameters, and "run again" starts a new run with the edited
values (each run in its own folder ``OUT/run-<k>``, its input scenario beside it), as the authors' own program
let them tune a material between runs.

Endpoints (JSON unless noted): ``/`` (page), ``/api/data`` (everything so far), ``/api/frames?from=K``
(frames from K on, the run's state, a signature of the tables), ``/api/tables``, ``/api/params``,
``POST /api/rerun`` with ``{"edits": [{"material", "key", "value"}]}``.

The server answers only its own page: a request whose ``Host`` is not ``127.0.0.1:PORT`` or
``localhost:PORT`` (DNS rebinding) or whose ``Origin`` is another site is refused (403), and ``POST /api/rerun``
needs the per-session token the page carries (header ``X-Spherofuse-Token``), so no other web page the user
visits can start runs.  Request bodies are bounded (:data:`MAX_BODY_BYTES`) and read with a timeout; every
fault is a JSON ``{"error": ...}`` answer, never a traceback.
"""

from __future__ import annotations

import hmac
import html
import json
import math
import re
import secrets
import subprocess
import sys
import tempfile
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlparse

from ..errors import InputError
from .live import snapshot
from .report import build_payload, info_sections, page, particles_chunk, read_tables, subtitle
from .scene import COLORMAPS, RunData, spheroid_colours

_CHUNK = 200  # most frames per /api/frames answer ...
_CHUNK_BYTES = 16e6  # ... and at most about this much base64 text
#: Largest request body accepted (an edit list is a few hundred bytes).
MAX_BODY_BYTES = 1 << 16
#: Seconds a client may take to send a request before the connection is dropped.
REQUEST_TIMEOUT_S = 10.0
#: Largest frame index a query may name.
MAX_FRAME_QUERY = 10**9
TOKEN_HEADER = "X-Spherofuse-Token"


def default_run_command(scenario: Path, out: Path, plugins=()) -> list[str]:
    """The child process of a live view: ``spherofuse run SCENARIO --out OUT -q [--plugin FILE.py ...]``."""
    extra = [a for p in plugins for a in ("--plugin", str(Path(p).resolve()))]
    return [sys.executable, "-m", "spherofuse", "run", str(scenario), "--out", str(out), "-q", *extra]


# ------------------------------------------------------------ scenario edits
def material_params(text: str) -> list[dict]:
    """Numeric parameters of every ``[materials.NAME]`` table of a scenario TOML."""
    from ..io.files import parse_toml

    doc = parse_toml(text, "scenario")
    out = []
    for name, table in (doc.get("materials") or {}).items():
        if not isinstance(table, dict):
            continue
        for key, value in table.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                out.append({"material": name, "key": key, "value": value})
    return out


def edit_scenario(text: str, edits: list[dict], defaults: list[dict] | None = None) -> str:
    """Set ``materials.<material>.<key> = value`` for each edit, keeping the rest of the text as it is.

    ``defaults`` (the resolved scenario's :func:`material_params`) names parameters that the file leaves to
    their defaults: such a key is added as a line under its ``[materials.<material>]`` header.

    Raises
    ------
    InputError
        An unknown material or key, a value that is not a finite number, or a layout this line editor does
        not handle (the message says which).
    """
    known = {(p["material"], p["key"]): p["value"] for p in (defaults or [])}
    known.update({(p["material"], p["key"]): p["value"] for p in material_params(text)})
    lines = text.splitlines(keepends=True)
    for e in edits:
        mat, key, value = str(e.get("material")), str(e.get("key")), e.get("value")
        if (mat, key) not in known:
            allowed = ", ".join(f"{m}.{k}" for m, k in known) or "none"
            raise InputError(
                f"edits: materials.{mat}.{key} is not a numeric material parameter; allowed: {allowed}"
            )
        if len(mat) > 200 or len(key) > 200:
            raise InputError("edits: material and key names are at most 200 characters")
        try:
            finite = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        except OverflowError:  # an integer beyond float range
            finite = False
        if not finite:
            raise InputError(f"edits: materials.{mat}.{key} = {str(value)[:40]} is not a finite number")
        val = (
            repr(float(value))
            if isinstance(known[(mat, key)], float) or isinstance(value, float)
            else str(int(value))
        )
        header = re.compile(r"^\s*\[\s*materials\s*\.\s*(\"?)" + re.escape(mat) + r"\1\s*\]\s*(#.*)?$")
        keyline = re.compile(r"^(\s*" + re.escape(key) + r"\s*=\s*)([^#\n]*?)(\s*(#.*)?)(\r?\n)?$")
        head_at, done = None, False
        for i, line in enumerate(lines):
            if header.match(line):
                head_at = i
                continue
            if head_at is not None and re.match(r"^\s*\[", line):
                break
            m = keyline.match(line) if head_at is not None else None
            if m:
                lines[i] = m.group(1) + val + (m.group(3) or "") + (m.group(5) or "")
                done = True
                break
        if not done and head_at is not None:
            if not lines[head_at].endswith("\n"):
                lines[head_at] += "\n"
            lines.insert(head_at + 1, f"{key} = {val}\n")
            done = True
        if not done:
            raise InputError(
                f"edits: materials.{mat}.{key} is not written as `{key} = ...` under "
                f"[materials.{mat}] in the scenario; edit the file by hand"
            )
    new = "".join(lines)
    check = {(p["material"], p["key"]): p["value"] for p in material_params(new)}
    for e in edits:
        if not math.isclose(float(check[(e["material"], e["key"])]), float(e["value"]), rel_tol=1e-12):
            raise InputError(f"edits: could not set materials.{e['material']}.{e['key']}")
    return new


# -------------------------------------------------------------------- state
class ViewState:
    """What the server shows: one run folder, optionally fed by a child ``spherofuse run``."""

    def __init__(
        self,
        run_dir: Path | None = None,
        *,
        scenario: Path | None = None,
        workspace: Path | None = None,
        run_command=default_run_command,
        scenario_text: str | None = None,
    ):
        self.token = secrets.token_urlsafe(24)  # proves a request comes from the page this server sent
        self.lock = threading.Lock()
        self.snap_lock = threading.Lock()
        self.snap_dir = tempfile.TemporaryDirectory(prefix="spherofuse-view-")
        self.snap_key = None
        self.generation = 0
        self.process: subprocess.Popen | None = None
        self.run_command = run_command
        self.scenario = scenario
        self.workspace = workspace
        if scenario_text is None and scenario is not None:
            scenario_text = scenario.read_text(encoding="utf-8")
        self.scenario_text = scenario_text
        self.run_dir = run_dir
        self.log_path: Path | None = None
        if scenario is not None:
            self.start_run(self.scenario_text)

    # -- runs
    def start_run(self, text: str) -> None:
        with self.lock:
            self.stop_run()
            self.workspace.mkdir(parents=True, exist_ok=True)
            k = 1
            while (self.workspace / f"run-{k}").exists() or (self.workspace / f"run-{k}.input.toml").exists():
                k += 1
            inp = self.workspace / f"run-{k}.input.toml"
            inp.write_text(text, encoding="utf-8")
            self.run_dir = self.workspace / f"run-{k}"
            self.scenario_text = text
            self.log_path = self.workspace / f"run-{k}.view.log"
            with open(self.log_path, "w") as log:
                self.process = subprocess.Popen(
                    self.run_command(inp, self.run_dir),
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                )
            self.generation += 1

    def stop_run(self) -> None:
        p = self.process
        if p is not None and p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def run_state(self, n_frames: int) -> str:
        p = self.process
        if p is None:
            return f"{n_frames} frames"
        rc = p.poll()
        if rc is None:
            return (
                f"running: {n_frames} frames so far" if n_frames else "running: waiting for the first frame"
            )
        if rc == 0:
            return f"finished: {n_frames} frames"
        tail = ""
        if self.log_path is not None and self.log_path.exists():
            lines = [ln for ln in self.log_path.read_text(errors="replace").splitlines() if ln.strip()]
            tail = lines[-1] if lines else ""
        return f"failed (exit status {rc}) after {n_frames} frames: {tail}"

    # -- data
    def open(self) -> RunData | None:
        """The run folder, or None while it holds no readable frame (a run just started, or being written).

        A trajectory still open for writing in the run's process cannot be opened by HDF5; it is then read
        from a snapshot (:func:`.live.snapshot`), refreshed when the file has grown.
        """
        if self.run_dir is None or not (self.run_dir / "trajectory.h5").exists():
            return None
        src = self.run_dir / "trajectory.h5"
        try:
            return RunData(self.run_dir)
        except (InputError, OSError, KeyError, ValueError) as exc:
            if "open for write" not in str(exc):
                return None
        with self.snap_lock:
            try:
                st = src.stat()
                key = (str(src), st.st_size, st.st_mtime_ns)
                snap = Path(self.snap_dir.name) / "trajectory.h5"
                if key != self.snap_key:
                    snapshot(src, snap)
                    self.snap_key = key
                return RunData(self.run_dir, trajectory=snap)
            except (InputError, OSError, KeyError, ValueError):
                self.snap_key = None
                return None

    def data(self) -> dict:
        run = self.open()
        if run is None:
            return {
                "title": self.run_dir.name if self.run_dir else "",
                "generation": self.generation,
                "particles": {"n": 0, "frames": [], "spheroid": [], "radius": 0.1},
                "tables": [],
                "colormaps": {},
                "spheroid_colours": spheroid_colours(2).tolist(),
            }
        try:
            out = build_payload(run, max_frames=10**9, max_mesh_mb=8.0)
        finally:
            run.close()
        out["generation"] = self.generation
        return out

    def frames(self, start: int) -> dict:
        if not 0 <= start <= MAX_FRAME_QUERY:
            raise InputError(f"from: {start}; allowed a frame index in 0..{MAX_FRAME_QUERY}")
        run = self.open()
        n = run.n_frames if run is not None else 0
        chunk, damaged = None, ""
        try:
            if run is not None and start < n:
                per_frame = len(run.spheroid) * (3 + len(run.field_names) - 1) * 2 * 4 / 3
                k = int(max(1, min(_CHUNK, _CHUNK_BYTES // max(per_frame, 1.0))))
                chunk = particles_chunk(run, range(start, min(n, start + k)))
        except (OSError, KeyError, ValueError, InputError) as exc:
            chunk = None  # a frame being written: the next poll gets it ...
            if self.process is None or self.process.poll() is not None:
                damaged = f"; damaged: {str(exc)[:300]}"  # ... unless nothing writes: the file is damaged
        finally:
            if run is not None:
                run.close()
        return {
            "generation": self.generation,
            "state": self.run_state(n) + damaged,
            "n_frames": n,
            "chunk": chunk,
            "tables_sig": self.tables_sig(),
        }

    def tables_sig(self) -> str:
        if self.run_dir is None:
            return ""
        parts = []
        for name in ("metrics.csv", "morphology.csv", "surface_metrics.csv"):
            p = self.run_dir / name
            if p.exists():
                st = p.stat()
                parts.append(f"{name}:{st.st_mtime_ns}:{st.st_size}")
        return "|".join(parts)

    def tables(self) -> dict:
        if self.run_dir is None:
            return {"tables": []}
        try:
            return {"tables": read_tables(self.run_dir)}
        except InputError:
            return {"tables": []}  # a table half-written by the run: next poll

    def resolved_params(self) -> list[dict]:
        """Material parameters of the run's resolved ``scenario.toml`` (defaults filled in), if written."""
        p = self.run_dir / "scenario.toml" if self.run_dir is not None else None
        if p is None or not p.exists():
            return []
        try:
            return material_params(p.read_text(encoding="utf-8"))
        except (InputError, OSError, ValueError):
            return []

    def params(self) -> dict:
        if self.scenario_text is None:
            return {"params": []}
        given = material_params(self.scenario_text)
        have = {(p["material"], p["key"]) for p in given}
        extra = [
            dict(p, default=True) for p in self.resolved_params() if (p["material"], p["key"]) not in have
        ]
        return {"params": given + extra}

    def rerun(self, edits: list[dict]) -> dict:
        if self.scenario_text is None:
            raise InputError(
                "rerun: this viewer shows a run folder; start it with a SCENARIO.toml to run again"
            )
        text = edit_scenario(self.scenario_text, edits, defaults=self.resolved_params())
        # refused (HTTP 400, the current run kept) before a child starts on a scenario it would refuse
        check_scenario_text(text, source="edits", base_dir=self.scenario.parent)
        self.start_run(text)
        return {
            "state": f"started {self.run_dir.name}",
            "run_dir": str(self.run_dir),
            "generation": self.generation,
        }

    def page(self) -> str:
        run = self.open()
        live = '<p>Live: <span id="sf-live-status">connecting…</span></p>' + (
            "<details open><summary>material parameters (edit, then run again)</summary>"
            '<div id="sf-params">…</div></details>'
            if self.scenario_text is not None
            else ""
        )
        data_html = f'<script>window.SF_LIVE = {{api: "/api", token: "{self.token}"}};</script>'
        if run is None:
            title = f"spherofuse view: {self.run_dir.name if self.run_dir else ''}"
            sub = html.escape(f"waiting for frames in {self.run_dir}")
            sections = ""
            if self.scenario_text is not None:
                sections = f"<section><h2>Scenario</h2><pre>{html.escape(self.scenario_text)}</pre></section>"
        else:
            try:
                title = f"spherofuse view: {run.run_dir.resolve().name}"
                sub, sections = subtitle(run), info_sections(run)
            finally:
                run.close()
        return page(title=title, subtitle=sub, sections=sections, data_html=data_html, live_html=live)


# ------------------------------------------------------------------- server
class RequestRefused(Exception):
    """A request the server answers with an HTTP error (status and one-line reason)."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def make_handler(state: ViewState):
    class Handler(BaseHTTPRequestHandler):
        server_version = "spherofuse-view"
        timeout = REQUEST_TIMEOUT_S  # a client that stalls mid-request does not hold a thread for ever

        def log_message(self, fmt, *args):  # quiet: no line per request
            pass

        def _send(self, code: int, body: bytes, ctype: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.send_header("X-Frame-Options", "DENY")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, obj, code: int = 200) -> None:
            self._send(code, json.dumps(obj, allow_nan=False).encode(), "application/json")

        # -- who may ask
        def _allowed_hosts(self) -> set[str]:
            port = self.server.server_address[1]
            return {f"127.0.0.1:{port}", f"localhost:{port}"}

        def _check_origin(self) -> None:
            """Refuse a foreign Host (DNS rebinding) or Origin (another site's page)."""
            hosts = self._allowed_hosts()
            host = (self.headers.get("Host") or "").strip().lower()
            if host not in hosts:
                raise RequestRefused(403, f"Host {host[:80]!r} refused; open http://127.0.0.1:"
                                          f"{self.server.server_address[1]}/")
            origin = self.headers.get("Origin")
            if origin is not None and origin.strip().lower() not in {f"http://{h}" for h in hosts}:
                raise RequestRefused(403, f"Origin {origin[:80]!r} refused: only this viewer's own page may ask")

        def _check_token(self) -> None:
            given = self.headers.get(TOKEN_HEADER) or ""
            if not hmac.compare_digest(given.encode(), state.token.encode()):
                raise RequestRefused(403, f"missing or wrong {TOKEN_HEADER}: only this viewer's own page may "
                                          "start runs")

        def _body(self) -> bytes:
            text = self.headers.get("Content-Length")
            if text is None:
                raise RequestRefused(411, "Content-Length required")
            try:
                n = int(text.strip())
            except ValueError:
                raise RequestRefused(400, f"Content-Length {text[:20]!r} is not a number") from None
            if n < 0:
                raise RequestRefused(400, f"Content-Length {n} is negative")
            if n > MAX_BODY_BYTES:
                raise RequestRefused(413, f"request body of {n} bytes; at most {MAX_BODY_BYTES}")
            data = self.rfile.read(n)
            if len(data) != n:
                raise RequestRefused(400, f"request body ended after {len(data)} of {n} bytes")
            return data

        def _answer(self, work) -> None:
            try:
                self._check_origin()
                work()
            except RequestRefused as exc:
                self._json({"error": str(exc)}, exc.status)
            except InputError as exc:
                self._json({"error": str(exc)}, 400)
            except (ValueError, AttributeError, TypeError, RecursionError, OverflowError) as exc:
                self._json({"error": f"bad request ({str(exc)[:200]})"}, 400)
            except (ConnectionError, TimeoutError):
                pass  # the client went away
            except Exception as exc:  # noqa: BLE001 - the server answers every fault as one line
                self._json({"error": f"internal error ({type(exc).__name__}: {str(exc)[:200]})"}, 500)

        def do_GET(self):  # noqa: N802 (http.server's name)
            def work():
                url = urlparse(self.path)
                q = parse_qs(url.query, max_num_fields=20)
                if url.path in ("/", "/index.html"):
                    self._send(200, state.page().encode(), "text/html; charset=utf-8")
                elif url.path == "/api/data":
                    self._json(state.data())
                elif url.path == "/api/frames":
                    self._json(state.frames(frame_query(q.get("from", ["0"])[0])))
                elif url.path == "/api/tables":
                    self._json(state.tables())
                elif url.path == "/api/params":
                    self._json(state.params())
                else:
                    self._json({"error": f"no such page {url.path[:80]}"}, 404)

            self._answer(work)

        def do_POST(self):  # noqa: N802
            def work():
                url = urlparse(self.path)
                if url.path != "/api/rerun":
                    raise RequestRefused(404, f"no such page {url.path[:80]}")
                self._check_token()
                body = json.loads(self._body() or b"{}")
                if not isinstance(body, dict):
                    raise InputError("edits: expected a JSON object {\"edits\": [...]}")
                edits = body.get("edits", [])
                if not isinstance(edits, list) or not all(isinstance(e, dict) for e in edits) or len(edits) > 1000:
                    raise InputError("edits: expected a list of {material, key, value}")
                self._json(state.rerun(edits))

            self._answer(work)

    return Handler


def frame_query(text: str) -> int:
    """The ``from`` of ``/api/frames``: an integer frame index in [0, :data:`MAX_FRAME_QUERY`]."""
    try:
        k = int(text.strip()) if len(text) <= 20 else None
    except ValueError:
        k = None
    if k is None or not 0 <= k <= MAX_FRAME_QUERY:
        raise InputError(f"from: {text[:20]!r}; allowed a frame index in 0..{MAX_FRAME_QUERY}")
    return k


class _Server(ThreadingHTTPServer):
    daemon_threads = True

    def handle_error(self, request, client_address):  # one line, never a traceback
        exc = sys.exc_info()[1]
        if isinstance(exc, ConnectionError | TimeoutError):  # the client went away: nothing to say
            return
        sys.stderr.write(f"spherofuse view: request from {client_address[0]} failed ({type(exc).__name__})\n")


def check_scenario_text(text: str, source: str = "scenario", base_dir=None) -> None:
    """Validate a scenario as ``spherofuse check`` does (plug-ins must be loaded already); raise the one-line
    InputError naming the key at fault and the allowed values."""
    from ..scenario import Scenario

    sc = Scenario.from_toml_string(text, source=source, base_dir=base_dir)
    if sc.solver["dt"] != "auto":  # a given step must be below the stable step of the active terms
        from ..simulation import Simulation

        Simulation(sc)


def make_state(target, *, out=None, force: bool = False, run_command=default_run_command,
               scenario_text: str | None = None) -> ViewState:
    """Check ``target`` (a run folder or a scenario file) and build the server's state.

    ``scenario_text``: the scenario to run instead of the file's own text (``--set`` applied); ``target`` is
    still the input that ``force`` never replaces.  The scenario is validated before anything is written.
    """
    from ..io.files import prepare_output_dir, read_text_input

    target = Path(target)
    if target.suffix == ".toml" and not target.is_dir():
        text = scenario_text if scenario_text is not None else read_text_input(target, "target")
        material_params(text)  # refuse bad TOML before anything starts
        check_scenario_text(text, source=str(target), base_dir=target.parent)
        workspace = Path(out) if out is not None else Path("view_runs") / target.stem
        prepare_output_dir(workspace, force, inputs=[target], purpose="view")
        return ViewState(scenario=target, workspace=workspace, run_command=run_command, scenario_text=text)
    if target.is_dir():
        RunData(target).close()  # no frames, no trajectory: one-line error
        return ViewState(run_dir=target)
    raise InputError(f"target: {target} is neither a run folder nor a .toml scenario file")


def start_server(state: ViewState, port: int = 8765) -> ThreadingHTTPServer:
    if not 0 <= port <= 65535:
        raise InputError(f"port: {port} is not in 0..65535")
    try:
        server = _Server(("127.0.0.1", port), make_handler(state))
    except OSError as exc:
        raise InputError(
            f"port: cannot listen on 127.0.0.1:{port} ({exc.strerror}); choose another or 0"
        ) from None
    return server


def serve(
    target,
    *,
    out=None,
    force: bool = False,
    port: int = 8765,
    open_browser: bool = False,
    seconds: float | None = None,
    quiet: bool = False,
    stream=None,
    run_command=default_run_command,
    plugins=(),
    scenario_text: str | None = None,
) -> None:
    """Serve the viewer until interrupted (or for ``seconds``).

    ``plugins``: plug-in files (``--plugin``) the live run of a scenario loads (the viewer itself never imports
    them: the run is a child ``spherofuse run``); they are loaded here too, to validate the scenario before
    anything is written.  ``scenario_text``: the scenario to run instead of ``target``'s text (``--set``).
    """
    if plugins:
        from ..plugins import load_plugins

        load_plugins(plugins)
        base_command = run_command

        def run_command(scenario, out):
            return base_command(scenario, out, plugins=plugins)

    state = make_state(target, out=out, force=force, run_command=run_command, scenario_text=scenario_text)
    server = start_server(state, port)
    url = f"http://127.0.0.1:{server.server_address[1]}/"
    if not quiet and stream is not None:
        what = f"live run of {target} in {state.run_dir}" if state.scenario is not None else str(target)
        stream.write(f"spherofuse view: {what} at {url} (Ctrl-C stops)\n")
        stream.flush()
    if open_browser:
        import webbrowser

        webbrowser.open(url)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True)
    thread.start()
    try:
        t0 = time.monotonic()
        while thread.is_alive() and (seconds is None or time.monotonic() - t0 < seconds):
            time.sleep(0.2)
    finally:
        server.shutdown()
        server.server_close()
        state.stop_run()


__all__ = [
    "COLORMAPS",
    "ViewState",
    "check_scenario_text",
    "edit_scenario",
    "make_state",
    "material_params",
    "serve",
    "start_server",
]
