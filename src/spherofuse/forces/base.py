"""The interface of a physical term: its scenario keys, its set-up, and the stage hooks of one step.

A term is one physical effect (the MLS solid, the fluid, the pull, Lennard-Jones, collisions, adhesion links, the
hydrogel, or a user's own force loaded with ``--plugin``).  It is a subclass of :class:`Term` that declares

- ``name``: unique, lower-case (``"links"``);
- ``table``: the scenario table holding its keys (``"interactions.links"``, or a top-level name such as
  ``"medium"``), or ``None`` for a term switched on by the materials (the solid and fluid models);
- ``keys``: the table's keys as :class:`spherofuse.schema.Key` (validation, defaults and the reference page);
- ``order``: its place in every stage (built-ins use 10-90 in steps of 10, a plug-in defaults to 60: after the
  interactions, before the hydrogel, whose yield resistance needs the total force);

and implements :meth:`Term.setup`, which returns an instance when the term is active in a scenario (``None``
when it is not), plus whichever stage hooks it needs.  One step (algorithm 1) calls, over the active terms in
``order``::

    prepare(state)                      # neighbourhoods, links: bookkeeping before the forces
    add_forces(state, force)            # add this term's force on every particle to force (N, 3)
    commit(state)                       # accept per-step state computed with the forces (fluid: trial F_e)
    v <- (1 - damping) (v + dt F / m)   # spherofuse.integrate
    correct_velocities(state, dt)       # act on v directly (hydrogel drag, elastic collisions)
    x <- x + dt v

the engine's time step is the minimum of ``stable_dt(state)`` over the active terms (``solver.dt = "auto"``),
and per output frame ``check(state, frame)`` (raise :class:`~spherofuse.errors.SimulationUnstable`),
``metrics(state)`` (columns of ``metrics.csv``) and ``fields(state)`` (per-particle fields stored in the
trajectory).  A term needing the cross-spheroid pair list sets ``cutoff`` (the engine keeps one Verlet list,
``state.pairs``, with the largest cutoff of the active terms).  The heavy loops stay Numba kernels over flat
float64 arrays in the term's module; a hook only calls them (the boundary another backend can replace).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    import numpy as np

    from ..scenario import Scenario
    from ..state import State


class Term:
    """Base class of a physical term (see the module docstring); the hooks do nothing by default."""

    #: unique name (lower case, digits and underscores)
    name: ClassVar[str] = ""
    #: scenario table of the keys ("interactions.NAME" or a top-level name), None: no table
    table: ClassVar[str | None] = None
    #: heading of the table on the reference page (default: "[table]")
    title: ClassVar[str] = ""
    #: the table's keys (spherofuse.schema.Key)
    keys: ClassVar[dict[str, Any]] = {}
    #: place in every stage; ties keep the registration order
    order: ClassVar[int] = 60
    #: metrics.csv columns this term reports, with the value written while it is inactive
    metric_defaults: ClassVar[dict[str, float]] = {}
    #: names of the per-particle fields :meth:`fields` returns (selectable in solver.fields)
    field_names: ClassVar[tuple[str, ...]] = ()
    #: the plug-in file that defined the term (set by the registry), None for the built-in terms
    source: ClassVar[str | None] = None

    #: reach of the cross-spheroid pair list this term reads from ``state.pairs`` (0: none)
    cutoff: float = 0.0
    #: what bounds the step in :meth:`stable_dt` (named when a given solver.dt is refused)
    stable_dt_reason: ClassVar[str] = "stability limit"

    @classmethod
    def options(cls, scenario: Scenario) -> dict | None:
        """The resolved table of this term in ``scenario`` (None when the term has no table or it is absent)."""
        if cls.table is None:
            return None
        node: Any = scenario.data
        for part in cls.table.split("."):
            if not isinstance(node, dict) or part not in node:
                return None
            node = node[part]
        return node

    @classmethod
    def setup(cls, scenario: Scenario, state: State) -> Term | None:
        """An instance set up for ``scenario`` and the initial ``state``, or None when the term is inactive."""
        raise NotImplementedError(f"term {cls.name!r} does not implement setup()")

    def prepare(self, state: State) -> None:
        """Bookkeeping before the forces of a step (e.g. update neighbourhoods or links)."""

    def add_forces(self, state: State, force: np.ndarray) -> None:
        """Add this term's force on every particle (at ``state.x``, ``state.v``) to ``force`` (N, 3)."""

    def commit(self, state: State) -> None:
        """Accept per-step state computed in :meth:`add_forces` (called once the step is taken)."""

    def correct_velocities(self, state: State, dt: float) -> None:
        """Change ``state.v`` in place after the velocity update (drag, collisions)."""

    def stable_dt(self, state: State) -> float:
        """The largest stable time step this term allows at ``state`` (math.inf: no limit).

        The engine takes the minimum over the active terms (times ``DT_SAFETY`` for ``solver.dt = "auto"``),
        re-evaluated at every call of ``Simulation.step``, and refuses a given ``solver.dt`` above it.
        """
        return math.inf

    def stable_dt_cause(self, state: State) -> str:
        """Which limit bounds :meth:`stable_dt` at ``state``, in words (named when a given solver.dt is refused);
        the class's :attr:`stable_dt_reason` unless a term with several limits names the tightest."""
        return type(self).stable_dt_reason

    def check(self, state: State, frame: int) -> None:
        """Raise :class:`~spherofuse.errors.SimulationUnstable` naming ``frame`` if this term went unstable."""

    def metrics(self, state: State) -> dict[str, float]:
        """Values of the columns named in ``metric_defaults`` at the current state."""
        return {}

    def fields(self, state: State) -> dict[str, np.ndarray]:
        """Per-particle fields named in ``field_names`` at the current state, (N,) arrays."""
        return {}

    def describe(self) -> str:
        """One line for run.log: the term's name and its resolved parameters."""
        return self.name


#: the stage hooks a term may implement (a registered term must implement at least one of them)
HOOKS = ("prepare", "add_forces", "commit", "correct_velocities", "check", "metrics", "fields")

__all__ = ["Term", "HOOKS"]


def step_cause(state: State) -> str:
    """What an unstable-run message says of the time step: whether ``state.dt`` broke the stable step of the
    active terms (then a smaller step is the cure), or kept within it (then the step is not the cause: forces
    too strong for the material's stiffness are)."""
    dt, limit = state.dt, state.dt_limit
    given = "" if not state.dt_auto else " (auto)"
    if dt > limit:
        return (f"dt = {dt:g} is above the stable step {limit:.3g} of the active terms: use a smaller solver.dt or "
                '"auto"')
    return (f"dt = {dt:g}{given} is within the stable step {limit:.3g} of every active term, so the step is not the "
            "cause: the attraction (pull, Lennard-Jones, links) is too strong for the material's stiffness (lower "
            "it, or raise youngs_modulus / volume_constant)")
