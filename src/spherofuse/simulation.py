"""The simulation: a :class:`~spherofuse.state.State` and the active physical terms, stepped by algorithm 1.

Typical use from a notebook::

    from spherofuse import Scenario, Simulation, load_trajectory
    sim = Simulation(Scenario.from_toml("examples/doublet.toml"))
    sim.step(100)                     # advance 100 steps, inspect sim.x, sim.v, sim.metrics()
    Simulation(sim.scenario).run(out="runs/doublet")   # a run folder starts from the initial state
    traj = load_trajectory("runs/doublet")

The terms (:mod:`spherofuse.forces.base`, listed by :mod:`spherofuse.registry`) are set up from the scenario;
:meth:`Simulation.step` calls their hooks in their ``order``.  The per-step work goes through the Numba kernels
of :mod:`spherofuse.forces`, :mod:`spherofuse.neighbors` and :mod:`spherofuse.integrate` only, the module
boundary behind which another backend (e.g. a GPU one) can be placed.  The run folder is written by
:mod:`spherofuse.io.runfolder`.
"""

from __future__ import annotations

import contextlib
import itertools
import os
from pathlib import Path

import numba
import numpy as np

from . import registry
from .errors import InputError, SimulationUnstable, SpherofuseError
from .forces.base import Term
from .forces.density import sph_density
from .forces.pull import centres_of_mass
from .integrate import kinetic_energy, update_positions, update_velocities
from .io.runfolder import git_commit, run_simulation  # noqa: F401 (git_commit: kept importable from here)
from .neighbors import VerletList, neighbour_list
from .scenario import Scenario
from .state import initial_state

#: Below this many particles the kernels run on one thread: thread wake-up costs more than it saves.
PARALLEL_MIN_PARTICLES = 4000


class TermError(SpherofuseError):
    """A plug-in term failed in one of its hooks; the message names the term, its file and the hook."""


class Simulation:
    """State and stepping of one scenario.

    Attributes
    ----------
    scenario : the validated scenario
    state : the :class:`~spherofuse.state.State` (``sim.x``, ``sim.v``, ``sim.m``, ... are its arrays)
    terms : the active terms, in stage order
    """

    def __init__(self, scenario: Scenario):
        if not isinstance(scenario, Scenario):
            raise TypeError("Simulation expects a Scenario (use Scenario.from_toml or Scenario.from_dict)")
        self.scenario = sc = scenario
        self.state = st = initial_state(sc)
        wanted = sc.solver["threads"]
        if wanted == 0:
            self.threads = 1 if st.n < PARALLEL_MIN_PARTICLES else numba.config.NUMBA_NUM_THREADS
        else:
            self.threads = min(wanted, numba.config.NUMBA_NUM_THREADS)
        self.terms = []
        for cls in registry.stage_order():
            term = self._guard(cls, "setup", cls.setup, sc, st)
            if term is not None:
                self.terms.append(term)
        cutoff = max([t.cutoff for t in self.terms] + [0.0])
        if cutoff > 0:  # one cross-spheroid pair list for every term with a cutoff
            st.pairs = VerletList(cutoff, sc.solver["neighbor_skin"] * cutoff, st.spheroid, cross_only=True)

        def using(hook):  # the active terms that implement a hook, in stage order
            return [t for t in self.terms if getattr(type(t), hook) is not getattr(Term, hook)]

        self._prepare, self._forces, self._commit = using("prepare"), using("add_forces"), using("commit")
        self._correct, self._check = using("correct_velocities"), using("check")
        self.force = np.zeros_like(st.x)
        total_volume = float(np.sum(st.vol))
        e_max = max(m["youngs_modulus"] for m in sc.materials.values())
        ke = sc.solver["max_kinetic_energy"]
        self.max_kinetic_energy = e_max * total_volume if ke == "auto" else float(ke)

    @staticmethod
    def _guard(term, hook, call, *args):
        """Call a term's hook; a plug-in's failure (other than a spherofuse error) names the plug-in."""
        try:
            return call(*args)
        except SpherofuseError:
            raise
        except Exception as exc:
            source = getattr(term, "source", None)
            if source is None:
                raise
            raise TermError(f"term {term.name!r} (plugin {source}) failed in {hook}: "
                            f"{type(exc).__name__}: {exc}") from exc

    # ---- the state's arrays ----------------------------------------------------------------------------
    x = property(lambda self: self.state.x, lambda self, value: setattr(self.state, "x", value),
                 doc="(N, 3) positions (modified in place by step)")
    v = property(lambda self: self.state.v, lambda self, value: setattr(self.state, "v", value),
                 doc="(N, 3) velocities (modified in place by step)")
    x0 = property(lambda self: self.state.x0, doc="(N, 3) rest positions")
    m = property(lambda self: self.state.m, doc="(N,) masses")
    h = property(lambda self: self.state.h, doc="(N,) support radii")
    vol = property(lambda self: self.state.vol, doc="(N,) rest volumes")
    spheroid = property(lambda self: self.state.spheroid, doc="(N,) spheroid index of every particle")
    spheroid_table = property(lambda self: self.state.spheroid_table, doc="per-spheroid table of the trajectory")
    n = property(lambda self: self.state.n, doc="number of particles")
    n_spheroids = property(lambda self: self.state.n_spheroids, doc="number of spheroids")
    spacing = property(lambda self: self.state.spacing, doc="median rest nearest-neighbour spacing")
    time = property(lambda self: self.state.time, doc="simulated time")
    steps_done = property(lambda self: self.state.steps_done, doc="steps taken")
    det_f = property(lambda self: self.state.fields["volume_ratio"], doc="(N,) det F of every particle")
    pairs = property(lambda self: self.state.pairs, doc="the cross-spheroid Verlet list (None when unused)")

    def term(self, name: str):
        """The active term called ``name`` (None when it is registered but inactive in this scenario)."""
        registry.get_term(name)  # unknown names are errors
        return next((t for t in self.terms if t.name == name), None)

    @property
    def fluid(self):
        """The :class:`~spherofuse.forces.fluid.FluidModel` of the fluid particles (None without any)."""
        t = self.term("fluid")
        return t.model if t is not None else None

    @property
    def links(self):
        """The :class:`~spherofuse.forces.links.Links` of the adhesion links (None when they are off)."""
        t = self.term("links")
        return t.links if t is not None else None

    @property
    def hydrogel(self):
        """The :class:`~spherofuse.forces.hydrogel.Hydrogel` medium (also when inactive: no gel)."""
        t = self.term("hydrogel")
        return t.gel if t is not None else registry.get_term("hydrogel").model(self.scenario, self.state)

    @property
    def collision_count(self) -> int:
        """Elastic collisions applied so far (0 when collisions are off)."""
        t = self.term("collisions")
        return t.count if t is not None else 0

    @property
    def link_pairs(self) -> np.ndarray:
        """(L, 2) particle indices of the adhesion links present (i < j)."""
        return self.links.pairs if self.links is not None else np.zeros((0, 2), np.int64)

    @property
    def link_rest_length(self) -> np.ndarray:
        """(L,) rest lengths of the adhesion links present."""
        return self.links.rest.copy() if self.links is not None else np.zeros(0)

    # ---- stepping --------------------------------------------------------------------------------------
    def compute_forces(self) -> np.ndarray:
        """Total force on every particle at the current state (also updates plastic strain and stress)."""
        st = self.state
        f = self.force
        f[:] = 0.0
        if st.pairs is not None:
            st.pairs.update(st.x)
        for t in self._forces:
            self._guard(t, "add_forces", t.add_forces, st, f)
        return f

    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps of algorithm 1 (semi-implicit Euler, a = F/m, velocity damping)."""
        st = self.state
        dt = st.dt
        keep = 1.0 - self.scenario.medium["damping"]
        guard = self._guard
        with self._threads():
            for _ in range(n):
                for t in self._prepare:
                    guard(t, "prepare", t.prepare, st)
                f = self.compute_forces()
                for t in self._commit:
                    guard(t, "commit", t.commit, st)
                update_velocities(st.v, f, st.m, dt, keep)
                for t in self._correct:
                    guard(t, "correct_velocities", t.correct_velocities, st, dt)
                update_positions(st.x, st.v, dt)
                st.steps_done += 1
                st.time = st.steps_done * dt

    @contextlib.contextmanager
    def _threads(self):
        previous = numba.get_num_threads()
        numba.set_num_threads(self.threads)
        try:
            yield
        finally:
            numba.set_num_threads(previous)

    # ---- observables -----------------------------------------------------------------------------------
    def density(self) -> np.ndarray:
        """SPH density (eq. 11) of every particle over all particles within its support radius."""
        st = self.state
        with self._threads():
            start, index = neighbour_list(st.x, float(st.h.max()))
            return sph_density(st.x, st.m, st.h, start, index)

    def volume_ratio(self, s: int) -> float:
        """Deformed over rest volume of spheroid ``s``: sum_i v_i det F_i / sum_i v_i (MLS volume)."""
        sel = self.spheroid == s
        return float(np.sum(self.vol[sel] * self.det_f[sel]) / np.sum(self.vol[sel]))

    def fields(self) -> dict[str, np.ndarray]:
        """Per-particle fields stored with each frame (those named in ``solver.fields``)."""
        out = {}
        wanted = self.scenario.solver["fields"]
        st = self.state
        if "density" in wanted:
            out["density"] = self.density()
        for name, key in (("stress_norm", "stress_norm"), ("plastic_strain", "plastic_strain"),
                          ("volume_ratio", "volume_ratio")):
            if name in wanted:
                out[name] = st.fields[key].copy()
        for t in self.terms:
            if set(type(t).field_names) & set(wanted):
                extra = self._guard(t, "fields", t.fields, st)
                out.update({k: np.asarray(extra[k], np.float64) for k in type(t).field_names if k in wanted})
        return out

    def pair_columns(self) -> list[tuple[int, int]]:
        """Spheroid pairs reported in metrics.csv: all pairs up to 5 spheroids, else initial neighbours."""
        idx = range(self.n_spheroids)
        pairs = list(itertools.combinations(idx, 2))
        if self.n_spheroids <= 5:
            return pairs
        c = np.asarray(self.spheroid_table["centre"])
        r = np.asarray(self.spheroid_table["radius"])
        return [(i, j) for i, j in pairs if np.linalg.norm(c[i] - c[j]) < 1.5 * (r[i] + r[j])]

    def metrics(self, density: np.ndarray | None = None) -> dict[str, float]:
        """Engine-level quantities of the current state (one row of metrics.csv)."""
        st = self.state
        c, _ = centres_of_mass(st.x, st.m, st.spheroid, st.n_spheroids)
        row = {"time": st.time}
        for i, j in self.pair_columns():
            row[f"com_distance_{i}_{j}"] = float(np.linalg.norm(c[i] - c[j]))
        row["kinetic_energy"] = kinetic_energy(st.v, st.m)
        rho = self.density() if density is None else density
        row["mean_density"] = float(rho.mean())
        row["max_abs_J_minus_1"] = float(np.max(np.abs(self.det_f - 1.0)))
        if self.n_spheroids <= 5:
            for s in range(self.n_spheroids):
                row[f"volume_ratio_{s}"] = self.volume_ratio(s)
        active = {type(t): t for t in self.terms}
        for cls in registry.terms():  # every registered term's columns, active or not: a stable header
            if not cls.metric_defaults:
                continue
            values = self._guard(cls, "metrics", active[cls].metrics, st) if cls in active else {}
            for column, default in cls.metric_defaults.items():
                row[column] = values.get(column, default)
        return row

    def check_stable(self, frame: int) -> None:
        """Raise :class:`SimulationUnstable` naming the frame and the likely cause."""
        st = self.state
        dt = st.dt
        if not (np.isfinite(st.x).all() and np.isfinite(st.v).all()):
            raise SimulationUnstable(f"frame {frame}: positions became NaN/inf; dt = {dt:g} is likely too large "
                                     "for this stiffness (try a smaller solver.dt or more damping)")
        for t in self._check:
            self._guard(t, "check", t.check, st, frame)
        ke = kinetic_energy(st.v, st.m)
        if ke > self.max_kinetic_energy:
            raise SimulationUnstable(f"frame {frame}: runaway kinetic energy {ke:.3g} > {self.max_kinetic_energy:.3g};"
                                     f" dt = {dt:g} is likely too large for this stiffness")

    def describe(self) -> list[str]:
        """Lines for run.log: the rest spacing, the models, and one line per active term."""
        models = ", ".join(sorted(set(self.spheroid_table["model"])))
        lines = [f"rest spacing {self.spacing:.5g}; models {models}; "
                 f"active terms {', '.join(t.name for t in self.terms) or 'none'}"]
        plugins = self.plugin_files()
        for t in self.terms:
            source = type(t).source
            lines.append(t.describe() + (f" (plugin {source}, sha256 {plugins[source]})" if source else ""))
        return lines

    def plugin_files(self) -> dict[str, str]:
        """The plug-in files of the active terms with the SHA-256 of their text (a run's provenance)."""
        import hashlib

        out = {}
        for t in self.terms:
            source = type(t).source
            if source and source not in out:
                try:
                    out[source] = hashlib.sha256(Path(source).read_bytes()).hexdigest()
                except OSError:
                    out[source] = "unreadable"
        return out

    # ---- the run folder --------------------------------------------------------------------------------
    def run(self, out: str | os.PathLike, force: bool = False, progress: bool = True) -> Path:
        """Run the scenario from its initial state to the end and write a run folder (see ``docs/formats.md``).

        Returns the folder.  Raises :class:`InputError` if ``out`` holds results and ``force`` is false, or if this
        simulation has already been stepped (a run folder must reproduce from its ``scenario.toml``, which
        describes the initial state: run a fresh ``Simulation(sim.scenario)``), and :class:`SimulationUnstable`
        (after keeping the frames written so far) if the run goes unstable.
        """
        if self.state.steps_done:
            raise InputError(f"Simulation.run: this simulation has already taken {self.state.steps_done} steps "
                             f"(time {self.state.time:g}); a run folder starts from the scenario's initial state "
                             "so that its scenario.toml reproduces it: run Simulation(sim.scenario).run(out)")
        return run_simulation(self, out, force=force, progress=progress)


def run_scenario(scenario: Scenario, out, force: bool = False, progress: bool = False) -> Path:
    """Build a :class:`Simulation` for ``scenario`` and write its run folder to ``out``."""
    return Simulation(scenario).run(out, force=force, progress=progress)
