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
import math
import os
import time
from pathlib import Path

import numba
import numpy as np

from . import registry
from .errors import InputError, SimulationUnstable, SpherofuseError
from .forces.base import Term, step_cause
from .forces.density import beyond_contact_planes, other_spheroid_colour, sph_density
from .governor import ThreadGovernor
from .integrate import (
    all_finite,
    damp_relative_motion,
    group_chunks,
    group_first_moments,
    kinetic_energy,
    scale_group_velocities,
    update_positions,
    update_velocities,
)
from .io.runfolder import git_commit, run_simulation  # noqa: F401 (git_commit: kept importable from here)
from .limits import DT_SAFETY, DT_UNLIMITED, MAX_AUTO_STEPS, MAX_PARTICLE_STEPS, nominal_frame_time
from .neighbors import VerletList, neighbour_list
from .plugins import describe_exception
from .scenario import Scenario
from .state import initial_state

#: Below this many particles the kernels run on one thread: thread wake-up costs more than it saves.
PARALLEL_MIN_PARTICLES = 4000
#: the step the damping fraction medium.damping refers to (the paper's, §2.3): the per-step factor is
#: (1 - damping)^(dt / DAMPING_STEP), the same damping rate at any dt
DAMPING_STEP = 0.01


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
        self._adaptive = sc.solver.get("thread_policy", "adaptive") == "adaptive"
        if wanted == 0:
            self.threads = 1 if st.n < PARALLEL_MIN_PARTICLES else numba.config.NUMBA_NUM_THREADS
        else:
            self.threads = min(wanted, numba.config.NUMBA_NUM_THREADS)
        #: the thread count asked for and not available (NUMBA_NUM_THREADS caps it), said in run.log
        self.threads_capped = wanted if wanted > self.threads else None
        self.terms = []
        self._frame_neighbours = None  # (radius, positions, start, index) of the observables' neighbour list
        with self._threads():  # set-up kernels on the run's threads (one: their serial builds, spherofuse.jit)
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
        self._limits = using("stable_dt")
        self.auto_dt = sc.solver["dt"] == "auto"
        self.given_dt = None if self.auto_dt else float(sc.solver["dt"])
        limit, term = self.stable_dt()
        if not self.auto_dt and self.given_dt > limit:
            raise InputError(f"solver.dt: {self.given_dt:.6g} is above the stable step {limit:.6g} of the "
                             f"{term.name} term ({term.stable_dt_cause(st)}); use a smaller dt or \"auto\"")
        per_frame = self._set_dt(limit)
        steps = sc.solver["frames"] * per_frame
        if self.auto_dt and term is not None and (steps > MAX_AUTO_STEPS or self.n * steps > MAX_PARTICLE_STEPS):
            # parameters that pass their own bounds can still make the stable step absurdly small (a tiny
            # Lennard-Jones sigma, a huge volume constant): such a run would never end, so it is refused here
            raise InputError(f"solver.dt: \"auto\" takes {st.dt:.3g}, from the stable step {limit:.3g} of the "
                             f"{term.name} term ({term.stable_dt_cause(st)}): {sc.solver['frames']:,} frames of "
                             f"{per_frame:.3g} steps make {steps:.3g} steps of {self.n:,} particles; allowed at most "
                             f"{MAX_AUTO_STEPS:.0e} steps (two days at the least) and {MAX_PARTICLE_STEPS:.0e} "
                             "particle-steps (check that term's parameters)")
        self.damping_mode = sc.medium.get("damping_mode", "relative")
        self.force = st.force = np.zeros_like(st.x)
        total_volume = float(np.sum(st.vol))
        e_max = max(m["youngs_modulus"] for m in sc.materials.values())
        ke = sc.solver["max_kinetic_energy"]
        self.max_kinetic_energy = e_max * total_volume if ke == "auto" else float(ke)

    @property
    def threads(self) -> int:
        """The most threads a step uses; setting it also sets :attr:`governor` (``solver.thread_policy``)."""
        return self._most_threads

    @threads.setter
    def threads(self, value: int) -> None:
        self._most_threads = int(value)
        #: picks each step's thread count (1 ... threads) by measurement; None = always ``threads``
        self.governor = ThreadGovernor(self._most_threads) if self._most_threads > 1 and self._adaptive else None

    def stable_dt(self) -> tuple[float, Term | None]:
        """The smallest stable step of the active terms at the current state, and the term that sets it."""
        best, which = math.inf, None
        for t in self._limits:
            limit = float(self._guard(t, "stable_dt", t.stable_dt, self.state))
            if limit < best:
                best, which = limit, t
        return best, which

    @property
    def frame_time(self) -> float:
        """Simulated time between two output frames: steps_per_frame x dt (x the paper's 0.01 for "auto"), or the
        frame time a term set (the tissue model spreads its duration in τ over the frames)."""
        if self.state.frame_time is not None:
            return self.state.frame_time
        return nominal_frame_time(self.scenario.solver)

    def _set_dt(self, limit: float | None = None) -> int:
        """Set the step for the next frame; returns the number of steps the frame takes.

        solver.dt = "auto": the largest step at most DT_SAFETY x the smallest stable step that divides the frame
        time into whole steps, so that frames fall at the same times at every resolution.
        """
        if limit is None:  # the caller may pass the stable step it has just computed
            limit, _ = self.stable_dt()
        self.state.dt_limit, self.state.dt_auto = limit, self.auto_dt
        if not self.auto_dt:
            self.state.dt = self.given_dt
            return self.scenario.solver["steps_per_frame"]
        target = DT_SAFETY * limit if math.isfinite(limit) else DT_UNLIMITED
        steps = max(1, math.ceil(self.frame_time / target - 1e-9))
        self.state.dt = self.frame_time / steps
        return steps

    def advance_frame(self) -> None:
        """Advance the simulation by one output frame (``frame_time``), re-evaluating the stable step first.

        Frame times are exact multiples of ``frame_time`` (counted from the last time :meth:`step` was called
        directly), so metrics.csv rows of runs at different resolutions share their time column.
        """
        st = self.state
        origin, count = getattr(self, "_frame_clock", (0.0, 0))
        if st.time != origin + count * self.frame_time:  # stepped directly since: count from here
            origin, count = st.time, 0
        self.step(self._set_dt(), _keep_dt=True)
        count += 1
        st.time = origin + count * self.frame_time
        self._frame_clock = (origin, count)

    def _guard(self, term, hook, call, *args):
        """Call a term's hook; a plug-in's failure (other than a spherofuse error) or broken contract names it.

        For a plug-in term the result of the hook is checked against the hook's contract, and the state's
        positions and velocities must still be (N, 3) float64 arrays afterwards (the kernels read them).
        """
        source = getattr(term, "source", None)
        try:
            result = call(*args)
        except SpherofuseError:
            raise
        except (KeyboardInterrupt, GeneratorExit):
            raise
        except BaseException as exc:  # SystemExit too: a plug-in must not end a run half-way with status 0
            if source is None:
                raise
            raise TermError(f"term {term.name!r} (plugin {source}) failed in {hook}: "
                            f"{describe_exception(exc)}") from exc
        if source is not None:
            why = _broken_contract(term, hook, result, self.state, self.scenario.solver["fields"])
            if why:
                raise TermError(f"term {term.name!r} (plugin {source}) broke the contract of {hook}: {why}")
        return result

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
            if type(t).source is not None and not all_finite(f):  # blame the plug-in, not the step
                raise TermError(f"term {t.name!r} (plugin {type(t).source}) added non-finite (NaN/inf) forces "
                                f"in add_forces at step {st.steps_done + 1}")
        return f

    def step(self, n: int = 1, _keep_dt: bool = False) -> None:
        """Advance ``n`` steps of algorithm 1 (semi-implicit Euler, a = F/m, velocity damping).

        The damping removes the fraction ``medium.damping`` per DAMPING_STEP of time, of the velocity relative
        to each spheroid's rigid motion (``medium.damping_mode = "relative"``) or of the velocity itself
        (``"absolute"``, the paper's).  Raises :class:`SimulationUnstable` (one line) when a step produces a
        non-finite velocity.
        """
        st = self.state
        self._frame_neighbours = None
        if self.auto_dt and not _keep_dt:
            self._set_dt()
        dt = st.dt
        keep = (1.0 - self.scenario.medium["damping"]) ** (dt / DAMPING_STEP)
        relative = self.damping_mode == "relative"
        all_damped = bool(np.all(st.damped))
        damped_first, damped_last = st.group_first[st.damped], st.group_last[st.damped]
        damped_chunks = group_chunks(damped_first, damped_last)  # the work items of the per-spheroid sums
        guard = self._guard
        governor = self.governor
        with self._threads():
            for _ in range(n):
                if governor is not None:  # the thread count of this step (governor module: never slower)
                    numba.set_num_threads(governor.threads())
                    started = time.perf_counter()
                for t in self._prepare:
                    guard(t, "prepare", t.prepare, st)
                f = self.compute_forces()
                for t in self._commit:
                    guard(t, "commit", t.commit, st)
                if relative:
                    update_velocities(st.v, f, st.m, dt, 1.0)
                    if keep < 1.0:
                        damp_relative_motion(st.x, st.v, st.m, damped_first, damped_last, keep, damped_chunks)
                elif all_damped:
                    update_velocities(st.v, f, st.m, dt, keep)
                else:
                    update_velocities(st.v, f, st.m, dt, 1.0)
                    if keep < 1.0:
                        scale_group_velocities(st.v, damped_first, damped_last, keep)
                for t in self._correct:
                    guard(t, "correct_velocities", t.correct_velocities, st, dt)
                if not all_finite(st.v):
                    raise SimulationUnstable(
                        f"step {st.steps_done + 1} (time {st.time:.6g}): non-finite velocities; dt = {dt:g}, stable "
                        f"step {self.stable_dt()[0]:.4g}: a force diverged (check the materials and interactions)")
                update_positions(st.x, st.v, dt)
                if governor is not None:
                    governor.record(time.perf_counter() - started)
                st.steps_done += 1
                # a given dt: the time is exactly steps x dt; "auto" steps change dt from frame to frame
                st.time = st.time + dt if self.auto_dt else st.steps_done * dt

    @contextlib.contextmanager
    def _threads(self):
        previous = numba.get_num_threads()
        numba.set_num_threads(self.threads)
        try:
            yield
        finally:
            numba.set_num_threads(previous)

    # ---- observables -----------------------------------------------------------------------------------
    def _neighbours(self) -> tuple[np.ndarray, np.ndarray]:
        """All pairs within the largest support radius at the current positions, for the observables.

        A frame's density (:meth:`fields`) and overlap (:meth:`metrics`) use the same list: it is built once and
        kept while the positions are those it was built for (compared whole, so a change made between the two
        calls is never missed), and dropped by the next step.
        """
        st = self.state
        radius = float(st.h.max())
        kept = self._frame_neighbours
        if kept is not None and kept[0] == radius and np.array_equal(kept[1], st.x):
            return kept[2], kept[3]
        with self._threads():
            start, index = neighbour_list(st.x, radius)
        self._frame_neighbours = (radius, st.x.copy(), start, index)
        return start, index

    def density(self) -> np.ndarray:
        """SPH density (eq. 11) of every particle over all particles within its support radius."""
        st = self.state
        start, index = self._neighbours()
        with self._threads():
            return sph_density(st.x, st.m, st.h, start, index)

    def overlap(self) -> tuple[float, float]:
        """Engine-level estimates of the fused body: (volume ratio, fraction of particles inside another spheroid).

        A particle is inside another spheroid when

        * the other spheroids' particles fill more than half of its kernel: c_i = sum_{j not in S(i)} v_j
          W(|x_ij|, h_i) > 1/2 (c is about 1 deep inside a spheroid, 1/2 on its surface, so particles of two
          spheroids that only touch are not counted), or
        * it lies more than half a rest spacing on the other side of the contact plane of its spheroid and a
          spheroid whose particles are in its kernel (:func:`~spherofuse.forces.density.beyond_contact_planes`):
          particle sets mixed one by one, which the kernel fill does not see (each particle keeps particles of
          its own spheroid around it, so its kernel is never half filled by the other; docs/studies.md, the
          46-run study).

        The region where the particles of two spheroids overlap is covered twice, so the body's volume is the
        particles' MLS volume minus half that of the particles whose kernel is half filled by another spheroid,
        over the rest volume: (sum_i v_i J_i - 1/2 sum_{c_i > 1/2} v_i J_i) / sum_i v_i (mixed particles keep
        their own volume: their spheroids' MLS volumes stay near the rest volume).
        """
        st = self.state
        if st.n_spheroids < 2:
            return self.volume_ratio(0), 0.0
        start, index = self._neighbours()
        with self._threads():
            colour = other_spheroid_colour(st.x, st.vol, st.h, st.spheroid, start, index)
        covered = colour > 0.5
        mixed = beyond_contact_planes(st.x, st.m, st.h, st.spheroid, st.group_first, st.group_last, start, index,
                                      0.5 * st.spacing)
        vj = st.vol * self.det_f
        body = (float(vj.sum()) - 0.5 * float(vj[covered].sum())) / float(st.vol.sum())
        return body, float(np.mean(covered | mixed))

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
        for name in wanted:  # a field of a term that is inactive in this run: zero on every particle
            out.setdefault(name, np.zeros(st.n))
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
        _, c = group_first_moments(st.x, st.m, *group_chunks(st.group_first, st.group_last), st.n_spheroids)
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
        row["body_volume_ratio"], row["overlap_fraction"] = self.overlap()
        self._frame_neighbours = None  # the frame's last use of the list: its memory is not held between frames
        row["dt"] = st.dt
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
        if not (np.isfinite(st.x).all() and np.isfinite(st.v).all()):
            raise SimulationUnstable(f"frame {frame}: positions became NaN/inf; {step_cause(st)}")
        for t in self._check:
            self._guard(t, "check", t.check, st, frame)
        ke = kinetic_energy(st.v, st.m)
        if ke > self.max_kinetic_energy:
            raise SimulationUnstable(f"frame {frame}: runaway kinetic energy {ke:.3g} > {self.max_kinetic_energy:.3g};"
                                     f" {step_cause(st)}")

    def describe(self) -> list[str]:
        """Lines for run.log: the rest spacing, the models, and one line per active term."""
        models = ", ".join(sorted(set(self.spheroid_table["model"])))
        lines = [f"rest spacing {self.spacing:.5g}; models {models}; "
                 f"active terms {', '.join(t.name for t in self.terms) or 'none'}"]
        plugins = self.plugin_files()
        for t in self.terms:
            source = type(t).source
            line = self._guard(t, "describe", t.describe)
            lines.append(line + (f" (plugin {source}, sha256 {plugins[source]})" if source else ""))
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


def _broken_contract(term, hook: str, result, state, wanted) -> str | None:
    """Why what a plug-in's hook returned, or left in ``state``, breaks the hook's contract (None: it is fine).

    ``term`` is the instance (the class for ``setup`` and ``metrics``); ``wanted``: the fields of solver.fields.
    """
    cls = term if isinstance(term, type) else type(term)
    for name in ("x", "v"):
        a = getattr(state, name, None)
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == (state.n, 3)
                and a.flags.c_contiguous):
            got = (f"{a.dtype} array of shape {a.shape}" if isinstance(a, np.ndarray) else type(a).__name__)
            return f"state.{name} must stay a C-contiguous ({state.n}, 3) float64 array, got {got}"
    if hook == "setup":
        if result is not None and not isinstance(result, Term):
            return f"must return an instance of the term or None, got {type(result).__name__}"
    elif hook == "stable_dt":
        if isinstance(result, bool) or not isinstance(result, int | float | np.floating | np.integer) \
                or math.isnan(result) or result <= 0:
            return f"must return a positive number (math.inf: no limit), got {result!r}"
    elif hook == "metrics":
        if not isinstance(result, dict):
            return f"must return a dict of column -> number, got {type(result).__name__}"
        for column, value in result.items():
            if column not in cls.metric_defaults:  # not a column of metrics.csv: ignored
                continue
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
                return f"column {column!r} must be a number, got {type(value).__name__}"
    elif hook == "fields":
        if not isinstance(result, dict):
            return f"must return a dict of field name -> (N,) array, got {type(result).__name__}"
        for name in cls.field_names:
            if name not in wanted:
                continue
            if name not in result:
                return f"did not return the declared field {name!r}"
            try:
                shape = np.shape(np.asarray(result[name], np.float64))
            except (TypeError, ValueError):
                return f"field {name!r} is not an array of numbers"
            if shape != (state.n,):
                return f"field {name!r} must have shape ({state.n},), got {shape}"
    elif hook == "describe":
        if not isinstance(result, str):
            return f"must return a string, got {type(result).__name__}"
    return None


def run_scenario(scenario: Scenario, out, force: bool = False, progress: bool = False) -> Path:
    """Build a :class:`Simulation` for ``scenario`` and write its run folder to ``out``."""
    return Simulation(scenario).run(out, force=force, progress=progress)
