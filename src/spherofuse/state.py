"""The state a simulation steps: particles, their spheroids and materials, per-particle fields, the clock.

:func:`initial_state` samples every spheroid of a scenario (a lattice, optionally jittered by the seed) and fills
in masses, support radii, rest volumes and the spheroid table; the physical terms
(:mod:`spherofuse.forces.base`) read and change the arrays of a :class:`State` in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .geometry import sample_sphere, support_and_spacing

if TYPE_CHECKING:
    from .scenario import Scenario


@dataclass(eq=False)
class State:
    """Particles and clock of a simulation (all arrays float64 or int64, C-contiguous, changed in place).

    Attributes
    ----------
    x, v : (N, 3) positions and velocities
    x0 : (N, 3) rest positions; m : (N,) masses; h : (N,) support radii; vol : (N,) rest volumes m / rho0
    rho0 : (N,) rest densities of the particles' materials
    spheroid : (N,) spheroid index; material : (N,) index into ``material_names``
    group_first, group_last : (S,) each spheroid's contiguous particle range
    spheroid_table : per spheroid: centre, radius, material, model, first, last (what the trajectory stores)
    spacing : median rest nearest-neighbour distance (the "auto" length of the interactions)
    fields : per-particle fields (N,): ``volume_ratio`` (det F), ``stress_norm``, ``plastic_strain``
    pairs : the cross-spheroid Verlet list shared by the terms with a cutoff (None when none needs it)
    dt : time step; time : simulated time; steps_done : steps taken
    damped : (S,) bool, whether the medium's velocity damping acts on each spheroid (a term whose dissipation is
        its own, the tissue's viscosity, switches it off for its spheroids)
    frame_time : simulated time between output frames when a term sets it (the tissue model: its duration over
        ``solver.frames``), else None (``solver.steps_per_frame`` x dt)
    """

    x: np.ndarray
    v: np.ndarray
    x0: np.ndarray
    m: np.ndarray
    h: np.ndarray
    vol: np.ndarray
    rho0: np.ndarray
    spheroid: np.ndarray
    material: np.ndarray
    material_names: list[str]
    group_first: np.ndarray
    group_last: np.ndarray
    spheroid_table: dict[str, list]
    spacing: float
    dt: float
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    pairs: Any = None
    #: (N, 3) total force of the current step (set by the Simulation; read by the synchronous collisions)
    force: Any = None
    time: float = 0.0
    steps_done: int = 0
    frame_time: float | None = None
    damped: Any = None
    #: the smallest stable step of the active terms when dt was last set, and whether dt is "auto" (the unstable-run
    #: messages say whether the step can be the cause: :func:`spherofuse.forces.base.step_cause`)
    dt_limit: float = math.inf
    dt_auto: bool = False

    def __post_init__(self):
        if self.damped is None:
            self.damped = np.ones(len(self.group_first), dtype=bool)

    @property
    def n(self) -> int:
        """Number of particles."""
        return len(self.x0)

    @property
    def n_spheroids(self) -> int:
        return len(self.group_first)

    def particles_of_model(self, model: str) -> np.ndarray:
        """Indices of the particles whose material uses continuum ``model`` ("solid" or "fluid")."""
        models = np.asarray(self.spheroid_table["model"])
        return np.flatnonzero(models[self.spheroid] == model)

    def per_particle(self, scenario: Scenario, value) -> np.ndarray:
        """(N,) float64 array of ``value(material_table)`` for each particle's material."""
        out = np.empty(self.n)
        for s_index, s in enumerate(scenario.spheroids):
            out[self.spheroid == s_index] = value(scenario.materials[s["material"]])
        return out


#: the time step while the terms are set up under solver.dt = "auto" (the paper's; replaced before any step)
DT_PLACEHOLDER = 0.01


def initial_state(scenario: Scenario) -> State:
    """The rest state of ``scenario``: every spheroid sampled, at rest, before any step."""
    sc = scenario
    rng = np.random.default_rng(sc.seed)
    jitter = sc["sampling"]["jitter"]
    pos, group, mass, h, nearest = [], [], [], [], []
    table = {"centre": [], "radius": [], "material": [], "model": [], "first": [], "last": []}
    first = 0
    for s_index, s in enumerate(sc.spheroids):
        mat = sc.materials[s["material"]]
        pts, _ = sample_sphere(s["radius"], s["particles"], jitter, rng)
        pts = pts + np.asarray(s["centre"])
        pos.append(pts)
        group.append(np.full(len(pts), s_index))
        volume = 4.0 / 3.0 * math.pi * s["radius"] ** 3
        mass.append(np.full(len(pts), mat["rest_density"] * volume / len(pts)))
        support, near = support_and_spacing(pts)  # one nearest-neighbour search for both
        h.append(sc["sampling"]["support_scale"] * support)
        nearest.append(near)
        table["centre"].append(s["centre"])
        table["radius"].append(s["radius"])
        table["material"].append(s["material"])
        table["model"].append(mat["model"])
        table["first"].append(first)
        table["last"].append(first + len(pts))
        first += len(pts)
    x0 = np.ascontiguousarray(np.vstack(pos))
    spheroid = np.concatenate(group).astype(np.int64)
    m = np.concatenate(mass)
    names = list(sc.materials)
    material = np.asarray([names.index(name) for name in table["material"]], np.int64)[spheroid]
    rho0 = np.empty(len(x0))
    for s_index, s in enumerate(sc.spheroids):
        rho0[spheroid == s_index] = sc.materials[s["material"]]["rest_density"]
    spacing = float(np.median(np.concatenate(nearest)))
    n = len(x0)
    return State(x=x0.copy(), v=np.zeros_like(x0), x0=x0, m=m, h=np.concatenate(h), vol=m / rho0, rho0=rho0,
                 spheroid=spheroid, material=material, material_names=names,
                 group_first=np.asarray(table["first"], np.int64), group_last=np.asarray(table["last"], np.int64),
                 spheroid_table=table, spacing=spacing,
                 # "auto": set by the Simulation from its terms' stable steps once they are set up
                 dt=DT_PLACEHOLDER if sc.solver["dt"] == "auto" else sc.solver["dt"],
                 fields={"volume_ratio": np.ones(n), "stress_norm": np.zeros(n), "plastic_strain": np.zeros(n)})


__all__ = ["State", "initial_state"]
