"""spherofuse: simulate the fusion of 3D-bioprinted cell spheroids.

The package follows a one-way data flow::

    scenario file -> initial state -> stepping -> trajectory.h5 -> surfaces / morphology / plots / reports

The solver (``scenario``, ``geometry``, ``kernels``, ``neighbors``, ``forces``, ``integrate``,
``simulation``) never imports the analysis side (``surface``, ``analysis``, ``viz``, ``studies``), and the
analysis side reads trajectory files through :mod:`spherofuse.io` only.  The names below are imported lazily,
so ``import spherofuse.io`` does not load the solver.
"""

import os as _os

__version__ = "0.1.0"

# Numba's OpenMP threading layer makes idle worker threads spin (the OpenMP default, OMP_WAIT_POLICY=ACTIVE);
# on a machine shared with other jobs the spinning threads take the cores the working ones need, and two
# threads measured 2-10x slower than one.  PASSIVE makes them sleep (benchmarks/bench_threads.py).  It must be
# in the environment before the OpenMP runtime loads (at Numba's first parallel launch).  A valid value the
# user set (ACTIVE or PASSIVE, any case) is kept; an empty or other value counts as unset: libgomp would print
# "Invalid value for environment variable OMP_WAIT_POLICY" (even under -q) and spin.
if _os.environ.get("OMP_WAIT_POLICY", "").strip().upper() not in ("ACTIVE", "PASSIVE"):
    _os.environ["OMP_WAIT_POLICY"] = "PASSIVE"

_LAZY = {
    "Scenario": "spherofuse.scenario",
    "Simulation": "spherofuse.simulation",
    "run_scenario": "spherofuse.simulation",
    "load_trajectory": "spherofuse.io.trajectory",
    "TrajectoryReader": "spherofuse.io.trajectory",
    "register_term": "spherofuse.registry",
    "load_plugin": "spherofuse.plugins",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'spherofuse' has no attribute {name!r}")
