"""Hydrogel medium: the external resistance of the gel around the spheroids (paper §3.2, §4.1-4.3, §5).

The paper attributes non-fusion in stiff gels to the hydrogel's resistance ("the gravitational force between
them is weaker than the viscosity force of the hydrogel") and models it as a total external force on the
spheroid particles.  Here the gel is a Bingham medium acting on each spheroid s (radius R_s, mass M_s, centre
of mass velocity V_s, net force F_s of all other forces on its particles):

- viscous drag, Stokes: the drag -6 pi eta R_s V_s on the spheroid's centre-of-mass velocity V_s, shared by its
  particles in proportion to their mass (every particle's velocity changes by the same amount, so the drag does
  not damp the spheroid's deformation or rotation); applied implicitly (V <- V / (1 + c_s dt),
  c_s = 6 pi eta R_s / M_s), stable for any viscosity eta;
- a yield threshold Y_s = tau_y pi R_s^2 (yield stress times the projected area): the gel supplies a
  resisting force R_s up to Y_s.  The force that would stop the spheroid this step is R* = -(M_s V_s / dt + F_s);
  if |R*| <= Y_s the gel applies it (the spheroid's centre does not move: "stick"), otherwise Y_s R*/|R*|
  ("slip").  A spheroid at rest whose net force is below Y_s therefore does not move at all.  The resisting
  force is shared by the spheroid's particles in proportion to their mass (it does not deform the spheroid).

Presets (:data:`PRESETS`) name the paper's four hydrogels (§4.2: alginate/gelatin with 0, 1, 2, 3 % silk;
"adding more silk will make a stiffer hydrogel and make spheroid movement harder").  The paper gives no
rheology for them, so the values are in simulation units, calibrated against the default doublet's
attraction (net pull + Lennard-Jones force on a spheroid 0.17-0.22 force units, projected area pi): over the
default 500 frames the centre distance falls from 2.1 to 0.63 without gel, 0.66 / 0.69 / 0.90 / 1.23 in
hydrogels 1-4; each preset is stiffer than the last in both viscosity and yield stress.  Override
with ``medium.viscosity`` / ``medium.yield_stress``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..schema import Key
from .base import Term
from .hydrogel_presets import ALIASES, PRESET_NAMES, PRESETS, resolve_medium


@njit(cache=True)
def yield_resistance(force, v, m, group, n_groups, yield_force, dt):
    """Add the gel's resisting force (stick below the yield force, capped slip above); returns stuck count."""
    n = force.shape[0]
    fs = np.zeros((n_groups, 3))
    ps = np.zeros((n_groups, 3))
    ms = np.zeros(n_groups)
    for i in range(n):
        g = group[i]
        ms[g] += m[i]
        for c in range(3):
            fs[g, c] += force[i, c]
            ps[g, c] += m[i] * v[i, c]
    acc = np.zeros((n_groups, 3))
    stuck = 0
    for g in range(n_groups):
        if ms[g] == 0.0 or yield_force[g] <= 0.0:
            continue
        r0 = -(ps[g, 0] / dt + fs[g, 0])
        r1 = -(ps[g, 1] / dt + fs[g, 1])
        r2 = -(ps[g, 2] / dt + fs[g, 2])
        rn = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        s = 1.0
        if rn > yield_force[g]:
            s = yield_force[g] / rn
        else:
            stuck += 1
        acc[g, 0] = s * r0 / ms[g]
        acc[g, 1] = s * r1 / ms[g]
        acc[g, 2] = s * r2 / ms[g]
    for i in range(n):
        g = group[i]
        for c in range(3):
            force[i, c] += m[i] * acc[g, c]
    return stuck


@njit(cache=True)
def implicit_drag(v, m, group, n_groups, rate, dt):
    """Implicit Stokes drag on each group's centre-of-mass velocity V_g: V_g <- V_g / (1 + c_g dt).

    Every particle of group g gets the same velocity change V_g (1 / (1 + c_g dt) - 1), so relative motion
    (deformation, rotation) is untouched; ``rate`` is per particle (c of its group).
    """
    n = v.shape[0]
    p = np.zeros((n_groups, 3))
    ms = np.zeros(n_groups)
    rg = np.zeros(n_groups)
    for i in range(n):
        g = group[i]
        ms[g] += m[i]
        rg[g] = rate[i]
        for c in range(3):
            p[g, c] += m[i] * v[i, c]
    for g in range(n_groups):
        if ms[g] > 0.0 and rg[g] > 0.0:
            s = 1.0 / (1.0 + rg[g] * dt) - 1.0
            for c in range(3):
                p[g, c] *= s / ms[g]
        else:
            for c in range(3):
                p[g, c] = 0.0
    for i in range(n):
        g = group[i]
        for c in range(3):
            v[i, c] += p[g, c]


class Hydrogel:
    """Per-spheroid drag rates and yield forces of a medium (see the module docstring)."""

    def __init__(self, medium: dict, group: np.ndarray, m: np.ndarray, radii, n_groups: int):
        self.name, self.viscosity, self.yield_stress = resolve_medium(medium)
        radii = np.asarray(radii, np.float64)
        mass = np.bincount(group, weights=m, minlength=n_groups)
        rate_s = 6.0 * math.pi * self.viscosity * radii / np.maximum(mass, 1e-300)
        self.rate = np.ascontiguousarray(rate_s[group])
        self.yield_force = np.ascontiguousarray(self.yield_stress * math.pi * radii**2)
        self.group = np.ascontiguousarray(group, np.int64)
        self.m = np.ascontiguousarray(m, np.float64)
        self.n_groups = int(n_groups)
        self.active = self.viscosity > 0 or self.yield_stress > 0
        self.stuck = 0

    def add_resistance(self, force, v, m, dt):
        if self.yield_stress > 0:
            self.stuck = yield_resistance(force, v, m, self.group, self.n_groups, self.yield_force, dt)

    def drag(self, v, dt):
        if self.viscosity > 0:
            implicit_drag(v, self.m, self.group, self.n_groups, self.rate, dt)


MEDIUM_KEYS = {
    "damping": Key("float", 0.01, "1", "Velocity damping: fraction of the velocity removed per 0.01 time units "
                   "(the paper's step, §2.3: 0.01 per step; rate -ln(1-d)/0.01 at any dt).", lo=0.0, hi=1.0,
                   hi_open=True),
    "damping_mode": Key("str", "relative", "", "What the damping acts on: 'relative' = each particle's velocity "
                        "relative to its spheroid's rigid motion (translation and rotation are left alone); "
                        "'absolute' = the velocity itself (the paper's).", choices=("relative", "absolute")),
    "hydrogel": Key("str", "none", "", "Hydrogel around the spheroids (paper §4.2): a named preset giving the "
                    "viscosity and yield stress below; hydrogel1-4 are aliases of the paper's numbering "
                    "(alginate/gelatin + 0/1/2/3 % silk, stiffer with more silk). See docs/physics.md.",
                    choices=PRESET_NAMES),
    "viscosity": Key("float_or_auto", "auto", "stress time", "Hydrogel viscosity eta: Stokes drag "
                     "-6 pi eta R V on each spheroid, shared by its particles; auto = the preset's value.",
                     lo=0.0),
    "yield_stress": Key("float_or_auto", "auto", "stress", "Hydrogel yield stress tau_y: a spheroid whose net "
                        "force is below tau_y pi R^2 does not move; auto = the preset's value.", lo=0.0),
}


class HydrogelTerm(Term):
    """The hydrogel medium around the spheroids (Bingham: Stokes drag and a yield threshold; see
    spherofuse.forces.hydrogel). The table also holds the velocity damping the integrator applies to every
    particle."""

    name = "hydrogel"
    table = "medium"
    title = "[medium]"
    keys = MEDIUM_KEYS
    order = 80  # after every force: the yield resistance balances their sum

    @classmethod
    def setup(cls, scenario, state):
        gel = cls.model(scenario, state)
        return cls(gel) if gel.active else None

    @staticmethod
    def model(scenario, state) -> Hydrogel:
        """The medium's per-spheroid drag rates and yield forces (also for an inactive medium)."""
        return Hydrogel(scenario.medium, state.spheroid, state.m, state.spheroid_table["radius"], state.n_spheroids)

    def __init__(self, gel):
        self.gel = gel

    def add_forces(self, state, force):
        self.gel.add_resistance(force, state.v, state.m, state.dt)

    def correct_velocities(self, state, dt):
        self.gel.drag(state.v, dt)

    def describe(self):
        g = self.gel
        return f"hydrogel {g.name}: viscosity {g.viscosity:.5g}, yield stress {g.yield_stress:.5g}"


__all__ = ["PRESETS", "ALIASES", "PRESET_NAMES", "resolve_medium", "yield_resistance", "implicit_drag", "Hydrogel",
           "HydrogelTerm", "MEDIUM_KEYS"]
