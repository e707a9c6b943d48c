"""The trajectory file (``trajectory.h5``): written by ``spherofuse run``, read by everything else.

Layout (format version 1; see ``docs/formats.md``)::

    /frames/time                 (F,)       simulated time of each output frame
    /frames/positions            (F, N, 3)  float32 by default (float64 on request)
    /frames/velocities           (F, N, 3)
    /frames/<field>              (F, N)     optional per-particle fields: density, stress_norm,
                                            plastic_strain, volume_ratio (det F)
    /particles/spheroid          (N,) int32 spheroid index of each particle
    /particles/mass              (N,)
    /particles/support_radius    (N,)
    /particles/rest_position     (N, 3)
    /spheroids/centre            (S, 3)     initial centre
    /spheroids/radius            (S,)
    /spheroids/material          (S,)       material name (UTF-8)
    /spheroids/model             (S,)       material model ("solid", "fluid")
    /spheroids/first, /last      (S,)       particle range [first, last)
    /links/frame_offset          (F + 1,)   adhesion links of frame f are rows offset[f]:offset[f+1]
    /links/pairs                 (L, 2)     particle indices of each link
    /links/rest_length           (L,)
    attributes: format_version, spherofuse_version, git_commit, seed, scenario_toml, units (JSON), created

The number of frames written so far is the length of ``/frames/time``; frames are flushed as they are
written, so a reader of a killed run sees every complete frame.  A reader never assumes the run finished.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from ..errors import InputError

FORMAT_VERSION = 1

#: a /frames dataset up to this size is read whole on first use (:meth:`TrajectoryReader._whole_dataset`)
WHOLE_READ_BYTES = 64 * 2**20


#: a frame whose particles span more than this many times the spheroids at the start is a blown-up run's, refused
#: as damaged: the analyses' grids over it would not fit in memory, and nothing in it is worth measuring
BLOWN_UP_SPAN = 1000.0


@dataclass
class Trajectory:
    """All (or selected) frames of a trajectory file, as arrays.

    Attributes
    ----------
    time : (F,) ndarray
    positions, velocities : (F, N, 3) ndarray
    fields : dict of name -> (F, N) ndarray
    spheroid : (N,) int ndarray
    mass, support_radius : (N,) ndarray
    rest_position : (N, 3) ndarray
    spheroids : dict with ``centre`` (S, 3), ``radius`` (S,), ``material`` (S,) list of str,
        ``model`` list of str, ``first``/``last`` (S,) int
    links : list of (pairs (L, 2) int, rest_length (L,)) per frame (empty lists if no links)
    attrs : dict of root attributes; ``units`` is decoded from JSON to a dict
    frames : (F,) int ndarray of the frame indices held
    """

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    fields: dict
    spheroid: np.ndarray
    mass: np.ndarray
    support_radius: np.ndarray
    rest_position: np.ndarray
    spheroids: dict
    links: list = field(default_factory=list)
    attrs: dict = field(default_factory=dict)
    frames: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return int(self.time.shape[0])

    @property
    def n_particles(self) -> int:
        return int(self.spheroid.shape[0])

    @property
    def n_spheroids(self) -> int:
        return int(len(self.spheroids["radius"]))

    @property
    def units(self) -> dict:
        return self.attrs.get("units", {"system": "simulation"})


def _decode(values) -> list[str]:
    return [v.decode(errors="replace") if isinstance(v, bytes) else str(v) for v in values]


def _reason(exc: BaseException) -> str:
    """The first line of an exception's text, short (HDF5 messages run over several lines)."""
    text = str(exc).strip().splitlines()
    return (text[0][:160] if text else type(exc).__name__) or type(exc).__name__


class TrajectoryReader:
    """Open a trajectory file and read frames one at a time (for files too large to load at once).

    Use as a context manager::

        with TrajectoryReader("run/trajectory.h5") as traj:
            for f in range(traj.n_frames):
                x = traj.positions(f)
    """

    def __init__(self, path: str | os.PathLike):
        path = Path(path)
        if path.is_dir():
            path = path / "trajectory.h5"
        if not path.exists():
            raise InputError(f"trajectory: {path} does not exist")
        from .files import input_file

        input_file(path, "trajectory")  # a FIFO or device would block or never end
        try:
            self._file = h5py.File(path, "r", swmr=False, locking=False)
        except OSError as exc:
            raise InputError(f"trajectory: {path} is not a readable HDF5 file ({_reason(exc)})") from None
        self.path = path
        self._whole = {}  # /frames datasets read whole on first use (_frame_data); False: read per frame
        try:
            self._validate()
        except InputError:
            self._file.close()
            raise
        except (OSError, KeyError, ValueError, TypeError, AttributeError) as exc:  # a damaged file
            self._file.close()
            raise InputError(f"trajectory: {path} is damaged ({_reason(exc)})") from None

    def _bad(self, what: str) -> InputError:
        return InputError(f"trajectory: {self.path} {what}")

    def _validate(self) -> None:
        """Read the per-particle tables and check every shape, type and range a reader relies on."""
        f = self._file
        for name in ("frames/time", "frames/positions", "particles/spheroid"):
            if name not in f or not isinstance(f[name], h5py.Dataset):
                raise self._bad(f"lacks /{name}; not a spherofuse trajectory")
        self.attrs = {k: (v.decode(errors="replace") if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        version = self.attrs.get("format_version", FORMAT_VERSION)
        if not isinstance(version, int | np.integer) or int(version) != FORMAT_VERSION:
            raise self._bad(f"has format_version {str(version)[:20]!r}; this spherofuse reads version "
                            f"{FORMAT_VERSION}")
        if "units" in self.attrs:
            try:
                self.attrs["units"] = json.loads(self.attrs["units"])
            except (TypeError, json.JSONDecodeError):
                self.attrs["units"] = {"system": "simulation"}
            if not isinstance(self.attrs["units"], dict):
                self.attrs["units"] = {"system": "simulation"}
        p = f["particles"]
        sph = p["spheroid"]
        if sph.ndim != 1 or sph.dtype.kind not in "iu":
            raise self._bad(f"/particles/spheroid has shape {sph.shape} of {sph.dtype}; expected (N,) integers")
        self.spheroid = sph[...].astype(np.int64)
        n = len(self.spheroid)
        fr = f["frames"]
        time, pos = fr["time"], fr["positions"]
        if time.ndim != 1 or time.dtype.kind != "f":
            raise self._bad(f"/frames/time has shape {time.shape} of {time.dtype}; expected (F,) floats")
        if pos.ndim != 3 or pos.shape[1:] != (n, 3) or pos.dtype.kind != "f":
            raise self._bad(f"/frames/positions has shape {pos.shape} of {pos.dtype}; expected (F, {n}, 3) floats")
        if time.shape[0] > pos.shape[0]:
            raise self._bad(f"/frames/time holds {time.shape[0]} times but /frames/positions only "
                            f"{pos.shape[0]} frames")
        # Positions may hold one more frame than time if the writer was killed mid-frame: time is
        # written last, so its length is the number of complete frames.
        self.n_frames = int(time.shape[0])
        for name, ds in fr.items():
            if name in ("time", "positions"):
                continue
            want = (n, 3) if name == "velocities" else (n,)
            if not isinstance(ds, h5py.Dataset) or ds.shape[1:] != want or ds.dtype.kind != "f" \
                    or ds.shape[0] < self.n_frames:
                raise self._bad(f"/frames/{name} has shape {getattr(ds, 'shape', '?')}; expected "
                                f"({self.n_frames}, {', '.join(map(str, want))}) floats")
        self.n_frames = _readable_frames([ds for ds in fr.values() if isinstance(ds, h5py.Dataset)], self.n_frames)
        times = time[: self.n_frames]
        if not np.all(np.isfinite(times)):
            raise self._bad("/frames/time holds NaN or infinite times")
        if np.any(np.diff(times) < 0):
            raise self._bad("/frames/time goes backwards")
        self.mass = self._per_particle(p, "mass", (n,), np.ones(n))
        self.support_radius = self._per_particle(p, "support_radius", (n,), np.zeros(n))
        self.rest_position = self._per_particle(p, "rest_position", (n, 3), None)
        s = f["spheroids"] if "spheroids" in f else {}
        n_rows = len(s["radius"]) if "radius" in s else None
        if n and (self.spheroid.min() < 0 or (n_rows is not None and self.spheroid.max() >= n_rows)):
            raise self._bad(f"/particles/spheroid holds ids {self.spheroid.min()}..{self.spheroid.max()} "
                            f"outside the {n_rows if n_rows is not None else 'stored'} spheroids")
        n_sph = n_rows if n_rows is not None else (int(self.spheroid.max()) + 1 if n else 0)
        if n_sph > 10_000_000:
            raise self._bad(f"names {n_sph} spheroids; not a spherofuse trajectory")

        def table(key, shape, default, decode=False):
            if key not in s:
                return default
            ds = s[key]
            if not isinstance(ds, h5py.Dataset) or ds.shape != shape:
                raise self._bad(f"/spheroids/{key} has shape {getattr(ds, 'shape', '?')}; expected {shape}")
            return _decode(ds[...]) if decode else ds[...]

        self.spheroids = {
            "centre": table("centre", (n_sph, 3), np.zeros((n_sph, 3))),
            "radius": table("radius", (n_sph,), np.zeros(n_sph)),
            "material": table("material", (n_sph,), [""] * n_sph, decode=True),
            "model": table("model", (n_sph,), [""] * n_sph, decode=True),
            "first": table("first", (n_sph,), np.zeros(n_sph, int)),
            "last": table("last", (n_sph,), np.zeros(n_sph, int)),
        }
        for key in ("centre", "radius"):
            v = np.asarray(self.spheroids[key])
            if v.dtype.kind not in "fiu" or not np.all(np.isfinite(v)):
                raise self._bad(f"/spheroids/{key} holds values that are not finite numbers")
        self.field_names = sorted(k for k in fr.keys() if k not in ("time", "positions", "velocities"))

    def _per_particle(self, group, name, shape, default):
        if name not in group:
            return default
        ds = group[name]
        if not isinstance(ds, h5py.Dataset) or ds.shape != shape or ds.dtype.kind not in "fiu":
            raise self._bad(f"/particles/{name} has shape {getattr(ds, 'shape', '?')}; expected {shape} numbers")
        values = ds[...].astype(np.float64)
        if not np.all(np.isfinite(values)):
            raise self._bad(f"/particles/{name} holds NaN or infinite values")
        return values

    @property
    def n_particles(self) -> int:
        return int(self.spheroid.shape[0])

    @property
    def units(self) -> dict:
        return self.attrs.get("units", {"system": "simulation"})

    def time(self) -> np.ndarray:
        return self._file["frames/time"][: self.n_frames].astype(np.float64)

    def _check(self, frame: int) -> int:
        if frame < 0:
            frame += self.n_frames
        if not 0 <= frame < self.n_frames:
            raise InputError(f"frame: {frame} is out of range; the trajectory holds {self.n_frames} frames")
        return frame

    def _whole_dataset(self, name: str):
        """All frames of ``/frames/<name>`` in memory when they fit in :data:`WHOLE_READ_BYTES`, else False.

        The analysis verbs read every frame of small runs one by one, and each read through h5py costs about a
        millisecond (the lookup, the selection): one read of the whole dataset replaces them.  A dataset that
        cannot be read whole (a damaged chunk) falls back to per-frame reads, so each frame still reads or fails
        on its own.
        """
        whole = self._whole.get(name)
        if whole is None:
            whole = False
            try:
                ds = self._file[f"frames/{name}"]
                if ds.size * ds.dtype.itemsize <= WHOLE_READ_BYTES:
                    whole = ds[: self.n_frames]
            except (OSError, KeyError, ValueError, TypeError):
                whole = False
            self._whole[name] = whole
        return whole

    def _frame_data(self, name: str, frame: int, finite: bool) -> np.ndarray:
        """One frame of ``/frames/<name>`` as float64; a damaged chunk or NaN/inf positions are one error."""
        frame = self._check(frame)
        try:
            whole = self._whole_dataset(name)
            if whole is not False:
                data = whole[frame].astype(np.float64)  # a copy: callers may change it
            else:
                data = self._file[f"frames/{name}"][frame].astype(np.float64)
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise self._bad(f"frame {frame} of /frames/{name} cannot be read ({_reason(exc)})") from None
        if finite and not np.all(np.isfinite(data)):
            raise self._bad(f"frame {frame} holds NaN or infinite {name}")
        return data

    def positions(self, frame: int) -> np.ndarray:
        x = self._frame_data("positions", frame, finite=True)
        ref = self._start_span()
        span = float(np.ptp(x, axis=0).max()) if len(x) else 0.0
        if ref > 0.0 and span > BLOWN_UP_SPAN * ref:  # grids over such a frame would not fit any memory
            raise self._bad(f"frame {frame}: its particles span {span:.3g} lengths, more than {BLOWN_UP_SPAN:g} x "
                            f"the {ref:.3g} of the spheroids at the start: the run blew up there; measure the "
                            "frames before it")
        return x

    def _start_span(self) -> float:
        """Largest extent of the spheroids as given (centres +- radii), 0 when the file has no radii."""
        if not hasattr(self, "_span0"):
            c = np.asarray(self.spheroids["centre"], float).reshape(-1, 3)
            r = np.asarray(self.spheroids["radius"], float).reshape(-1, 1)
            self._span0 = float(((c + r).max(axis=0) - (c - r).min(axis=0)).max()) if len(r) and r.max() > 0 \
                else 0.0
        return self._span0

    def velocities(self, frame: int) -> np.ndarray:
        return self._frame_data("velocities", frame, finite=False)

    def field(self, name: str, frame: int) -> np.ndarray:
        if name not in self.field_names:
            raise InputError(f"field: {name!r} is not in the trajectory; available: {', '.join(self.field_names)}")
        return self._frame_data(name, frame, finite=False)

    def links(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Adhesion links present at ``frame``: (pairs (L, 2), rest_length (L,))."""
        frame = self._check(frame)
        f = self._file
        if "links/frame_offset" not in f or f["links/frame_offset"].shape[0] <= frame + 1:
            return np.zeros((0, 2), np.int64), np.zeros(0)
        try:
            a, b = (int(v) for v in f["links/frame_offset"][frame : frame + 2])
            pairs = f["links/pairs"][a:b].astype(np.int64)
            rest = f["links/rest_length"][a:b].astype(np.float64)
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise self._bad(f"frame {frame} of /links cannot be read ({_reason(exc)})") from None
        if not 0 <= a <= b or len(pairs) != b - a or pairs.shape[1:] != (2,) or len(rest) != len(pairs) or (
                len(pairs) and (pairs.min() < 0 or pairs.max() >= self.n_particles)):
            raise self._bad(f"frame {frame} of /links is inconsistent (rows {a}:{b}, particle ids out of range)")
        return pairs, rest

    def load(self, frames=None) -> Trajectory:
        """Read the selected frames (all by default; a slice, or a list of indices) into a :class:`Trajectory`."""
        idx = np.arange(self.n_frames)
        if frames is not None:
            idx = idx[frames] if isinstance(frames, slice) else np.asarray(
                [self._check(int(i)) for i in np.atleast_1d(frames)], dtype=np.int64)
        f = self._file
        sel = np.asarray(idx)

        def read(name):
            ds = f[name]
            if len(sel) == 0:
                return np.zeros((0,) + ds.shape[1:])
            try:
                if len(sel) == self.n_frames:
                    out = ds[: self.n_frames].astype(np.float64)
                else:
                    out = np.stack([ds[int(i)] for i in sel]).astype(np.float64)
            except (OSError, ValueError, TypeError) as exc:
                raise self._bad(f"{name} cannot be read ({_reason(exc)})") from None
            if name == "frames/positions" and not np.all(np.isfinite(out)):
                bad = int(sel[np.flatnonzero(~np.isfinite(out).all(axis=(1, 2)))[0]])
                raise self._bad(f"frame {bad} holds NaN or infinite positions")
            return out

        fields = {name: read(f"frames/{name}") for name in self.field_names}
        return Trajectory(
            time=read("frames/time"),
            positions=read("frames/positions"),
            velocities=(read("frames/velocities") if "frames/velocities" in f
                        else np.zeros((len(sel), self.n_particles, 3))),
            fields=fields,
            spheroid=self.spheroid,
            mass=self.mass,
            support_radius=self.support_radius,
            rest_position=self.rest_position,
            spheroids=self.spheroids,
            links=[self.links(int(i)) for i in sel],
            attrs=self.attrs,
            frames=sel,
        )

    def close(self):
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _readable_frames(datasets: list, n: int) -> int:
    """The number of leading frames whose rows of every ``/frames`` dataset can be read (at most ``n``).

    A run killed while HDF5 was updating a dataset's chunk index can leave the last rows of that dataset
    pointing past the end of the file ("addr overflow"), although ``/frames/time`` counts their frame: those
    frames are not complete, so they are dropped from the end, like the frame that time does not count.
    A row that cannot be read before a readable last frame is damage, not a killed run's tail, and is reported
    when it is read.
    """
    def readable(k: int) -> bool:
        try:
            for ds in datasets:
                ds[k]
        except (OSError, ValueError):
            return False
        return True

    while n > 0 and not readable(n - 1):
        n -= 1
    return n


def load_trajectory(path: str | os.PathLike, frames=None) -> Trajectory:
    """Load a trajectory file (or the ``trajectory.h5`` of a run folder) into arrays.

    Parameters
    ----------
    path : path to ``trajectory.h5`` or to a run folder holding one
    frames : None (all), a slice, or a sequence of frame indices

    Raises
    ------
    InputError
        If the file is missing, unreadable or not a spherofuse trajectory.
    """
    with TrajectoryReader(path) as reader:
        return reader.load(frames)


class TrajectoryWriter:
    """Append frames to a new trajectory file, flushing each so a killed run leaves a readable file.

    Parameters
    ----------
    path : file to create (must not exist)
    spheroid, mass, support_radius : (N,) arrays
    rest_position : (N, 3) array
    spheroids : dict with centre, radius, material, model, first, last
    attrs : root attributes (``units`` may be a dict; it is stored as JSON)
    dtype : numpy dtype of the per-frame arrays (float32 by default)
    fields : names of optional per-frame per-particle fields
    """

    def __init__(self, path, *, spheroid, mass, support_radius, rest_position, spheroids, attrs,
                 dtype=np.float32, fields=(), compression="gzip"):
        n = int(len(spheroid))
        self.n = n
        self.dtype = np.dtype(dtype)
        self.fields = tuple(fields)
        # default (earliest) file format: no "open for write" status flag, so a killed run stays readable
        self._file = h5py.File(path, "w")
        f = self._file
        f.attrs["format_version"] = FORMAT_VERSION
        for key, value in attrs.items():
            if isinstance(value, dict):
                value = json.dumps(value, sort_keys=True)
            f.attrs[key] = value
        p = f.create_group("particles")
        p["spheroid"] = np.asarray(spheroid, np.int32)
        p["mass"] = np.asarray(mass, np.float64)
        p["support_radius"] = np.asarray(support_radius, np.float64)
        p["rest_position"] = np.asarray(rest_position, np.float64)
        s = f.create_group("spheroids")
        s["centre"] = np.asarray(spheroids["centre"], np.float64)
        s["radius"] = np.asarray(spheroids["radius"], np.float64)
        s["material"] = np.array([m.encode() for m in spheroids["material"]], dtype=h5py.string_dtype())
        s["model"] = np.array([m.encode() for m in spheroids["model"]], dtype=h5py.string_dtype())
        s["first"] = np.asarray(spheroids["first"], np.int64)
        s["last"] = np.asarray(spheroids["last"], np.int64)
        fr = f.create_group("frames")
        chunk3 = (1, n, 3)
        kw = {"compression": compression} if compression else {}
        fr.create_dataset("time", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
        fr.create_dataset("positions", shape=(0, n, 3), maxshape=(None, n, 3), dtype=self.dtype, chunks=chunk3, **kw)
        fr.create_dataset("velocities", shape=(0, n, 3), maxshape=(None, n, 3), dtype=self.dtype, chunks=chunk3, **kw)
        for name in self.fields:
            fr.create_dataset(name, shape=(0, n), maxshape=(None, n), dtype=self.dtype, chunks=(1, n), **kw)
        lk = f.create_group("links")
        lk.create_dataset("frame_offset", data=np.zeros(1, np.int64), maxshape=(None,), chunks=(1024,))
        lk.create_dataset("pairs", shape=(0, 2), maxshape=(None, 2), dtype=np.int64, chunks=(4096, 2))
        lk.create_dataset("rest_length", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(4096,))
        self.n_frames = 0
        # the datasets' handles and the links' end offset, kept: looking them up by name in every append cost more
        # than writing a small frame
        self._frames = {name: fr[name] for name in ("time", "positions", "velocities", *self.fields)}
        self._links = {name: lk[name] for name in ("frame_offset", "pairs", "rest_length")}
        self._links_end = 0
        f.flush()

    def append(self, time: float, positions, velocities, fields: dict | None = None,
               link_pairs=None, link_rest_length=None) -> None:
        """Write one frame and flush it to disk (time last, so a partial frame is never counted)."""
        i = self.n_frames
        fr = self._frames
        for name, data in (("positions", positions), ("velocities", velocities)):
            ds = fr[name]
            ds.resize(i + 1, axis=0)
            ds[i] = data
        for name in self.fields:
            ds = fr[name]
            ds.resize(i + 1, axis=0)
            ds[i] = (fields or {})[name]
        lk = self._links
        pairs = np.zeros((0, 2), np.int64) if link_pairs is None else np.asarray(link_pairs, np.int64)
        rest = np.zeros(0) if link_rest_length is None else np.asarray(link_rest_length, np.float64)
        start = self._links_end
        if len(pairs):
            lk["pairs"].resize(start + len(pairs), axis=0)
            lk["pairs"][start:] = pairs
            lk["rest_length"].resize(start + len(pairs), axis=0)
            lk["rest_length"][start:] = rest
        off = lk["frame_offset"]
        off.resize(i + 2, axis=0)
        off[i + 1] = start + len(pairs)
        self._links_end = start + len(pairs)
        t = fr["time"]
        t.resize(i + 1, axis=0)
        t[i] = time
        self.n_frames = i + 1
        self._file.flush()

    def close(self):
        if self._file.id.valid:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
