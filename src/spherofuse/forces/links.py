"""Adhesion links between particles of different spheroids (the paper's integrin bonds, §1 and §2.3).

When particles i and j of different spheroids come closer than the contact distance d_c, a link forms with
rest length L0 = |x_i - x_j| at formation.  A link is a spring with plastic creep of its rest length:

    f_i = k_l (r - L0) (x_j - x_i) / r,     f_j = -f_i                  (r = |x_j - x_i|; momentum conserved)
    L0 <- L0 + a (r - L0),  a = 1 - exp(-dt / tau_creep)                 (tau_creep = 0: no creep)

and breaks when its tensile strain (r - L0) / max(L0, d_c / 2) exceeds the breaking strain (the floor keeps
the strain finite for links formed between overlapping particles).  A broken pair may re-form on a later
contact.  Links are kept as arrays sorted by the key i * N + j (i < j); each step the (sorted) contact pairs
of the Verlet list are merged into them, so the bookkeeping costs O(links + contacts), never more.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..schema import Key
from .base import Term
from .contact import MAX_CONTACTS


@njit(cache=True)
def contact_pairs(x, start, index, distance):
    """Pairs (i < j) of a full CSR list closer than ``distance``, in increasing key order."""
    n = x.shape[0]
    d2 = distance * distance
    out_i = np.empty(len(index) // 2 + 1, np.int64)
    out_j = np.empty(len(index) // 2 + 1, np.int64)
    out_r = np.empty(len(index) // 2 + 1)
    c = 0
    for i in range(n):
        for p in range(start[i], start[i + 1]):
            j = index[p]
            if j <= i:
                continue
            a0 = x[j, 0] - x[i, 0]
            a1 = x[j, 1] - x[i, 1]
            a2 = x[j, 2] - x[i, 2]
            r2 = a0 * a0 + a1 * a1 + a2 * a2
            if r2 < d2:
                if c == len(out_i):  # more close pairs than half the list (cannot happen for a full list)
                    break
                out_i[c] = i
                out_j[c] = j
                out_r[c] = math.sqrt(r2)
                c += 1
    return out_i[:c], out_j[:c], out_r[:c]


@njit(cache=True)
def _sorted_by_key(li, lj, n):
    for p in range(1, len(li)):
        if li[p - 1] * n + lj[p - 1] >= li[p] * n + lj[p]:
            return False
    return True


@njit(cache=True)
def update_links(x, li, lj, rest, ci, cj, cr, creep, break_strain, floor):
    """Creep and break the existing links, then merge in the new contacts (both inputs sorted by key).

    Returns the new ``(li, lj, rest, n_formed, n_broken)``.
    """
    n = x.shape[0]
    nl = len(li)
    nc = len(ci)
    oi = np.empty(nl + nc, np.int64)
    oj = np.empty(nl + nc, np.int64)
    orest = np.empty(nl + nc)
    a = 0
    b = 0
    c = 0
    formed = 0
    broken = 0
    while a < nl or b < nc:
        ka = li[a] * n + lj[a] if a < nl else -1
        kb = ci[b] * n + cj[b] if b < nc else -1
        if a < nl and (b >= nc or ka <= kb):
            i = li[a]
            j = lj[a]
            d0 = x[j, 0] - x[i, 0]
            d1 = x[j, 1] - x[i, 1]
            d2 = x[j, 2] - x[i, 2]
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            l0 = rest[a]
            if (r - l0) / max(l0, floor) > break_strain:
                broken += 1
            else:
                oi[c] = i
                oj[c] = j
                orest[c] = l0 + creep * (r - l0)
                c += 1
            if b < nc and ka == kb:
                b += 1  # an existing link is not formed again
            a += 1
        else:
            oi[c] = ci[b]
            oj[c] = cj[b]
            orest[c] = cr[b]
            c += 1
            formed += 1
            b += 1
    return oi[:c], oj[:c], orest[:c], formed, broken


@njit(cache=True)
def link_forces(x, li, lj, rest, stiffness, force):
    """Add the spring forces of the links; returns their elastic energy k/2 sum (r - L0)^2."""
    energy = 0.0
    for p in range(len(li)):
        i = li[p]
        j = lj[p]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if r == 0.0:
            continue
        s = r - rest[p]
        energy += 0.5 * stiffness * s * s
        c = stiffness * s / r
        force[i, 0] += c * d0
        force[i, 1] += c * d1
        force[i, 2] += c * d2
        force[j, 0] -= c * d0
        force[j, 1] -= c * d1
        force[j, 2] -= c * d2
    return energy


class Links:
    """The adhesion links of a simulation: sorted arrays ``i``, ``j`` (i < j) and ``rest`` (rest lengths).

    Parameters
    ----------
    n : number of particles
    distance : contact distance d_c at which links form
    stiffness : spring constant k_l (force / length)
    creep_time : time constant of the rest-length creep (0: none)
    breaking_strain : tensile strain beyond which a link breaks
    dt : time step
    """

    def __init__(self, n: int, distance: float, stiffness: float, creep_time: float, breaking_strain: float,
                 dt: float):
        self.n = int(n)
        self.distance = float(distance)
        self.stiffness = float(stiffness)
        self.creep_time = float(creep_time)
        self.creep = 0.0 if creep_time == 0 else -math.expm1(-dt / creep_time)
        self.breaking_strain = float(breaking_strain)
        self.floor = 0.5 * self.distance
        self.i = np.zeros(0, np.int64)
        self.j = np.zeros(0, np.int64)
        self.rest = np.zeros(0)
        self.formed = 0
        self.broken = 0

    def __len__(self) -> int:
        return len(self.i)

    def update(self, x, start, index):
        """One step of bookkeeping from the contact pairs of a full cross-spheroid CSR list."""
        ci, cj, cr = contact_pairs(x, start, index, self.distance)
        self.i, self.j, self.rest, formed, broken = update_links(x, self.i, self.j, self.rest, ci, cj, cr,
                                                                 self.creep, self.breaking_strain, self.floor)
        self.formed += formed
        self.broken += broken

    def add_forces(self, x, force) -> float:
        return link_forces(x, self.i, self.j, self.rest, self.stiffness, force)

    @property
    def pairs(self) -> np.ndarray:
        """(L, 2) particle indices of the links present."""
        return np.column_stack([self.i, self.j]) if len(self.i) else np.zeros((0, 2), np.int64)

    def is_sorted(self) -> bool:
        return bool(_sorted_by_key(self.i, self.j, self.n))


LINK_KEYS = {
    "enabled": Key("bool", False, "", "Adhesion links (integrin bonds, paper §1, §2.3): a spring forms between "
                   "particles of different spheroids that come within the contact distance."),
    "distance": Key("float_or_auto", "auto", "length", "Contact distance at which a link forms; auto = median "
                    "rest nearest-neighbour spacing.", lo=0.0, lo_open=True),
    "stiffness": Key("float", 0.3, "stress", "Stiffness of the adhesion per unit area: a link's spring constant "
                     "is stiffness x spacing (a link stands for the contact area spacing^2), so the stress at a "
                     "given strain is the same at every resolution (0.3: about 0.1 per link at 100 particles of "
                     "radius 1). A link's rest length is the distance at formation.", lo=0.0, lo_open=True),
    "creep_time": Key("float", 0.0, "time", "Time constant of the plastic creep of a link's rest length toward "
                      "its current length; 0 = no creep.", lo=0.0),
    "breaking_strain": Key("float", 0.5, "1", "A link breaks when (r - L0) / max(L0, distance/2) exceeds this.",
                           lo=0.0, lo_open=True),
}


class LinksTerm(Term):
    """Adhesion links: springs that form on contact between particles of different spheroids, creep and break
    (see spherofuse.forces.links)."""

    name = "links"
    table = "interactions.links"
    keys = LINK_KEYS
    order = 50
    stable_dt_reason = "link spring limit 2 / sqrt(12 k / m)"
    metric_defaults = {"n_links": 0}

    @classmethod
    def setup(cls, scenario, state):
        lk = cls.options(scenario)
        if not (lk["enabled"] and state.n_spheroids > 1):
            return None
        distance = state.spacing if lk["distance"] == "auto" else float(lk["distance"])
        links = Links(state.n, distance, lk["stiffness"] * state.spacing, lk["creep_time"], lk["breaking_strain"],
                      state.dt)
        return cls(links)

    def __init__(self, links):
        self.links = links
        self.cutoff = links.distance
        self._dt = None

    def stable_dt(self, state):
        """2 / omega with omega^2 = 2 MAX_CONTACTS k / m_min (the links of one particle in parallel)."""
        return 2.0 / math.sqrt(2.0 * MAX_CONTACTS * self.links.stiffness / float(state.m.min()))

    def prepare(self, state):
        if state.dt != self._dt:  # the creep fraction follows the step (solver.dt = "auto" may change it)
            self._dt = state.dt
            ct = self.links.creep_time
            self.links.creep = 0.0 if ct == 0 else -math.expm1(-state.dt / ct)
        state.pairs.update(state.x)
        self.links.update(state.x, state.pairs.start, state.pairs.index)

    def add_forces(self, state, force):
        self.links.add_forces(state.x, force)

    def metrics(self, state):
        return {"n_links": len(self.links)}

    def describe(self):
        lk = self.links
        return f"links: contact distance {lk.distance:.5g}, stiffness {lk.stiffness:.5g}"


__all__ = ["contact_pairs", "update_links", "link_forces", "Links", "LinksTerm"]
