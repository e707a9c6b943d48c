"""Resource limits of a scenario, checked when it is resolved (so ``spherofuse check`` refuses it too).

Nothing a scenario asks for may exhaust the machine or run for ever: particle and spheroid counts are bounded
by the memory they need (the message gives the estimate), the number of frames and steps by the trajectory's
size on disk and a sane run time, lengths by what float64 arithmetic resolves, the seed by 64 bits.  The
bounds sit far above any real study: the paper's spheroids have about 100 particles and its runs a few
hundred frames.

:func:`check_layout` runs on a ``[layout]`` table before it is expanded (a line of 10⁹ spheroids must not
be generated to be refused), :func:`check_scenario` on the resolved scenario.
"""

from __future__ import annotations

import math
import os

from .errors import InputError

#: Bytes of memory one particle needs while a run steps (state, rest neighbourhoods and MLS moments, pair
#: lists, fields); measured at about 1.6 kB on doublets of 1,000-8,000 particles, rounded up for headroom.
BYTES_PER_PARTICLE = 4096
#: Most particles of one run, whatever the memory (neighbour indices and kernels stay well inside int32/64).
MAX_PARTICLES = 50_000_000
#: Most spheroids of one scenario or layout (pair lists of spheroids, metrics columns, layout generation).
MAX_SPHEROIDS = 10_000
#: Most output frames of one run, and most integration steps in all (frames x steps_per_frame).
MAX_FRAMES = 10_000_000
MAX_STEPS = 10_000_000_000
#: solver.dt = "auto" takes this fraction of the smallest stable step of the active terms (here, not in the
#: simulation, because the scenario's checks of a step limit use it too)
DT_SAFETY = 0.5
#: the step of solver.dt = "auto" when no active term limits it, and the unit of its frame time
#: steps_per_frame x DT_UNLIMITED (the paper's step, §2.3)
DT_UNLIMITED = 0.01


def nominal_frame_time(solver: dict) -> float:
    """Simulated time between two output frames of a resolved ``[solver]`` table: steps_per_frame x dt, with the
    paper's step :data:`DT_UNLIMITED` for dt = "auto" (a term may set another, e.g. the tissue model)."""
    return solver["steps_per_frame"] * (DT_UNLIMITED if solver["dt"] == "auto" else float(solver["dt"]))


#: Most steps a run with solver.dt = "auto" may resolve to: each step costs about 1.5 ms of Python whatever the
#: particle count, so 10^8 steps are two days at the least (real runs take 10^3-10^6; a Lennard-Jones sigma of
#: 1e-9 asked for 10^9-10^12)
MAX_AUTO_STEPS = 10**8
#: Most particle-steps of one run: about four months at 10⁷ particle-steps per second.
MAX_PARTICLE_STEPS = 10**14
#: Largest trajectory a run may write (bytes, uncompressed upper bound).
MAX_TRAJECTORY_BYTES = 2 * 1024**4
#: Radii and coordinates (simulation lengths) float64 kernels resolve: squared distances neither overflow nor
#: underflow, and a particle spacing stays far above the rounding of a coordinate.
MIN_LENGTH, MAX_LENGTH = 1e-6, 1e6
MAX_COORDINATE = 1e9
#: Seeds are 64-bit unsigned integers (NumPy's generators accept more, the trajectory's attributes do not).
MAX_SEED = 2**64 - 1


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable on Linux, else physical memory)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 1024**3


def _size(n: float) -> str:
    for unit, scale in (("TiB", 1024**4), ("GiB", 1024**3), ("MiB", 1024**2)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 1024:.3g} KiB"


def _num(v: int | float) -> str:
    """A number for a message, short whatever its size (integers of any length included)."""
    if isinstance(v, int) and abs(v) >= 10**15:
        return f"about 10^{len(str(abs(v))) - 1}"
    return f"{v:,}" if isinstance(v, int) else f"{v:.4g}"


def _count(path: str, value, most: int, what: str) -> None:
    if isinstance(value, int) and not isinstance(value, bool) and value > most:
        raise InputError(f"{path}: got {_num(value)}; allowed at most {most:,} {what}")


def check_layout(lay: dict) -> None:
    """Refuse a resolved ``[layout]`` table whose expansion would be too large (before generating it)."""
    count = lay.get("count", 1)
    n_layers = lay.get("layers", 1)
    _count("layout.count", count, MAX_SPHEROIDS, "spheroids")
    _count("layout.layers", n_layers, MAX_SPHEROIDS, "layers")
    if isinstance(count, int) and isinstance(n_layers, int) and count * n_layers > MAX_SPHEROIDS:
        raise InputError(f"layout.layers: {n_layers} layers of {count} spheroids make {count * n_layers:,}; "
                         f"allowed at most {MAX_SPHEROIDS:,} spheroids")
    _count("layout.particles", lay.get("particles"), MAX_PARTICLES, "particles per spheroid")
    for key in ("radius", "radius2", "gap", "distance", "extent"):
        v = lay.get(key)
        if isinstance(v, float) and v != 0.0 and not MIN_LENGTH <= v <= MAX_LENGTH:
            raise InputError(f"layout.{key}: got {v:g}; allowed lengths in [{MIN_LENGTH:g}, {MAX_LENGTH:g}] "
                             "(simulation units: rescale with [units] length_um)")
    for v in lay.get("centre", ()):
        if abs(v) > MAX_COORDINATE:
            raise InputError(f"layout.centre: got {v:g}; allowed coordinates within ±{MAX_COORDINATE:g}")


def check_scenario(sc: dict, memory: int | None = None) -> None:
    """Refuse a resolved scenario dict that would exhaust memory, disk or time (messages give estimates).

    ``memory``: bytes available (default: what the machine has available now).
    """
    if sc["seed"] > MAX_SEED:
        raise InputError(f"seed: got {_num(sc['seed'])}; allowed an integer in [0, 2^64 - 1]")
    fields = sc["solver"]["fields"]
    dup = sorted({f for f in fields if fields.count(f) > 1})
    if dup:
        raise InputError(f"solver.fields: {', '.join(repr(d) for d in dup)} listed more than once; list each "
                         "field once")
    spheroids = sc["spheroids"]
    if len(spheroids) > MAX_SPHEROIDS:
        raise InputError(f"spheroids: {len(spheroids):,} spheroids; allowed at most {MAX_SPHEROIDS:,}")
    for i, s in enumerate(spheroids):
        r = s["radius"]
        if not MIN_LENGTH <= r <= MAX_LENGTH:
            raise InputError(f"spheroids.{i}.radius: got {r:g}; allowed lengths in [{MIN_LENGTH:g}, "
                             f"{MAX_LENGTH:g}] (simulation units: rescale with [units] length_um)")
        if any(abs(c) > MAX_COORDINATE for c in s["centre"]):
            raise InputError(f"spheroids.{i}.centre: got {s['centre']}; allowed coordinates within "
                             f"±{MAX_COORDINATE:g}")
        _count(f"spheroids.{i}.particles", s["particles"], MAX_PARTICLES, "particles")
    n = sum(s["particles"] for s in spheroids)
    need = n * BYTES_PER_PARTICLE
    have = available_memory() if memory is None else memory
    if n > MAX_PARTICLES or need > have:
        most = min(MAX_PARTICLES, have // BYTES_PER_PARTICLE)
        raise InputError(f"spheroids: {n:,} particles in all need about {_size(need)} of memory to run "
                         f"(~{BYTES_PER_PARTICLE // 1024} KiB each) but {_size(have)} is available; allowed at "
                         f"most about {most:,} particles here")
    solver = sc["solver"]
    frames, per = solver["frames"], solver["steps_per_frame"]
    if frames > MAX_FRAMES:
        raise InputError(f"solver.frames: got {_num(frames)}; allowed at most {MAX_FRAMES:,} output frames")
    _count("solver.steps_per_frame", per, MAX_STEPS, "steps per frame")
    steps = frames * per
    if steps > MAX_STEPS:
        raise InputError(f"solver.steps_per_frame: {frames:,} frames x {per:,} steps make {steps:.3g} steps; "
                         f"allowed at most {MAX_STEPS:.3g}")
    if n * steps > MAX_PARTICLE_STEPS:
        days = n * steps / 1e7 / 86400
        raise InputError(f"solver.frames: {n:,} particles x {steps:.3g} steps make {n * steps:.3g} particle-"
                         f"steps (about {days:,.0f} days at 10^7 per second); allowed at most "
                         f"{MAX_PARTICLE_STEPS:.0e}")
    per_value = 4 if solver["precision"] == "float32" else 8
    traj = (frames + 1) * n * (6 + len(fields)) * per_value
    if traj > MAX_TRAJECTORY_BYTES:
        raise InputError(f"solver.frames: {frames:,} frames of {n:,} particles write a trajectory of up to "
                         f"{_size(traj)}; allowed at most {_size(MAX_TRAJECTORY_BYTES)} (fewer frames or fields)")
    if solver["dt"] != "auto" and not math.isfinite(solver["dt"] * steps):  # "auto": frames of 0.01 per step
        raise InputError(f"solver.dt: {solver['dt']:g} x {steps:.3g} steps is not a finite time")
