"""Volume exclusion between spheroids: a contact pressure from the SPH density (issue 11, "one body at contact").

Each particle i measures how much of its kernel the particles of *other* spheroids fill (their SPH colour):

    c_i = sum_{j not in S(i)} v_j W_poly6(|x_i - x_j|, h_i)

(v_j the rest volumes): c is about 1 deep inside another spheroid, about 1/2 on its surface and below 1/2 for
particles that only touch it.  The contact energy penalises the filling beyond the touching level c0:

    U = sum_{i solid} v_i K/2 (c_i - c0)_+^2,        K = c M_i,

with M_i the P-wave modulus lambda + 2 mu + k_v of i's material, c the key ``stiffness`` and c0 the key
``threshold`` (0.25: particles of two spheroids stay about one spacing apart); its exact gradient
is a central pair force between particles of different spheroids,

    f_i = -K v_i v_j [(c_i - c0)_+ W'(r, h_i) + (c_j - c0)_+ W'(r, h_j)] (x_i - x_j) / r   (W' <= 0: repulsive).

So particles of two spheroids that meet at a surface feel little (the neck can form and the Lennard-Jones and
pull forces hold it), while a particle pushed into another spheroid meets the pressure K (c - c0) of that
spheroid's material: a stress, the same at every resolution (the kernel spans the same number of particles).  A
pair repulsion at the rest spacing cannot do this: two lattices interleave at 0.87 spacings (body-centred
positions) at little cost.  Momentum and angular momentum are conserved (central, equal and opposite forces),
and the force is the gradient of U, so with the symplectic integrator it creates no energy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..jit import parallel_kernel
from ..kernels import POLY6_NORM
from ..schema import Key
from .base import Term
from .density import other_spheroid_colour
from .elastic import lame

#: contacts one particle can have at once across a flat interface (the stiffness bound of the stable step of the
#: pair interactions: Lennard-Jones, links)
MAX_CONTACTS = 6


@njit(cache=True, inline="always")
def _poly6_slope(r, h):
    """dW_poly6/dr = -6 r 315/(64 pi h^9) (h^2 - r^2)^2 for r < h, else 0."""
    if r >= h:
        return 0.0
    q = h * h - r * r
    return -6.0 * r * POLY6_NORM / h**9 * q * q


# the overlap measure's kernel fill, c_i = sum_{j of another spheroid} v_j W_poly6(|x_ij|, h_i): one kernel
other_colour = other_spheroid_colour


@parallel_kernel
def contact_forces(x, vol, h, group, start, index, modulus_k, threshold, colour, force):
    """Add the contact forces (module docstring) for colours ``colour``; returns the contact energy U.

    ``modulus_k[i]`` is K of particle i (0 for particles that carry no contact energy, e.g. fluid ones).  The
    list is full (i->j and j->i), so each particle gathers its own force without atomics.
    """
    n = x.shape[0]
    energy = np.zeros(n)
    for i in prange(n):
        ei = colour[i] - threshold
        gi = modulus_k[i] * vol[i] * ei if ei > 0.0 else 0.0
        if ei > 0.0:
            energy[i] = 0.5 * modulus_k[i] * vol[i] * ei * ei
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for p in range(start[i], start[i + 1]):
            j = index[p]
            if group[j] == group[i]:
                continue
            ej = colour[j] - threshold
            gj = modulus_k[j] * vol[j] * ej if ej > 0.0 else 0.0
            if gi == 0.0 and gj == 0.0:
                continue
            a0 = x[i, 0] - x[j, 0]
            a1 = x[i, 1] - x[j, 1]
            a2 = x[i, 2] - x[j, 2]
            r = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            if r == 0.0:
                continue
            # dU/dr of this pair: g_i v_j W'(r, h_i) + g_j v_i W'(r, h_j); force on i is -dU/dr r_hat
            s = -(gi * vol[j] * _poly6_slope(r, h[i]) + gj * vol[i] * _poly6_slope(r, h[j])) / r
            f0 += s * a0
            f1 += s * a1
            f2 += s * a2
        force[i, 0] += f0
        force[i, 1] += f1
        force[i, 2] += f2
    return energy.sum()


CONTACT_KEYS = {
    "enabled": Key("bool", True, "", "Contact pressure between particles of different spheroids (at least one of "
                   "them solid) from the SPH colour of the other spheroids: excludes volume, so fused solid "
                   "spheroids meet at a surface instead of passing into each other (docs/physics.md)."),
    "stiffness": Key("float", 2.0, "1", "Contact stiffness c in units of the material's P-wave modulus "
                     "M = lambda + 2 mu + k_v: the contact pressure is c M (colour - threshold).",
                     lo=0.0, lo_open=True, hi=10.0),
    "threshold": Key("float", 0.25, "1", "Filling c0 of a particle's kernel by other spheroids above which the "
                     "contact pressure acts (about 1/2 at another spheroid's surface, 0.3-0.4 for particles that "
                     "touch it; 0.25 keeps the surfaces of fused spheroids one spacing apart, so their union keeps "
                     "its volume: validation/contact).",
                     lo=0.1, hi=0.9),
}

#: |grad c| <= integral of |W_poly6'| over the ball = pi 315/(64 pi) / h (the stable-step bound of the contact)
COLOUR_GRADIENT_BOUND = math.pi * POLY6_NORM


class ContactTerm(Term):
    """Volume-excluding contact pressure between particles of different spheroids (see spherofuse.forces.contact)."""

    name = "contact"
    table = "interactions.contact"
    keys = CONTACT_KEYS
    order = 45
    metric_defaults = {"contact_energy": 0.0}
    stable_dt_reason = "contact stiffness limit 2 / sqrt(2 c M |grad colour|^2 / rho0)"

    @classmethod
    def setup(cls, scenario, state):
        c = cls.options(scenario)
        if not (c["enabled"] and state.n_spheroids > 1):
            return None
        solid = np.zeros(state.n, np.bool_)
        solid[state.particles_of_model("solid")] = True
        if not solid.any():
            return None

        def p_modulus(mat):
            lam, mu = lame(mat["youngs_modulus"], mat["poisson_ratio"])
            return lam + 2.0 * mu + (mat["volume_constant"] if mat["model"] == "solid" else 0.0)

        k = np.where(solid, c["stiffness"] * state.per_particle(scenario, p_modulus), 0.0)
        return cls(k, c["stiffness"], c["threshold"], state)

    def __init__(self, modulus_k, stiffness, threshold, state):
        self.modulus_k = np.ascontiguousarray(modulus_k, np.float64)
        self.stiffness, self.threshold = float(stiffness), float(threshold)
        self.cutoff = float(state.h.max())  # the kernel support: the pair list must hold every kernel neighbour
        self.colour = np.zeros(state.n)
        self.energy = 0.0

    def add_forces(self, state, force):
        pairs = state.pairs
        self.colour = other_colour(state.x, state.vol, state.h, state.spheroid, pairs.start, pairs.index)
        self.energy = contact_forces(state.x, state.vol, state.h, state.spheroid, pairs.start, pairs.index,
                                     self.modulus_k, self.threshold, self.colour, force)

    def stable_dt(self, state):
        """2 / omega, omega^2 = 2 K_max |grad c|^2 / rho0_min with |grad c| <= COLOUR_GRADIENT_BOUND / h_min."""
        grad = COLOUR_GRADIENT_BOUND / float(state.h.min())
        omega2 = 2.0 * float(self.modulus_k.max()) * grad * grad / float(state.rho0.min())
        return 2.0 / math.sqrt(omega2) if omega2 > 0 else math.inf

    def metrics(self, state):
        return {"contact_energy": self.energy}

    def describe(self):
        return f"contact: stiffness {self.stiffness:.5g} x P-wave modulus, threshold {self.threshold:.5g}"


__all__ = ["other_colour", "contact_forces", "ContactTerm", "CONTACT_KEYS", "MAX_CONTACTS"]
