"""Kernels built twice (spherofuse.jit): one thread runs the serial build only, and both builds agree."""

import numba
import numpy as np
from conftest import single_thread
from numba import prange

from spherofuse.forces.density import sph_density
from spherofuse.jit import parallel_kernel
from spherofuse.neighbors import neighbour_list


def _scaled_sum(x, out):
    for i in prange(x.shape[0]):
        acc = 0.0
        for j in range(x.shape[1]):
            acc += x[i, j] * (j + 1)
        out[i] = acc


def test_one_thread_compiles_only_the_serial_build():
    kernel = parallel_kernel(_scaled_sum)
    x = np.arange(12.0).reshape(4, 3)
    out = np.zeros(4)
    with single_thread():
        kernel(x, out)
    assert kernel.serial.signatures and not kernel.parallel.signatures
    assert np.array_equal(out, x @ np.array([1.0, 2.0, 3.0]))


def test_serial_and_parallel_builds_give_the_same_bits():
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 3, size=(3000, 3))
    h = rng.uniform(0.2, 0.4, 3000)
    m = rng.uniform(0.5, 1.5, 3000)
    start, index = neighbour_list(x, float(h.max()))
    serial = sph_density.serial(x, m, h, start, index)
    previous = numba.get_num_threads()
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    try:
        parallel = sph_density.parallel(x, m, h, start, index)
    finally:
        numba.set_num_threads(previous)
    assert np.array_equal(serial, parallel)


def test_package_import_sets_a_passive_openmp_wait_policy_unless_the_user_set_one():
    import os
    import subprocess
    import sys

    code = "import os, spherofuse; print(os.environ['OMP_WAIT_POLICY'])"
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "PASSIVE"
    out = subprocess.run([sys.executable, "-c", code], env={**env, "OMP_WAIT_POLICY": "ACTIVE"},
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ACTIVE"
    for unset in ("", "  ", "garbage"):     # empty or invalid: counts as unset (libgomp would warn and spin)
        out = subprocess.run([sys.executable, "-c", code], env={**env, "OMP_WAIT_POLICY": unset},
                             capture_output=True, text=True, check=True)
        assert out.stdout.strip() == "PASSIVE", repr(unset)
