import contextlib

import numba
import numpy as np
import pytest

from spherofuse.forces.elastic import (
    ST_VENANT_KIRCHHOFF,
    force_weights,
    hourglass_coefficients,
    hourglass_constants,
    hourglass_forces,
    hourglass_pairs,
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
                 law=ST_VENANT_KIRCHHOFF, hourglass=2.0):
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
        self.rev_start, self.rev_pair = rev_start, rev_pair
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
        # hourglass control (the engine's default beta = 2; 0 = the plain MLS solid)
        self.beta = np.full(n, float(hourglass))
        self.hg_coef = hourglass_coefficients(self.x0, self.h, self.start, self.index, self.beta,
                                              self.lam + self.kv + 2.0 * self.mu)
        self.hg_rest, self.hg_inv_rest, self.hg_rev_pos = hourglass_constants(self.x0, self.start, self.index,
                                                                              rev_pair)
        self.hg_grad_rev = np.zeros((len(self.index), 3))
        self.hg_energy = np.zeros(n)
        self.hg_plastic = np.zeros(len(self.index))  # the pairs' plastic residuals q_ij
        self.plastic = np.zeros((n, 9))
        self.pv = np.zeros((n, 9))
        self.grad_u = np.zeros((n, 9))
        self.yielded = np.zeros(n, np.uint8)  # particles that flowed in the last stress pass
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
                   self.law, self.grad_u, self.yielded)
        f = np.zeros_like(x)
        if self.beta.any():  # as SolidTerm.add_forces: q flows, dU_hg/dF into pv, then the fixed-F pair forces
            self.hourglass(x, self.pv, f, flow=True)
        mls_forces(*self.rev, self.pv, f)
        return f

    def hourglass(self, x, pv, f, flow=False):
        """The hourglass kernels alone: add dU_hg/dF to ``pv`` and the fixed-F pair forces to ``f`` (``flow``: update
        the plastic residuals ``hg_plastic`` first, else hold them)."""
        hold = np.zeros(self.n, np.uint8)  # nobody yielded: the plastic residuals are held
        hourglass_pairs(x, self.x0, self.start, self.index, self.grad_u, self.hg_coef, self.hg_rest, self.hg_inv_rest,
                        self.vol, pv, self.hg_plastic, self.g1, self.g2, self.alpha, self.yielded if flow else hold,
                        self.hg_rev_pos, self.hg_grad_rev, self.hg_energy, f)
        hourglass_forces(self.rev_start, self.hg_grad_rev, f)

    def hourglass_only(self, x):
        """The hourglass forces alone at ``x`` (N, 3), gathered like the engine's (fills ``hg_energy``)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        with single_thread():
            pv = np.zeros((self.n, 9))
            # the stress pass for its F - I only (scratch plastic strain and outputs: the body is left as it was)
            mls_stress(x, self.x0, self.start, self.index, self.d, self.vol, self.lam, self.mu, self.kv, self.g1,
                       self.g2, self.alpha, self.plastic.copy(), pv, np.zeros(self.n), np.zeros(self.n),
                       np.zeros(self.n), self.law, self.grad_u, np.zeros(self.n, np.uint8))
            pv[:] = 0.0
            f = np.zeros_like(x)
            self.hourglass(x, pv, f)
            mls_forces(*self.rev, pv, f)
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
