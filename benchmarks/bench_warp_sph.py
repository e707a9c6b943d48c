"""Benchmark (issue 15): our fluid step against NVIDIA Warp's CPU SPH example, same particle count, one run.

What is compared.  (a) Warp's own ``warp/examples/core/example_sph.py`` (Müller et al. 2003 SPH: poly6 density,
spiky pressure, Laplacian viscosity, a ``wp.HashGrid`` rebuilt every substep) on device ``"cpu"`` at its default
size (smoothing length 0.8: 62,499 particles, 40 substeps a frame), headless (``stage_path=None``: no USD or
OpenGL), run unmodified by its ``Example.step`` with ``sim_step_to_frame_ratio`` set to the block's substep count,
so a block executes exactly the example's substep (grid build, density, acceleration, bounds, kick, drift).  It
runs in a subprocess of Warp's own interpreter (``--warp-python``, a venv outside the repository) that stays
alive for the whole run and waits on a pipe while our blocks run.  Its kernels are compiled (``wp.load_module``)
and one substep is run before any timing; every block ends with ``wp.synchronize()``.  (b) ``Simulation.step``
of our fluid doublet (``bench_fluid_step.scenario``: two fluid spheroids of 31,249 particles, pull,
Lennard-Jones, collisions and adhesion links on) -- 62,498 particles, within 0.002 % of Warp's.  Blocks of the
two alternate (Warp first in odd blocks, ours first in even ones) so both see the same machine load; the
per-step wall time of every block is printed and the best and the median block of each are compared.

Threads.  Warp's CPU device is serial: the generated CPU entry point of a kernel loops over the launch's
threads one after another on the calling thread (``cpu_module_template_forward`` in ``warp/_src/codegen.py``,
Warp 1.20; ``wp.config.enable_cpu_blocks`` only interleaves the lanes of a block as fibers on that same thread),
and ``HashGrid.build`` on the CPU is a serial loop and radix sort (``native/hashgrid.cpp``).  No setting gives it
a second core; the worker prints its CPU-seconds per wall-second (at most 1.0 for one thread) and how many of
its threads computed during a block (from /proc/self/task).  So the like-for-
like comparison is one thread against one thread; with ``--threads 1 2`` (and ``NUMBA_NUM_THREADS`` >= 2) ours
also runs on two threads and that ratio is printed marked as ours-on-2 against Warp-on-1.

Where it is not fair (the numbers say how much):
* Different models.  Per particle our step does much more: float64 (Warp's example float32), an elastic-plastic
  stress with an MLS velocity gradient and a deformation-gradient update per particle besides pressure and
  viscosity, and the whole engine step (pull, Lennard-Jones, collisions, adhesion links, damping, integration).
* Different neighbourhoods.  The cost per particle-step follows the neighbours visited.  The mean neighbour
  count within the support (self excluded) is counted exactly for both (outside the timing); for Warp also the
  estimate from its density (rho / m particles per unit volume times 4/3 pi h^3, minus self, as the brief asks)
  and the candidates its ``hash_grid_query`` visits.  Warp's example starts on a cubic lattice of spacing h
  (about 3 neighbours within h) and its 25^3-cell hash grid folds the 25 x 100 x 25-cell particle column
  four-fold, so each query walks ~100 candidates: that is the example as shipped, not the best Warp could do.
  The example's fluid also changes as it falls and piles up (``--warp-advance-frames`` skips frames, untimed,
  before the first block); our doublet changes little over a few hundred steps.
* Different search strategies, both as the code ships: Warp rebuilds its grid every substep; ours keeps a
  Verlet table and rebuilds it once a particle has moved half the skin (the rebuilds per step are printed).
* A "step" is one substep of Warp (dt = 0.008) and one step of ours (its own stable dt): throughput is
  particle-steps per second, not simulated time per second.

Usage (the lead's real measurement on a quiet machine)::

    .venv/bin/python benchmarks/bench_warp_sph.py [--warp-python /work/warpvenv/bin/python] [--blocks 5]
        [--warp-substeps 10] [--ours-steps 40] [--threads 1 [2]] [--warp-advance-frames 0]

``--worker`` is internal: the mode the script runs in under Warp's interpreter.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

DEFAULT_WARP_PYTHON = "/work/warpvenv/bin/python"


# ---- (a) Warp, run by Warp's interpreter ---------------------------------------------------------------------------
def warp_worker() -> int:
    """Serve ``run K`` / ``stats`` / ``quit`` lines on stdin with one JSON line each on the original stdout.

    Warp prints its banner and messages on stdout, so the protocol keeps a private copy of that descriptor and
    fd 1 is pointed at stderr."""
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    import numpy as np
    import warp as wp

    wp.config.quiet = True
    wp.init()
    from warp.examples.core import example_sph

    wp.ScopedTimer.enabled = False  # the example's "step took" prints; timing is done here

    @wp.kernel
    def count_neighbours(grid: wp.uint64, x: wp.array(dtype=wp.vec3), h: float,
                         inside: wp.array(dtype=int), visited: wp.array(dtype=int)):
        # the same query as the example's kernels: hash_grid_query returns every point of the cells the ball
        # overlaps (aliased cells included); the example's kernels keep those closer than h
        i = wp.hash_grid_point_id(grid, wp.tid())
        xi = x[i]
        # int(0), not 0: Warp makes a local it may reassign in a loop only from a typed constructor
        n_in = int(0)  # noqa: UP018
        n_seen = int(0)  # noqa: UP018
        for j in wp.hash_grid_query(grid, xi, h):
            if j != i:
                n_seen += 1
                if wp.length(x[j] - xi) < h:
                    n_in += 1
        inside[i] = n_in
        visited[i] = n_seen

    with wp.ScopedDevice("cpu"):
        ex = example_sph.Example(stage_path=None)
        frame_substeps = ex.sim_step_to_frame_ratio
        wp.load_module(example_sph, device="cpu")  # compile the example's kernels before any timing
        wp.load_module(device="cpu")  # and this module's counting kernel
        inside = wp.zeros(ex.n, dtype=int)
        visited = wp.zeros(ex.n, dtype=int)
        done = 0

        def run(k: int) -> tuple[float, float, int]:
            ex.sim_step_to_frame_ratio = k  # Example.step runs this many substeps of its own code
            wp.synchronize()
            t0 = thread_ticks()
            w0, c0 = time.perf_counter(), time.process_time()
            ex.step()
            wp.synchronize()
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            t1 = thread_ticks()
            # threads that computed: more than 5 % of the block's wall time on a core
            busy = sum((t1[t] - t0.get(t, 0)) / os.sysconf("SC_CLK_TCK") > 0.05 * wall for t in t1)
            return wall, cpu, busy

        run(1)  # first launches (grid allocation), untimed
        done = 1
        print(json.dumps({"n": ex.n, "h": ex.smoothing_length, "dt": ex.dt, "frame_substeps": frame_substeps,
                          "warp": wp.__version__, "device": str(wp.get_device())}), file=proto)
        for line in sys.stdin:
            cmd = line.split()
            if not cmd or cmd[0] == "quit":
                break
            if cmd[0] == "advance":  # whole frames of the example, untimed
                run(int(cmd[1]) * frame_substeps)
                done += int(cmd[1]) * frame_substeps
                print(json.dumps({"substeps_done": done}), file=proto)
            elif cmd[0] == "run":
                k = int(cmd[1])
                wall, cpu, busy = run(k)
                done += k
                print(json.dumps({"wall": wall, "cpu": cpu, "steps": k, "substeps_done": done,
                                  "busy_threads": busy}), file=proto)
            elif cmd[0] == "stats":
                # rebuilt on the current positions, as the next substep will do first (it rebuilds it again)
                ex.grid.build(ex.x, ex.smoothing_length)
                wp.launch(count_neighbours, dim=ex.n, inputs=[ex.grid.id, ex.x, ex.smoothing_length, inside,
                                                             visited])
                rho = ex.rho.numpy()  # density of the last substep
                h = ex.smoothing_length
                est = float(np.mean(rho / ex.particle_mass) * 4.0 / 3.0 * np.pi * h ** 3 - 1.0)
                y = ex.x.numpy()[:, 1]
                print(json.dumps({"inside": float(inside.numpy().mean()), "visited": float(visited.numpy().mean()),
                                  "from_density": est, "rho_mean": float(rho.mean()),
                                  "y_range": [float(y.min()), float(y.max())]}), file=proto)
            else:
                print(json.dumps({"error": f"unknown command {line.strip()!r}"}), file=proto)
    return 0


def thread_ticks() -> dict[int, int]:
    """CPU clock ticks (user + system) of each thread of this process (Linux /proc; empty elsewhere)."""
    ticks = {}
    task = Path("/proc/self/task")
    for t in task.iterdir() if task.is_dir() else ():
        try:
            fields = (t / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        ticks[int(t.name)] = int(fields[11]) + int(fields[12])  # utime, stime: fields 14, 15 of stat(5)
    return ticks


class Warp:
    """The Warp worker subprocess: one request, one JSON answer."""

    def __init__(self, python: str):
        self.proc = subprocess.Popen([python, str(Path(__file__).resolve()), "--worker"], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, bufsize=1)
        self.info = self._read()

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"error: the Warp worker exited (status {self.proc.wait()}); its stderr is above")
        return json.loads(line)

    def ask(self, cmd: str) -> dict:
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.write("quit\n")
            self.proc.stdin.close()
            self.proc.wait(timeout=60)


# ---- (b) ours ------------------------------------------------------------------------------------------------------
def our_neighbours(sim) -> tuple[float, float]:
    """Mean neighbours per fluid particle within the support h_ij (self excluded) at the last step, and the mean
    row length of the Verlet table (support plus skin)."""
    import numpy as np

    fl = sim.fluid
    p, nbr, cnt = fl._packed, fl.nbr, fl.cnt
    width = int(cnt.max())
    rows = nbr[:, :width]
    used = np.arange(width)[None, :] < cnt[:, None]
    safe = np.where(used, rows, 0)
    d2 = ((p[safe, :3] - p[:, None, :3]) ** 2).sum(-1)
    hij = 0.5 * (p[safe, 3] + p[:, None, 3])
    own = safe == np.arange(len(p))[:, None]
    inside = used & ~own & (d2 < hij * hij)
    return float(inside.sum() / len(p)), float(cnt.mean())


def main(argv=None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_args import count

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--warp-python", default=DEFAULT_WARP_PYTHON, help="python of a venv with warp-lang")
    parser.add_argument("--blocks", type=count(1), default=5, help="timed blocks of each (interleaved)")
    parser.add_argument("--warp-substeps", type=count(1), default=10, help="Warp substeps per block")
    parser.add_argument("--ours-steps", type=count(1), default=40, help="our steps per block")
    parser.add_argument("--threads", type=count(1), nargs="+", default=[1],
                        help="our thread counts (Warp's CPU device always uses one)")
    parser.add_argument("--warp-advance-frames", type=count(0), default=0,
                        help="frames of Warp's example to run, untimed, before the first block")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return warp_worker()
    if not (os.path.isfile(args.warp_python) and os.access(args.warp_python, os.X_OK)):
        print(f"error: no Warp python at {args.warp_python} (make one: python3 -m venv /work/warpvenv && "
              f"/work/warpvenv/bin/pip install warp-lang numpy; or pass --warp-python)", file=sys.stderr)
        return 2
    has_warp = subprocess.run([args.warp_python, "-c", "import warp"], capture_output=True)
    if has_warp.returncode != 0:
        print(f"error: {args.warp_python} cannot import warp (pip install warp-lang into its venv, or pass "
              "--warp-python)", file=sys.stderr)
        return 2

    import numba
    from bench_fluid_step import scenario

    from spherofuse.simulation import Simulation

    t0 = time.perf_counter()
    warp = Warp(args.warp_python)
    n = warp.info["n"]
    print(f"Warp {warp.info['warp']} example_sph on {warp.info['device']}: N = {n}, h = {warp.info['h']}, "
          f"dt = {warp.info['dt']:g}, {warp.info['frame_substeps']} substeps a frame; compiled and warmed in "
          f"{time.perf_counter() - t0:.0f} s", flush=True)
    try:
        if args.warp_advance_frames:
            t0 = time.perf_counter()
            r = warp.ask(f"advance {args.warp_advance_frames}")
            print(f"Warp advanced {args.warp_advance_frames} frames (untimed, {time.perf_counter() - t0:.0f} s): "
                  f"substep {r['substeps_done']}", flush=True)
        threads = [t for t in args.threads if t <= numba.config.NUMBA_NUM_THREADS]
        if skipped := sorted(set(args.threads) - set(threads)):
            print(f"skipped our thread counts {skipped}: NUMBA_NUM_THREADS = {numba.config.NUMBA_NUM_THREADS}")
        t0 = time.perf_counter()
        sim = Simulation(scenario(n))
        if abs(sim.n - n) > 0.01 * n:
            raise SystemExit(f"error: our doublet has {sim.n} particles, Warp's example {n} (more than 1 % apart)")
        for t in threads:  # compile (cached after the first run) and warm on each thread count
            sim.threads = t
            sim.step(2)
        print(f"ours: N = {sim.n} ({(sim.n - n) / n * 100:+.3f} % of Warp's), set up and warmed in "
              f"{time.perf_counter() - t0:.0f} s; numba {numba.__version__}, threading layer "
              f"{numba.threading_layer()}", flush=True)

        warp_wall, ours_wall = [], {t: [] for t in threads}
        warp_nbs, ours_nbs = [], []  # neighbours within the support after each block
        for b in range(args.blocks):
            order = ["warp", *threads] if b % 2 == 0 else [*threads, "warp"]
            for who in order:
                load = os.getloadavg()[0]
                if who == "warp":
                    r = warp.ask(f"run {args.warp_substeps}")
                    warp_wall.append(r["wall"] / r["steps"])
                    warp_nb = warp.ask("stats")
                    warp_nbs.append(warp_nb["inside"])
                    busy = f"{r['busy_threads']} busy thread{'s' if r['busy_threads'] != 1 else ''}"
                    print(f"block {b + 1} Warp   1 thread : {r['wall'] / r['steps'] * 1e3:8.2f} ms/step "
                          f"{n * r['steps'] / r['wall'] / 1e6:6.3f} M particle-steps/s  CPU/wall "
                          f"{r['cpu'] / r['wall']:.2f} ({busy})  neighbours "
                          f"{warp_nb['inside']:.1f} (density estimate {warp_nb['from_density']:.1f}, "
                          f"query visits {warp_nb['visited']:.0f})  substep {r['substeps_done']}  load {load:.2f}",
                          flush=True)
                else:
                    sim.threads = who
                    builds = sim.fluid.builds
                    w0, c0 = time.perf_counter(), time.process_time()
                    sim.step(args.ours_steps)
                    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
                    ours_wall[who].append(wall / args.ours_steps)
                    ours_nb = our_neighbours(sim)
                    ours_nbs.append(ours_nb[0])
                    print(f"block {b + 1} ours   {who} thread{'s' if who > 1 else ' '}: "
                          f"{wall / args.ours_steps * 1e3:8.2f} ms/step "
                          f"{sim.n * args.ours_steps / wall / 1e6:6.3f} M particle-steps/s  CPU/wall "
                          f"{cpu / wall:.2f}  neighbours {ours_nb[0]:.1f} (table rows {ours_nb[1]:.1f}, "
                          f"{(sim.fluid.builds - builds) / args.ours_steps:.2f} rebuilds/step)  step "
                          f"{sim.state.steps_done}  load {load:.2f}", flush=True)
    finally:
        warp.close()

    def summary(name: str, walls: list[float], count: int, nb: float) -> tuple[float, float]:
        best, med = min(walls), statistics.median(walls)
        print(f"{name}: best {best * 1e3:8.2f} ms/step = {count / best / 1e6:6.3f} M particle-steps/s, median "
              f"{med * 1e3:8.2f} ms/step = {count / med / 1e6:6.3f} M/s; {nb:.1f} neighbours within the support "
              f"(mean of the blocks) = {count * nb / best / 1e6:6.1f} M neighbour pairs/s (best)")
        return count / best, count / med

    print("---")
    w_best, w_med = summary("Warp  1 thread ", warp_wall, n, statistics.mean(warp_nbs))
    for t in threads:
        label = f"ours  {t} thread{'s' if t > 1 else ' '}"
        o_best, o_med = summary(label, ours_wall[t], sim.n, statistics.mean(ours_nbs))
        note = "" if t == 1 else "  (ours on 2 threads, Warp's CPU device on its only 1)"
        print(f"ratio ours/Warp, particle-steps/s, {t} vs 1 thread: best {o_best / w_best:.2f}, median "
              f"{o_med / w_med:.2f}{note}")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; {args.blocks} blocks of "
          f"{args.warp_substeps} Warp substeps / {args.ours_steps} steps of ours")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
