"""Set-up time of a solid doublet (issue 15: 1,000,000 particles set up in under 10 s).

Times ``Simulation(scenario)`` whole (sampling, support radii, rest neighbourhoods, MLS weights, reverse
neighbourhoods, Verlet list, first stress pass), then its solid stages one by one, on the threads Numba has.
Prints wall and CPU time (``time.process_time``, the fair figure on a shared machine) and the load average.
Compilation is excluded: a small doublet is set up first.  Run::

    .venv/bin/python benchmarks/bench_setup.py [N ...]      # default: 1000000
"""

from __future__ import annotations

import os
import sys
import time

import numba

from spherofuse.forces.elastic import force_weights, mls_weights, reverse_neighbourhoods
from spherofuse.geometry import rest_neighbourhoods
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation


def doublet(n_total: int) -> Scenario:
    per = n_total // 2
    radius = (per / 100) ** (1 / 3)  # the particle spacing of the default doublet
    return Scenario.default().with_overrides({
        "spheroids.0.particles": per, "spheroids.1.particles": per,
        "spheroids.0.radius": radius, "spheroids.1.radius": radius,
        "spheroids.0.centre": [-radius - 0.05, 0.0, 0.0], "spheroids.1.centre": [radius + 0.05, 0.0, 0.0],
    })


def timed(label, fn, *args):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args)
    print(f"  {label:<28s} {time.perf_counter() - t0:7.2f} s wall {time.process_time() - c0:7.2f} s CPU", flush=True)
    return out


def main(argv: list[str]) -> int:
    sizes = [int(a) for a in argv] or [1_000_000]
    Simulation(doublet(2000))  # compile (cached after the first run)
    for n in sizes:
        print(f"N = {n}: load average {os.getloadavg()[0]:.1f}, {numba.get_num_threads()} threads", flush=True)
        sim = timed("Simulation(scenario) total", Simulation, doublet(n))
        st = sim.state
        start, index = timed("rest_neighbourhoods", rest_neighbourhoods, st.x0, st.h, st.spheroid)
        d, _ = timed("mls_weights", mls_weights, st.x0, st.h, start, index)
        rev = timed("reverse_neighbourhoods", reverse_neighbourhoods, start, index, st.n)
        timed("force_weights", force_weights, start, d, rev[1])
        print(f"  rest pairs {len(index)} ({len(index) / st.n:.1f} per particle); "
              f"peak RSS {_peak_rss_mb():.0f} MB", flush=True)
        del sim, start, index, d, rev
    return 0


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
