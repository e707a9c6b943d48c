"""The simulation: initial state from a scenario, stepping, and the run folder it writes.

Typical use from a notebook::

    from spherofuse import Scenario, Simulation, load_trajectory
    sim = Simulation(Scenario.from_toml("examples/doublet.toml"))
    sim.step(100)                     # advance 100 steps, inspect sim.x, sim.v, sim.metrics()
    sim.run(out="runs/doublet")       # or write a whole run folder
    traj = load_trajectory("runs/doublet")

The per-step work (algorithm 1) goes through the Numba kernels of :mod:`spherofuse.forces`,
:mod:`spherofuse.neighbors` and :mod:`spherofuse.integrate` only, the module boundary behind which another
backend (e.g. a GPU one) can be placed.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import itertools
import math
import os
import platform
import subprocess
import sys
import time as _time
from pathlib import Path

import numba
import numpy as np

from . import __version__, interrupt
from .errors import InputError, SimulationUnstable, SpherofuseError
from .forces.density import sph_density
from .forces.elastic import lame, mls_forces, mls_stress, mls_weights, reverse_neighbourhoods
from .forces.fluid import FluidModel
from .forces.hydrogel import Hydrogel
from .forces.links import Links
from .forces.pairwise import elastic_collisions, lennard_jones_forces
from .forces.pull import centres_of_mass, pull_forces
from .geometry import nearest_spacing, rest_neighbourhoods, sample_sphere, support_radii
from .integrate import kinetic_energy, update_positions, update_velocities
from .io.files import prepare_output_dir
from .io.trajectory import TrajectoryWriter
from .neighbors import VerletList, neighbour_list
from .scenario import Scenario

#: Below this many particles the kernels run on one thread: thread wake-up costs more than it saves.
PARALLEL_MIN_PARTICLES = 4000


def git_commit() -> str:
    """The commit of the source tree this package runs from ("unknown" outside a git checkout)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5)
        if out.returncode != 0:
            return "unknown"
        commit = out.stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


class Simulation:
    """State and stepping of one scenario.

    Attributes
    ----------
    x, v : (N, 3) float64 positions and velocities (modified in place by :meth:`step`)
    x0 : (N, 3) rest positions; spheroid : (N,) spheroid index; m : (N,) masses; h : (N,) support radii
    time : simulated time; steps_done : number of steps taken
    """

    def __init__(self, scenario: Scenario):
        if not isinstance(scenario, Scenario):
            raise TypeError("Simulation expects a Scenario (use Scenario.from_toml or Scenario.from_dict)")
        self.scenario = scenario
        sc = scenario
        rng = np.random.default_rng(sc.seed)
        jitter = sc["sampling"]["jitter"]
        pos, group, mass, h = [], [], [], []
        self.spheroid_table = {"centre": [], "radius": [], "material": [], "model": [], "first": [], "last": []}
        first = 0
        for s_index, s in enumerate(sc.spheroids):
            mat = sc.materials[s["material"]]
            pts, _ = sample_sphere(s["radius"], s["particles"], jitter, rng)
            pts = pts + np.asarray(s["centre"])
            pos.append(pts)
            group.append(np.full(len(pts), s_index))
            volume = 4.0 / 3.0 * math.pi * s["radius"] ** 3
            mass.append(np.full(len(pts), mat["rest_density"] * volume / len(pts)))
            h.append(sc["sampling"]["support_scale"] * support_radii(pts))
            t = self.spheroid_table
            t["centre"].append(s["centre"])
            t["radius"].append(s["radius"])
            t["material"].append(s["material"])
            t["model"].append(mat["model"])
            t["first"].append(first)
            t["last"].append(first + len(pts))
            first += len(pts)
        self.group_first = np.asarray(self.spheroid_table["first"], np.int64)
        self.group_last = np.asarray(self.spheroid_table["last"], np.int64)
        self.x0 = np.ascontiguousarray(np.vstack(pos))
        self.spheroid = np.concatenate(group).astype(np.int64)
        self.m = np.concatenate(mass)
        self.h = np.concatenate(h)
        self.n = len(self.x0)
        self.n_spheroids = len(sc.spheroids)
        self._set_materials()
        self._build_rest_neighbourhoods()
        self.spacing = float(np.median(np.concatenate(
            [nearest_spacing(self.x0[self.spheroid == s]) for s in range(self.n_spheroids)])))
        self._set_interactions()
        self.x = self.x0.copy()
        self.v = np.zeros_like(self.x)
        self.force = np.zeros_like(self.x)
        self.plastic = np.zeros((self.n, 9))
        self.pv = np.zeros((self.n, 9))
        self.det_f = np.ones(self.n)
        self.stress_norm = np.zeros(self.n)
        self.plastic_norm = np.zeros(self.n)
        self.time = 0.0
        self.steps_done = 0
        self.collision_count = 0
        wanted = sc.solver["threads"]
        if wanted == 0:
            self.threads = 1 if self.n < PARALLEL_MIN_PARTICLES else numba.config.NUMBA_NUM_THREADS
        else:
            self.threads = min(wanted, numba.config.NUMBA_NUM_THREADS)
        self._set_fluid_and_medium()
        total_volume = float(np.sum(self.vol))
        e_max = max(m["youngs_modulus"] for m in sc.materials.values())
        ke = sc.solver["max_kinetic_energy"]
        self.max_kinetic_energy = e_max * total_volume if ke == "auto" else float(ke)
        self._compute_stress()  # fields of the initial frame

    # ---- set-up ----------------------------------------------------------------------------------------
    def _set_materials(self):
        sc = self.scenario
        n = self.n
        self.lam = np.empty(n)
        self.mu = np.empty(n)
        self.kv = np.empty(n)
        self.gamma1 = np.empty(n)
        self.gamma2 = np.empty(n)
        self.alpha = np.empty(n)
        self.rho0 = np.empty(n)
        self.k_eos = np.zeros(n)
        self.visc = np.zeros(n)
        self.is_fluid = np.zeros(n, np.bool_)
        dt = sc.solver["dt"]
        for s_index, s in enumerate(sc.spheroids):
            mat = sc.materials[s["material"]]
            sel = self.spheroid == s_index
            lam, mu = lame(mat["youngs_modulus"], mat["poisson_ratio"])
            self.lam[sel] = lam
            self.mu[sel] = mu
            self.kv[sel] = mat["volume_constant"]
            self.gamma1[sel] = mat["elastic_limit"]
            self.gamma2[sel] = mat["plastic_limit"]
            tau = mat["creep_time"]
            self.alpha[sel] = 1.0 if tau == 0 else -math.expm1(-dt / tau)
            self.rho0[sel] = mat["rest_density"]
            if mat["model"] == "fluid":
                self.is_fluid[sel] = True
                self.k_eos[sel] = mat["stiffness"]
                self.visc[sel] = mat["viscosity"]
        self.has_solid = not bool(self.is_fluid.all())
        self.vol = self.m / self.rho0  # rest volumes: they sum to each spheroid's volume

    def _build_rest_neighbourhoods(self):
        solid = np.flatnonzero(~self.is_fluid)
        if len(solid) == self.n:
            self.nb_start, self.nb_index = rest_neighbourhoods(self.x0, self.h, self.spheroid)
        else:  # fluid particles have no fixed rest neighbourhoods (forces.fluid rebuilds theirs every step)
            start_s, index_s = rest_neighbourhoods(self.x0[solid], self.h[solid], self.spheroid[solid])
            counts = np.zeros(self.n, np.int64)
            counts[solid] = np.diff(start_s)
            self.nb_start = np.zeros(self.n + 1, np.int64)
            np.cumsum(counts, out=self.nb_start[1:])
            self.nb_index = solid[index_s].astype(np.int64)
        self.mls_d, bad = mls_weights(self.x0, self.h, self.nb_start, self.nb_index)
        bad = bad[~self.is_fluid[bad]]
        if len(bad):
            s = int(self.spheroid[bad[0]])
            raise InputError(f"spheroids.{s}.particles: {len(bad)} particles have degenerate MLS "
                             "neighbourhoods; use more particles (or less sampling jitter)")
        self.rev_start, self.rev_pair, self.rev_owner = reverse_neighbourhoods(self.nb_start, self.nb_index,
                                                                                self.n)

    def _set_interactions(self):
        inter = self.scenario.interactions
        lj = inter["lennard_jones"]
        self.lj_on = lj["enabled"] and lj["epsilon"] > 0 and self.n_spheroids > 1
        self.lj_epsilon = lj["epsilon"]
        self.lj_sigma = self.spacing / 2 ** (1 / 6) if lj["sigma"] == "auto" else float(lj["sigma"])
        self.lj_cut = lj["cutoff"] * self.lj_sigma
        col = inter["collisions"]
        self.collisions_on = col["enabled"] and self.n_spheroids > 1
        self.contact = self.spacing if col["distance"] == "auto" else float(col["distance"])
        pull = inter["pull"]
        self.pull_on = pull["enabled"] and pull["strength"] > 0 and self.n_spheroids > 1
        lk = inter["links"]
        self.links_on = lk["enabled"] and self.n_spheroids > 1
        self.link_distance = self.spacing if lk["distance"] == "auto" else float(lk["distance"])
        self.links = None
        if self.links_on:
            self.links = Links(self.n, self.link_distance, lk["stiffness"], lk["creep_time"],
                               lk["breaking_strain"], self.scenario.solver["dt"])
        cutoff = max(self.lj_cut if self.lj_on else 0.0, self.contact if self.collisions_on else 0.0,
                     self.link_distance if self.links_on else 0.0)
        self.pairs = None
        if cutoff > 0:
            skin = self.scenario.solver["neighbor_skin"] * cutoff
            self.pairs = VerletList(cutoff, skin, self.spheroid, cross_only=True)

    def _set_fluid_and_medium(self):
        """The fluid model's state (particles of 'fluid' materials) and the hydrogel medium."""
        self.fluid = None
        if self.is_fluid.any():
            self.fluid = FluidModel(np.flatnonzero(self.is_fluid), self.x0, self.m, self.h, self.spheroid,
                                    self.k_eos, self.mu, self.visc, self.gamma1, self.gamma2, self.alpha, self.rho0)
        self.hydrogel = Hydrogel(self.scenario.medium, self.spheroid, self.m, self.spheroid_table["radius"],
                                 self.n_spheroids)

    def _overlay_fluid(self):
        """Copy the fluid particles' det F_e, stress norm and plastic strain into the per-particle fields."""
        fl = self.fluid
        if fl is not None:
            self.det_f[fl.idx] = fl.det
            self.stress_norm[fl.idx] = fl.stress_norm
            self.plastic_norm[fl.idx] = fl.plastic_norm

    @property
    def link_pairs(self) -> np.ndarray:
        """(L, 2) particle indices of the adhesion links present (i < j)."""
        return self.links.pairs if self.links is not None else np.zeros((0, 2), np.int64)

    @property
    def link_rest_length(self) -> np.ndarray:
        """(L,) rest lengths of the adhesion links present."""
        return self.links.rest.copy() if self.links is not None else np.zeros(0)

    # ---- stepping --------------------------------------------------------------------------------------
    def _compute_stress(self):
        if not self.has_solid:
            return
        mls_stress(self.x, self.x0, self.nb_start, self.nb_index, self.mls_d, self.vol, self.lam, self.mu,
                   self.kv, self.gamma1, self.gamma2, self.alpha, self.plastic, self.pv, self.det_f,
                   self.stress_norm, self.plastic_norm)

    def compute_forces(self) -> np.ndarray:
        """Total force on every particle at the current state (also updates plastic strain and stress)."""
        f = self.force
        f[:] = 0.0
        self._compute_stress()
        if self.has_solid:
            mls_forces(self.nb_start, self.nb_index, self.mls_d, self.rev_start, self.rev_pair, self.rev_owner,
                       self.pv, f)
        if self.fluid is not None:
            self.fluid.compute(self.x, self.v, self.scenario.solver["dt"], f)
            self._overlay_fluid()
        if self.pull_on:
            p = self.scenario.interactions["pull"]
            pull_forces(self.x, self.m, self.spheroid, self.n_spheroids, p["strength"], p["softening"], f,
                        self.group_first, self.group_last, p["range"])
        if self.pairs is not None:
            self.pairs.update(self.x)
            if self.lj_on:
                lennard_jones_forces(self.x, self.pairs.start, self.pairs.index, self.lj_epsilon, self.lj_sigma,
                                     self.lj_cut, f)
        if self.links is not None:
            self.links.add_forces(self.x, f)
        if self.hydrogel.active:
            self.hydrogel.add_resistance(f, self.v, self.m, self.scenario.solver["dt"])
        return f

    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps of algorithm 1 (semi-implicit Euler, a = F/m, velocity damping)."""
        dt = self.scenario.solver["dt"]
        keep = 1.0 - self.scenario.medium["damping"]
        with self._threads():
            for _ in range(n):
                if self.links is not None:  # adhesion links: creep, break, form on contact (forces.links)
                    self.pairs.update(self.x)
                    self.links.update(self.x, self.pairs.start, self.pairs.index)
                f = self.compute_forces()
                if self.fluid is not None:
                    self.fluid.commit()
                update_velocities(self.v, f, self.m, dt, keep)
                if self.hydrogel.active:
                    self.hydrogel.drag(self.v, dt)
                if self.collisions_on:
                    self.collision_count += elastic_collisions(self.x, self.v, self.m, self.pairs.start,
                                                               self.pairs.index, self.contact)
                update_positions(self.x, self.v, dt)
                self.steps_done += 1
                self.time = self.steps_done * dt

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
        with self._threads():
            start, index = neighbour_list(self.x, float(self.h.max()))
            return sph_density(self.x, self.m, self.h, start, index)

    def volume_ratio(self, s: int) -> float:
        """Deformed over rest volume of spheroid ``s``: sum_i v_i det F_i / sum_i v_i (MLS volume)."""
        sel = self.spheroid == s
        return float(np.sum(self.vol[sel] * self.det_f[sel]) / np.sum(self.vol[sel]))

    def fields(self) -> dict[str, np.ndarray]:
        """Per-particle fields stored with each frame."""
        out = {}
        wanted = self.scenario.solver["fields"]
        if "density" in wanted:
            out["density"] = self.density()
        if "stress_norm" in wanted:
            out["stress_norm"] = self.stress_norm.copy()
        if "plastic_strain" in wanted:
            out["plastic_strain"] = self.plastic_norm.copy()
        if "volume_ratio" in wanted:
            out["volume_ratio"] = self.det_f.copy()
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
        c, _ = centres_of_mass(self.x, self.m, self.spheroid, self.n_spheroids)
        row = {"time": self.time}
        for i, j in self.pair_columns():
            row[f"com_distance_{i}_{j}"] = float(np.linalg.norm(c[i] - c[j]))
        row["kinetic_energy"] = kinetic_energy(self.v, self.m)
        rho = self.density() if density is None else density
        row["mean_density"] = float(rho.mean())
        row["max_abs_J_minus_1"] = float(np.max(np.abs(self.det_f - 1.0)))
        if self.n_spheroids <= 5:
            for s in range(self.n_spheroids):
                row[f"volume_ratio_{s}"] = self.volume_ratio(s)
        row["collisions"] = self.collision_count
        row["n_links"] = len(self.links) if self.links is not None else 0
        return row

    def check_stable(self, frame: int) -> None:
        """Raise :class:`SimulationUnstable` naming the frame and the likely cause."""
        dt = self.scenario.solver["dt"]
        if not (np.isfinite(self.x).all() and np.isfinite(self.v).all()):
            raise SimulationUnstable(f"frame {frame}: positions became NaN/inf; dt = {dt:g} is likely too large "
                                     "for this stiffness (try a smaller solver.dt or more damping)")
        if self.det_f.min() <= 0.0:
            if self.fluid is not None and self.fluid.bad.any():
                raise SimulationUnstable(f"frame {frame}: fluid particles inverted (det F_e <= 0 at "
                                         f"{int(self.fluid.bad.sum())} particles); dt = {dt:g} too large for the "
                                         "fluid stiffness/shear modulus (try a smaller solver.dt)")
            raise SimulationUnstable(f"frame {frame}: inverted elements (det F <= 0 at {int(np.sum(self.det_f <= 0))}"
                                     f" particles); dt = {dt:g} too large or the volume constant too small")
        if self.fluid is not None:
            ratio = self.fluid.rho / self.fluid.rho0
            if ratio.max() > 3.0 or ratio.min() < 0.2:
                raise SimulationUnstable(f"frame {frame}: fluid density ratio left [0.2, 3] ({ratio.min():.3g}-"
                                         f"{ratio.max():.3g}); the fluid stiffness is too small for the attraction, "
                                         f"or dt = {dt:g} too large")
        ke = kinetic_energy(self.v, self.m)
        if ke > self.max_kinetic_energy:
            raise SimulationUnstable(f"frame {frame}: runaway kinetic energy {ke:.3g} > {self.max_kinetic_energy:.3g};"
                                     f" dt = {dt:g} is likely too large for this stiffness")

    # ---- the run folder --------------------------------------------------------------------------------
    def run(self, out: str | os.PathLike, force: bool = False, progress: bool = True) -> Path:
        """Run the scenario to the end and write a run folder (see ``docs/formats.md``).

        Returns the folder.  Raises :class:`InputError` if ``out`` holds results and ``force`` is false, and
        :class:`SimulationUnstable` (after keeping the frames written so far) if the run goes unstable.
        """
        return run_simulation(self, out, force=force, progress=progress)


def _physical_columns(row: dict, units: dict) -> dict:
    if units.get("system") != "physical":
        return row
    extra = {"time_h": row["time"] * units["time_h"]}
    for key, value in row.items():
        if key.startswith("com_distance_"):
            extra[f"{key}_um"] = value * units["length_um"]
    return {**row, **extra}


def run_simulation(sim: Simulation, out, force: bool = False, progress: bool = True) -> Path:
    """Write the run folder of ``sim``: scenario.toml, trajectory.h5, metrics.csv, run.log."""
    from tqdm import tqdm

    sc = sim.scenario
    out = prepare_output_dir(out, force=force, purpose="run")
    solver = sc.solver
    frames, per_frame = solver["frames"], solver["steps_per_frame"]
    units = sc.units
    commit = git_commit()
    (out / "scenario.toml").write_text(sc.to_toml(), encoding="utf-8")
    log_lines = [
        f"spherofuse {__version__} (commit {commit})",
        f"python {platform.python_version()} numpy {np.__version__} numba {numba.__version__}"
        f" threading {numba.threading_layer() if sim.threads > 1 else 'single thread'}",
        f"started {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}",
        f"command {' '.join(sys.argv)}",
        f"scenario {sc['name']}: {sim.n_spheroids} spheroids, {sim.n} particles, seed {sc.seed}",
        f"frames {frames} x {per_frame} steps, dt {solver['dt']:g}, threads {sim.threads}",
        f"lennard-jones sigma {sim.lj_sigma:.5g} cutoff {sim.lj_cut:.5g}; contact distance {sim.contact:.5g}; "
        f"rest spacing {sim.spacing:.5g}",
        f"models {', '.join(sorted(set(sim.spheroid_table['model'])))}; "
        f"fluid particles {int(sim.is_fluid.sum())} (neighbourhoods rebuilt every step)",
        f"hydrogel {sim.hydrogel.name}: viscosity {sim.hydrogel.viscosity:.5g}, yield stress "
        f"{sim.hydrogel.yield_stress:.5g}",
        f"links {'on' if sim.links_on else 'off'}: contact distance {sim.link_distance:.5g}",
    ]
    attrs = {
        "spherofuse_version": __version__,
        "git_commit": commit,
        "seed": sc.seed,
        "scenario_toml": sc.to_toml(),
        "units": units,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    field_names = list(solver["fields"])
    writer = TrajectoryWriter(out / "trajectory.h5", spheroid=sim.spheroid, mass=sim.m, support_radius=sim.h,
                              rest_position=sim.x0, spheroids=sim.spheroid_table, attrs=attrs,
                              dtype=np.dtype(solver["precision"]), fields=field_names)
    partial = out / ".metrics.csv.partial"
    handle = partial.open("w", newline="", encoding="utf-8")
    table = None
    t0 = _time.perf_counter()
    failure = None
    stop = _RunStop()
    frame_bytes = sim.n * (6 + len(field_names)) * np.dtype(solver["precision"]).itemsize
    bar = tqdm(total=frames, desc=f"run {sc['name']}", unit="frame", disable=not progress, file=sys.stderr,
               dynamic_ncols=True)
    try:
        for frame in range(frames + 1):
            stop.frame = frame
            interrupt.check()  # a stop request swallowed inside h5py or Numba still ends the run here
            if frame > 0:
                sim.step(per_frame)
            try:
                sim.check_stable(frame)
            except SimulationUnstable as exc:
                failure = exc
                break
            fields = sim.fields()
            row = _physical_columns({"frame": frame, **sim.metrics(fields.get("density"))}, units)
            try:
                # room checked first: HDF5 leaves a file it failed to extend unreadable, so the run stops
                # while the trajectory is still whole
                stop.check_room(out, frame_bytes + 16 * len(sim.link_pairs))
                # a frame and its metrics row are written as one (Ctrl-C/SIGTERM wait until both are), the
                # frame first: even kill -9 between the two leaves no more metrics rows than frames
                with _signals_held():
                    writer.append(sim.time, sim.x, sim.v, {k: fields[k] for k in field_names},
                                  link_pairs=sim.link_pairs, link_rest_length=sim.link_rest_length)
                    if table is None:
                        table = csv.DictWriter(handle, fieldnames=list(row))
                        table.writeheader()
                    table.writerow(row)
                    handle.flush()
            except (OSError, RuntimeError) as exc:  # a full disk or a failing device: stop, keep what was flushed
                if isinstance(exc, RuntimeError) and "errno" not in str(exc):
                    raise
                stop.disk = exc
                break
            if frame > 0:
                elapsed = _time.perf_counter() - t0
                bar.update(1)
                bar.set_postfix_str(f"t={sim.time:.3g} {sim.n * sim.steps_done / max(elapsed, 1e-9):.3g} "
                                    "particle-steps/s")
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (the command line turns it into KeyboardInterrupt)
        stop.interrupted = True
        raise
    finally:
        with _signals_held():  # a second Ctrl-C or SIGTERM must not cut the closing of the outputs short
            _finish_run(stop, bar, writer, handle, partial, out, sim, t0, log_lines, failure)
    if stop.disk is not None:
        raise SpherofuseError(f"writing {out} failed at frame {stop.frame} ({_os_reason(stop.disk)}); the "
                              f"{writer.n_frames} frames written before are kept there")
    if failure is not None:
        raise SimulationUnstable(f"{failure}; the {writer.n_frames} frames before it are kept in {out}")
    return out


def _finish_run(stop, bar, writer, handle, partial, out, sim, t0, log_lines, failure) -> None:
    """Close the trajectory and metrics and write run.log, saying how and where the run ended."""
    bar.close()
    stop.close_outputs(writer, handle, partial, out / "metrics.csv")
    wall = _time.perf_counter() - t0
    log_lines.append(f"wall time {wall:.3f} s, {sim.steps_done} steps, "
                     f"{sim.n * sim.steps_done / max(wall, 1e-9):.4g} particle-steps/s, "
                     f"pair-list builds {sim.pairs.builds if sim.pairs else 0}, collisions {sim.collision_count}")
    log_lines.append(f"frames written {writer.n_frames}")
    if failure is not None:
        log_lines.append(f"UNSTABLE: {failure}")
    log_lines.extend(stop.log_lines(writer.n_frames))
    stop.write_log(out / "run.log", log_lines)


@contextlib.contextmanager
def _signals_held():
    """Defer SIGINT and SIGTERM while the block runs (main thread only); a deferred one is re-raised after."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is signal.SIG_IGN:  # an ignored signal stays ignored
            continue
        previous[sig] = signal.signal(sig, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if caught:
        interrupt.request(caught[0])
        raise KeyboardInterrupt


def _os_reason(exc: BaseException) -> str:
    """The system's reason for a failed write, in words (h5py wraps ENOSPC in its own message)."""
    import errno

    strerror = getattr(exc, "strerror", None)
    text = f"{strerror or ''} {exc}".lower()
    if getattr(exc, "errno", None) == errno.ENOSPC or "no space" in text or "errno = 28" in text:
        return "no space left on the device"
    first = str(exc).strip().splitlines()
    return (strerror or (first[0] if first else type(exc).__name__))[:160]


class _RunStop:
    """Why and where a run stopped early (interrupted, disk full), and closing its outputs whatever happens.

    Every step of closing is tried on its own: a full disk may fail the metrics flush, the trajectory close or
    the log, and each failure must not hide the others' results (the frames already flushed stay readable).
    """

    def __init__(self):
        self.frame = 0
        self.interrupted = False
        self.disk: OSError | None = None

    #: Space kept free beside each frame for HDF5's metadata, the metrics row and run.log.
    RESERVE_BYTES = 256 * 1024

    def check_room(self, out: Path, frame_bytes: int) -> None:
        """Raise ENOSPC before a frame that might not fit (so the trajectory is never left half-extended)."""
        import errno

        try:
            st = os.statvfs(out)
        except (OSError, AttributeError):
            return
        if st.f_blocks == 0:  # a file system that reports no size (some network/FUSE ones): nothing to check
            return
        free = st.f_bavail * st.f_frsize
        if free < 2 * frame_bytes + self.RESERVE_BYTES:
            raise OSError(errno.ENOSPC, f"no space left on the device ({free / 1024:.0f} KiB free)", str(out))

    def close_outputs(self, writer, handle, partial: Path, final: Path) -> None:
        for close in (writer.close, handle.close):
            try:
                close()
            except (OSError, RuntimeError) as exc:
                self.disk = self.disk or exc
        try:
            os.replace(partial, final)
        except OSError as exc:
            self.disk = self.disk or exc

    def log_lines(self, n_frames: int) -> list[str]:
        lines = []
        if self.interrupted:
            lines.append(f"INTERRUPTED at frame {self.frame} (signal or Ctrl-C); {n_frames} frames kept")
        if self.disk is not None:
            lines.append(f"STOPPED at frame {self.frame}: writing failed ({_os_reason(self.disk)}); "
                         f"{n_frames} frames kept")
        return lines

    def write_log(self, path: Path, lines: list[str]) -> None:
        try:
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        except OSError as exc:  # no room even for the log: the error message says what was kept
            self.disk = self.disk or exc


def run_scenario(scenario: Scenario, out, force: bool = False, progress: bool = False) -> Path:
    """Build a :class:`Simulation` for ``scenario`` and write its run folder to ``out``."""
    return Simulation(scenario).run(out, force=force, progress=progress)
