"""Pull of each particle toward the centre of mass of the other spheroids (paper §1 assumption vi).

The paper's pull (and the authors' code) is distance independent, switches off at a fixed distance and acts on
one side only; here it is a softened inverse-square attraction between particle i (mass m_i) of spheroid A and
the total mass M_B of spheroid B placed at B's centre of mass c_B:

    f_i = G w_AB m_i M_B (c_B - x_i) / (|c_B - x_i|^2 + s^2)^(3/2),

and the reaction -sum_{i in A} f_i acts on B, shared among B's particles in proportion to their mass, so the
total momentum is conserved exactly and the pull is smooth everywhere (s is the softening length).  The weight
w_AB is 1, or, with a finite range R, 1 below 0.8 R, a smoothstep down to 0 at R in the distance |c_A - c_B|
and 0 beyond, so that in large constructs only neighbouring spheroids attract (cost: particles x neighbours).

The pull's energy keeps falling as the centres approach, down to d = 0, but two spheroids that do not pass
into each other cannot bring their centres closer than the merged distance d_m: the distance between the
centroids of the two parts, of volumes V_A and V_B, into which a plane cuts one ball of volume V_A + V_B (two
equal spheroids of radius R: d_m = (3/4) 2^(1/3) R = 0.945 R).  Closer centres are reached only by the two
particle sets mixing, so a pull that still acts there drives the mixing (the paper's 46-run study,
docs/studies.md).  With ``stop_at_merged`` (the default) w_AB is also multiplied by a smoothstep in the
distance that is 0 at d_m and 1 from (1 + MERGE_BAND) d_m on: the pull fades out as the two spheroids become
halves of one ball.  Like the range weight it multiplies the force, so within the band (and only there) the
pull is not the gradient of the energy it reports; momentum and angular momentum stay conserved (the weight
depends only on the pair).

Particles of a spheroid are contiguous (``first[s]:last[s]``); the loops run in parallel over pieces of the
spheroids (:func:`spherofuse.integrate.group_chunks`), and the pull and its reaction come from one pass.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..integrate import group_chunks, group_first_moments
from ..jit import parallel_kernel
from ..schema import Key
from .base import Term

#: width of the band above the merged distance d_m over which the pull fades out, in units of d_m
MERGE_BAND = 0.25


def _cap_centroid(h, r):
    """Distance from the ball's centre to the centroid of a cap of height h of a ball of radius r."""
    return 3.0 * (2.0 * r - h) ** 2 / (4.0 * (3.0 * r - h))


def merged_distance(volume_a, volume_b):
    """Centre distance d_m of two spheroids of volumes V_A, V_B that are the two parts of one ball.

    The ball has the volume V_A + V_B (radius r); the plane that cuts it leaves a cap of height h_A and volume
    pi h_A^2 (3 r - h_A) / 3 = V_A (found by bisection: the cap volume grows with h_A), and d_m is the sum of
    the two parts' centroid distances from the ball's centre, 3 (2 r - h)^2 / (4 (3 r - h)) for h = h_A and
    h = 2 r - h_A.  Equal volumes: h_A = r and d_m = 3 r / 4.  Vectorised over arrays of volumes.
    """
    va, vb = np.broadcast_arrays(np.asarray(volume_a, np.float64), np.asarray(volume_b, np.float64))
    r = np.cbrt(3.0 * (va + vb) / (4.0 * math.pi))
    lo, hi = np.zeros_like(r), 2.0 * r
    for _ in range(60):  # 2^-60 of the diameter
        mid = 0.5 * (lo + hi)
        small = math.pi * mid * mid * (3.0 * r - mid) / 3.0 < va
        lo, hi = np.where(small, mid, lo), np.where(small, hi, mid)
    h = 0.5 * (lo + hi)
    return _cap_centroid(h, r) + _cap_centroid(2.0 * r - h, r)


@njit(cache=True)
def pull_partners(c, pull_range, merged):
    """CSR list of the spheroids that pull each spheroid, with the smooth weight w_AB (symmetric).

    ``pull_range`` > 0: the range weight (module docstring); ``merged[a, b]`` > 0: the merged distance d_m of
    the pair, below (1 + MERGE_BAND) d_m of which the pull fades out (0: no fading).
    """
    n = c.shape[0]
    counts = np.zeros(n + 1, np.int64)
    weights = np.zeros((n, n))
    for a in range(n):
        for b in range(n):
            if a == b:
                continue
            w = 1.0
            d = math.sqrt((c[a, 0] - c[b, 0]) ** 2 + (c[a, 1] - c[b, 1]) ** 2 + (c[a, 2] - c[b, 2]) ** 2)
            if pull_range > 0.0:
                t = (d - 0.8 * pull_range) / (0.2 * pull_range)
                if t >= 1.0:
                    w = 0.0
                elif t > 0.0:
                    w = 1.0 - t * t * (3.0 - 2.0 * t)
            if merged[a, b] > 0.0:
                t = (d - merged[a, b]) / (MERGE_BAND * merged[a, b])
                if t <= 0.0:
                    w = 0.0
                elif t < 1.0:
                    w *= t * t * (3.0 - 2.0 * t)
            if w > 0.0:
                weights[a, b] = w
                counts[a + 1] += 1
    start = np.cumsum(counts)
    index = np.empty(start[-1], np.int64)
    weight = np.empty(start[-1])
    for a in range(n):
        k = start[a]
        for b in range(n):
            if weights[a, b] > 0.0:
                index[k] = b
                weight[k] = weights[a, b]
                k += 1
    return start, index, weight


@parallel_kernel
def _pull_on_chunks(x, m, item_group, lo, hi, c, mass, pstart, pindex, pweight, strength, s2, force):
    """The pull on every particle (adds to ``force``) over the work items of
    :func:`spherofuse.integrate.group_chunks`; returns each item's reaction on its spheroid's partners,
    (items, largest row, 3) by the partner's slot in the row, and each item's energy (items,)."""
    n_items = item_group.shape[0]
    width = 0
    for a in range(pstart.shape[0] - 1):
        width = max(width, pstart[a + 1] - pstart[a])
    reaction = np.zeros((n_items, max(width, 1), 3))
    energy = np.zeros(n_items)
    for k in prange(n_items):
        a = item_group[k]
        e = 0.0
        for i in range(lo[k], hi[k]):
            x0, x1, x2 = x[i, 0], x[i, 1], x[i, 2]
            mi = m[i]
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            for q in range(pstart[a], pstart[a + 1]):
                b = pindex[q]
                d0 = c[b, 0] - x0
                d1 = c[b, 1] - x1
                d2 = c[b, 2] - x2
                r2 = d0 * d0 + d1 * d1 + d2 * d2 + s2
                g = strength * pweight[q] * mi * mass[b] / (r2 * math.sqrt(r2))
                f0 += g * d0
                f1 += g * d1
                f2 += g * d2
                slot = q - pstart[a]
                reaction[k, slot, 0] -= g * d0
                reaction[k, slot, 1] -= g * d1
                reaction[k, slot, 2] -= g * d2
                e -= g * r2  # -G w m_i M_b / sqrt(r2)
            force[i, 0] += f0
            force[i, 1] += f1
            force[i, 2] += f2
        energy[k] = e
    return reaction, energy


@njit(cache=True)
def _sum_reactions(item_group, pstart, pindex, reaction, n_groups):
    """Total reaction (G, 3) on each spheroid b: the items' reactions summed in item order (any thread count gives
    the same sums)."""
    total = np.zeros((n_groups, 3))
    for k in range(item_group.shape[0]):
        a = item_group[k]
        for q in range(pstart[a], pstart[a + 1]):
            b = pindex[q]
            for j in range(3):
                total[b, j] += reaction[k, q - pstart[a], j]
    return total


@parallel_kernel
def _share_reactions(m, item_group, lo, hi, mass, total, force):
    for k in prange(item_group.shape[0]):
        g = item_group[k]
        for i in range(lo[k], hi[k]):
            share = m[i] / mass[g]
            force[i, 0] += share * total[g, 0]
            force[i, 1] += share * total[g, 1]
            force[i, 2] += share * total[g, 2]


def pull_forces(x, m, group, n_groups, strength, softening, force, first=None, last=None, pull_range=0.0,
                merged=None, chunks=None):
    """Add the softened centre-of-mass pull and its reaction (see module docstring); returns the energy.

    ``first``/``last`` give each group's contiguous particle range (computed from ``group`` if omitted; the
    particles of a group must then be contiguous).  ``pull_range`` 0 means every pair of spheroids attracts.
    ``merged``: (S, S) merged distances d_m (:func:`merged_distance`) below 1 + MERGE_BAND times which the pull
    of a pair fades out; None: no fading.  ``chunks``: the work items of
    :func:`spherofuse.integrate.group_chunks` for ``first``/``last`` (computed if omitted).
    """
    if strength == 0.0 or n_groups < 2:
        return 0.0
    if first is None:
        first = np.searchsorted(group, np.arange(n_groups), side="left")
        last = np.searchsorted(group, np.arange(n_groups), side="right")
    if chunks is None:
        chunks = group_chunks(np.asarray(first, np.int64), np.asarray(last, np.int64))
    item_group, lo, hi = chunks
    mass, c = group_first_moments(x, m, item_group, lo, hi, n_groups)
    if merged is None:
        merged = np.zeros((n_groups, n_groups))
    pstart, pindex, pweight = pull_partners(c, float(pull_range), np.ascontiguousarray(merged, np.float64))
    s2 = float(softening) ** 2
    reaction, energy = _pull_on_chunks(x, m, item_group, lo, hi, c, mass, pstart, pindex, pweight, float(strength),
                                       s2, force)
    total = _sum_reactions(item_group, pstart, pindex, reaction, n_groups)
    _share_reactions(m, item_group, lo, hi, mass, total, force)
    return float(energy.sum())


PULL_KEYS = {
    "enabled": Key("bool", True, "", "Pull every particle toward the centre of mass of each other spheroid "
                   "(paper assumption vi), with the reaction on that spheroid, so momentum is conserved."),
    "strength": Key("float", 0.03, "length^3/(mass time^2)", "Coupling G of the softened pull "
                    "f_i = G m_i M_B (c_B - x_i) / (|c_B - x_i|^2 + s^2)^(3/2).", lo=0.0),
    "softening": Key("float", 1.0, "length", "Softening length s (keeps the pull finite as centres meet).",
                     lo=0.0, lo_open=True),
    "range": Key("float", 0.0, "length", "Largest centre-of-mass distance at which two spheroids attract (smoothly "
                 "switched off between 0.8 and 1 times it); 0 = every pair attracts.", lo=0.0),
    "stop_at_merged": Key("bool", True, "", "Fade the pull of two spheroids out (smoothstep) as their centre "
                          "distance falls from 1.25 d_m to d_m, the distance of the two parts of one ball of their "
                          "joint volume (0.945 R for two equal spheroids of radius R): closer centres are reached "
                          "only by the particle sets mixing, which the pull would otherwise drive "
                          "(docs/studies.md, the 46-run study); false: the pull acts down to coinciding centres."),
}


class PullTerm(Term):
    """The softened pull of every particle toward the other spheroids' centres of mass, with its reaction on
    them (momentum conserved; see spherofuse.forces.pull)."""

    name = "pull"
    table = "interactions.pull"
    keys = PULL_KEYS
    order = 30

    @classmethod
    def setup(cls, scenario, state):
        p = cls.options(scenario)
        if not (p["enabled"] and p["strength"] > 0 and state.n_spheroids > 1):
            return None
        return cls(p, state)

    def __init__(self, p, state):
        self.strength, self.softening, self.range = p["strength"], p["softening"], p["range"]
        self.stop_at_merged = bool(p["stop_at_merged"])
        self._chunks = None
        self.merged = None
        if self.stop_at_merged:
            # rest volumes: the particles' sum_i m_i / rho0_i per spheroid (the sampled balls' volumes)
            volume = np.bincount(state.spheroid, state.vol, state.n_spheroids)
            self.merged = merged_distance(volume[:, None], volume[None, :])
            np.fill_diagonal(self.merged, 0.0)

    def add_forces(self, state, force):
        if self._chunks is None:  # the spheroids' particle ranges are fixed: their work items once
            self._chunks = group_chunks(np.asarray(state.group_first, np.int64),
                                        np.asarray(state.group_last, np.int64))
        pull_forces(state.x, state.m, state.spheroid, state.n_spheroids, self.strength, self.softening, force,
                    state.group_first, state.group_last, self.range, self.merged, self._chunks)

    def describe(self):
        stop = ", fading out at the merged distance" if self.stop_at_merged else ""
        return f"pull: strength {self.strength:.5g}, softening {self.softening:.5g}, range {self.range:.5g}{stop}"
