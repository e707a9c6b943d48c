"""Numba kernels built twice: serial for one-thread runs, ``parallel=True`` for more (issue 15).

A ``parallel=True`` kernel takes several times longer to compile than its serial twin, and small runs (below
:data:`spherofuse.simulation.PARALLEL_MIN_PARTICLES`, such as ``spherofuse demo``) step on one thread, where the
parallel build buys nothing.  :func:`parallel_kernel` compiles each build lazily on first use and calls the
parallel one only when Numba runs more than one thread (``numba.get_num_threads()``, which
``Simulation`` sets from ``solver.threads``), so a first small run compiles only serial code.  Both builds are
the same Python function (``prange`` is ``range`` in the serial one) and give the same results: every kernel
writes each particle's outputs from that particle's own loop.
"""

from __future__ import annotations

import functools
import types

import numba
from numba import njit


class ParallelKernel:
    """A kernel with a serial and a parallel Numba build of the same function (see the module docstring)."""

    def __init__(self, fn, name=None, **options):
        functools.update_wrapper(self, fn)
        self.py_func = fn
        # twins with their own qualified names, so that the builds get separate cache files (Numba's cache is
        # keyed by the function's name, not by its options)
        self.parallel = njit(parallel=True, cache=True, **options)(fn if name is None else _twin(fn, name))
        self.serial = njit(cache=True, **options)(_twin(fn, (name or fn.__name__) + "_serial"))

    def __call__(self, *args):
        if numba.get_num_threads() > 1:
            return self.parallel(*args)
        return self.serial(*args)


def _twin(fn, name):
    """``fn`` under another name (the same code, globals and docstring)."""
    twin = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__, fn.__closure__)
    twin.__qualname__ = fn.__qualname__.rsplit(".", 1)[0] + "." + name if "." in fn.__qualname__ else name
    twin.__module__ = fn.__module__
    twin.__doc__ = fn.__doc__
    return twin


def parallel_kernel(fn=None, **options):
    """Decorator replacing ``@njit(parallel=True, cache=True)`` for kernels called from Python; keyword
    ``options`` (e.g. ``fastmath={"contract"}``) go to both builds, except ``name``: the builds' name, so that the
    same function can be built twice with different options (``parallel_kernel(name=..., ...)(fn)``)."""
    if fn is None:
        return lambda f: ParallelKernel(f, **options)
    return ParallelKernel(fn, **options)


__all__ = ["ParallelKernel", "parallel_kernel"]
