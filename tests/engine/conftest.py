import contextlib

import numba
import numpy as np
import pytest

from spherofuse.forces.elastic import (
    ST_VENANT_KIRCHHOFF,
    force_weights,
    lame,
    mls_forces,
    mls_stress,
    mls_weights,
    reverse_neighbourhoods,
)
from spherofuse.geometry import rest_neighbourhoods, sample_sphere, support_radii


@contextlib.contextmanager
def single_thread():
    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


class MLSBody:
    """A body of particles with MLS rest neighbourhoods, for kernel-level tests."""

    def __init__(self, x0, youngs=1.0, poisson=0.3, kv=0.0, gamma1=0.0, gamma2=0.0, scale=1.2, rho=1.0, vol=None,
                 law=ST_VENANT_KIRCHHOFF):
        self.x0 = np.ascontiguousarray(x0, dtype=np.float64)
        n = len(x0)
        self.n = n
        self.h = scale * support_radii(self.x0)
        group = np.zeros(n, np.int64)
        self.start, self.index = rest_neighbourhoods(self.x0, self.h, group)
        self.d, bad = mls_weights(self.x0, self.h, self.start, self.index)
        assert len(bad) == 0
        rev_start, rev_pair, rev_owner = reverse_neighbourhoods(self.start, self.index, n)
        dsum, d_rev = force_weights(self.start, self.d, rev_pair)
        self.rev = (dsum, rev_start, rev_owner, d_rev)
        lam, mu = lame(youngs, poisson)
        self.lam = np.full(n, lam)
        self.mu = np.full(n, mu)
        self.kv = np.full(n, kv)
        self.g1 = np.full(n, gamma1)
        self.g2 = np.full(n, gamma2)
        self.alpha = np.ones(n)
        self.law = np.full(n, law, np.int64)
        self.vol = np.full(n, 1.0) if vol is None else np.asarray(vol, float)
        self.m = rho * self.vol
        self.plastic = np.zeros((n, 9))
        self.pv = np.zeros((n, 9))
        self.det_f = np.zeros(n)
        self.sn = np.zeros(n)
        self.pn = np.zeros(n)

    def forces(self, x):
        x = np.ascontiguousarray(x, dtype=np.float64)
        with single_thread():  # small bodies: thread start-up would dominate (and stall on a busy machine)
            return self._forces(x)

    def _forces(self, x):
        mls_stress(x, self.x0, self.start, self.index, self.d, self.vol, self.lam, self.mu, self.kv, self.g1,
                   self.g2, self.alpha, self.plastic, self.pv, self.det_f, self.sn, self.pn,
                   self.law)
        f = np.zeros_like(x)
        mls_forces(*self.rev, self.pv, f)
        return f

    def gradients(self, x):
        """MLS deformation gradients F_i (N, 3, 3) = I + sum_j (u_j - u_i) d_ij^T."""
        u = x - self.x0
        counts = np.diff(self.start)
        owner = np.repeat(np.arange(self.n), counts)
        du = u[self.index] - u[owner]
        g = np.zeros((self.n, 3, 3))
        np.add.at(g, owner, du[:, :, None] * self.d[:, None, :])
        return g + np.eye(3)


@pytest.fixture(scope="session")
def ball():
    pts, spacing = sample_sphere(1.0, 300)
    return MLSBody(pts, youngs=2.0, poisson=0.4, kv=1.0, vol=np.full(len(pts), 4.0 / 3.0 * np.pi / len(pts)))


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q
