"""Where study points run: in this process, on a local Dask cluster, or on an existing Dask scheduler.

:class:`Executor` offers ``submit(spec)`` and ``next_done()`` (the record of some finished point), which is all a
sweep (bounded window of points in flight) and a calibration (Optuna ask-and-tell) need.  On Dask, each point is
one task calling :func:`spherofuse.studies.worker.run_point`; the worker writes the run folder and its
``point.json`` to the shared output location itself.  A task whose worker dies is recorded by the parent as a
failed point.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import socket
import time
from pathlib import Path
from urllib.parse import urlparse

from ..cores import usable_cores
from .keys import ArgumentError
from .worker import POINT_FILE, WorkerSettings, run_point, warm_up, write_json_atomic

CONNECT_TIMEOUT_S = 3.0
#: At most this many worker processes of a local cluster (``workers``).
MAX_LOCAL_WORKERS = 256
#: Bounded diagnostics of the local cluster, so that memory stays flat over studies of many thousand points.
LEAN_DASK_CONFIG = {"distributed.admin.log-length": 1000, "distributed.admin.low-level-log-length": 200,
                    "distributed.admin.system-monitor.log-length": 120,
                    "distributed.diagnostics.computations.max-history": 10,
                    "distributed.diagnostics.erred-tasks.max-history": 10}


def parse_address(address: str) -> tuple[str, int]:
    """Host and port of a Dask scheduler address (``tcp://host:port``, ``tls://host:port`` or ``host:port``)."""
    text = address if "://" in address else f"tcp://{address}"
    try:
        u = urlparse(text)
        host, port = u.hostname, u.port
    except ValueError as exc:
        raise ArgumentError("scheduler", f"{address!r} is not a scheduler address ({exc}); expected "
                            "tcp://HOST:PORT") from None
    if u.scheme not in ("tcp", "tls") or not host or port is None:
        raise ArgumentError("scheduler", f"{address!r} is not a scheduler address; expected tcp://HOST:PORT "
                            "(or tls://HOST:PORT)")
    return host, port


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT_S):
    """Connect to the Dask scheduler at ``address`` and return a ``distributed.Client``.

    Fails within about ``timeout`` seconds for the TCP connection plus ``timeout`` for the Dask handshake
    (:class:`~spherofuse.studies.keys.ArgumentError` naming ``scheduler``, one line) if nothing listens there,
    or what listens is not a Dask scheduler.
    """
    host, port = parse_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError | socket.timeout) else (exc.strerror or str(exc))
        raise ArgumentError("scheduler", f"cannot reach a Dask scheduler at {address} ({reason} after at most "
                            f"{timeout:g} s); start it or check the address") from None
    full = address if "://" in address else f"tcp://{address}"
    try:
        kind = asyncio.run(asyncio.wait_for(_identity(full, timeout), 2 * timeout))
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ArgumentError("scheduler", f"cannot reach a Dask scheduler at {address} (something listens there "
                            f"but did not answer as a Dask scheduler within {2 * timeout:g} s: {reason})") from None
    if kind != "Scheduler":
        raise ArgumentError("scheduler", f"{address} answers as a Dask {kind!r}, not a scheduler")
    from distributed import Client

    return Client(full, timeout=f"{4 * timeout}s")


async def _identity(address: str, timeout: float) -> str:
    """Ask the server at ``address`` who it is (the Dask ``identity`` operation)."""
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        resp = await comm.read()
    finally:
        comm.abort()
    return resp.get("type") if isinstance(resp, dict) else type(resp).__name__


class Executor:
    """Run study points in process (``in_process=True``), on a new LocalCluster, or at ``scheduler``.

    Use as a context manager.  The LocalCluster has ``workers`` processes (default: this machine's cores) with
    one thread each; Numba inside each worker gets ``cores // workers`` threads (at least 1).  ``settings``
    (:class:`~spherofuse.studies.worker.WorkerSettings`) go with every point to its worker.
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None, in_process: bool = False,
                 quiet: bool = True, settings: WorkerSettings | None = None):
        if scheduler and in_process:
            raise ArgumentError("scheduler", "a scheduler address and in-process execution exclude each other")
        if workers is not None and (scheduler or in_process):
            raise ArgumentError("workers", "sizes the local cluster only; not allowed with a scheduler address "
                                           "or in-process execution")
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise ArgumentError("workers", f"expected an integer >= 1, got {workers!r}")
        if workers is not None and workers > MAX_LOCAL_WORKERS:
            raise ArgumentError("workers", f"{workers} worker processes on one machine; at most "
                                           f"{MAX_LOCAL_WORKERS} allowed (each holds its own interpreter, ~0.3 GB)")
        self.settings = settings or WorkerSettings()
        self.scheduler = scheduler
        self.workers = workers
        self.in_process = in_process
        self.quiet = quiet
        self.client = None
        self.cluster = None
        self._queue: collections.deque = collections.deque()
        self._ac = None
        self._pending: dict = {}
        if scheduler:
            self.client = check_reachable(scheduler)  # before anything is written or started

    # ---- life cycle --------------------------------------------------------------------------------------
    def __enter__(self) -> Executor:
        warm_up(self.settings)  # compile the kernels once, here: worker processes then load the on-disk cache
        if self.in_process:
            return self
        from distributed import Client, LocalCluster

        if not self.scheduler:
            cores = usable_cores()
            n = self.workers or cores
            env = {"NUMBA_NUM_THREADS": str(max(1, cores // n)), "OMP_NUM_THREADS": "1"}
            import dask

            with dask.config.set(LEAN_DASK_CONFIG):
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.ERROR, env=env)
            self.client = Client(self.cluster)
        self.client.run(warm_up, self.settings)
        from distributed import as_completed

        self._ac = as_completed()
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    def describe(self) -> str:
        if self.in_process:
            return "in this process"
        if self.cluster is not None:
            return f"a local Dask cluster ({len(self.cluster.workers)} worker processes, 1 thread each)"
        return f"the Dask scheduler at {self.scheduler} ({self.slots} worker threads)"

    @property
    def slots(self) -> int:
        """Points that can run at once."""
        if self.client is None:
            return 1
        return max(1, sum(self.client.nthreads().values()))

    # ---- work ---------------------------------------------------------------------------------------------
    def submit(self, spec: dict) -> None:
        if self.client is None:
            self._queue.append(spec)
            return
        fut = self.client.submit(run_point, spec, self.settings, pure=False, key=f"spherofuse-point-{spec['digest']}-"
                                 f"{time.monotonic_ns()}")
        self._pending[fut.key] = spec
        self._ac.add(fut)

    @property
    def in_flight(self) -> int:
        return len(self._queue) if self.client is None else len(self._pending)

    def next_done(self) -> tuple[dict, dict]:
        """Wait for a point to finish; return ``(spec, record)`` (a lost task gives a failed record)."""
        if self.client is None:
            spec = self._queue.popleft()
            return spec, run_point(spec, self.settings)
        fut = next(self._ac)
        spec = self._pending.pop(fut.key)
        try:
            record = fut.result()
        except Exception as exc:  # noqa: BLE001 - a worker died or the task was lost: record, go on
            record = {"digest": spec["digest"], "index": spec.get("index"), "replicate": spec.get("replicate"),
                      "params": spec.get("params", {}), "status": "failed",
                      "error": f"{type(exc).__name__}: {exc} (the worker running this point was lost)",
                      "wall_s": None, "sim_s": None}
            run_dir = Path(spec["run_dir"])
            run_dir.mkdir(parents=True, exist_ok=True)
            write_json_atomic(run_dir / POINT_FILE, record)
        finally:
            fut.release()
        return spec, record
