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
    return [v.decode() if isinstance(v, bytes) else str(v) for v in values]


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
        try:
            self._file = h5py.File(path, "r", swmr=False, locking=False)
        except OSError as exc:
            raise InputError(f"trajectory: {path} is not a readable HDF5 file ({exc})") from None
        f = self._file
        for name in ("frames/time", "frames/positions", "particles/spheroid"):
            if name not in f:
                f.close()
                raise InputError(f"trajectory: {path} lacks /{name}; not a spherofuse trajectory")
        self.path = path
        # Positions may hold one more frame than time if the writer was killed mid-frame: time is
        # written last, so its length is the number of complete frames.
        self.n_frames = int(min(f["frames/time"].shape[0], f["frames/positions"].shape[0]))
        self.attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        if "units" in self.attrs:
            try:
                self.attrs["units"] = json.loads(self.attrs["units"])
            except (TypeError, json.JSONDecodeError):
                self.attrs["units"] = {"system": "simulation"}
        p = f["particles"]
        self.spheroid = p["spheroid"][...].astype(np.int64)
        self.mass = p["mass"][...] if "mass" in p else np.ones(len(self.spheroid))
        self.support_radius = p["support_radius"][...] if "support_radius" in p else np.zeros(len(self.spheroid))
        self.rest_position = p["rest_position"][...] if "rest_position" in p else None
        s = f["spheroids"] if "spheroids" in f else {}
        n_sph = int(self.spheroid.max()) + 1 if len(self.spheroid) else 0
        self.spheroids = {
            "centre": s["centre"][...] if "centre" in s else np.zeros((n_sph, 3)),
            "radius": s["radius"][...] if "radius" in s else np.zeros(n_sph),
            "material": _decode(s["material"][...]) if "material" in s else [""] * n_sph,
            "model": _decode(s["model"][...]) if "model" in s else [""] * n_sph,
            "first": s["first"][...] if "first" in s else np.zeros(n_sph, int),
            "last": s["last"][...] if "last" in s else np.zeros(n_sph, int),
        }
        self.field_names = sorted(
            k for k in f["frames"].keys() if k not in ("time", "positions", "velocities")
        )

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

    def positions(self, frame: int) -> np.ndarray:
        return self._file["frames/positions"][self._check(frame)].astype(np.float64)

    def velocities(self, frame: int) -> np.ndarray:
        return self._file["frames/velocities"][self._check(frame)].astype(np.float64)

    def field(self, name: str, frame: int) -> np.ndarray:
        if name not in self.field_names:
            raise InputError(f"field: {name!r} is not in the trajectory; available: {', '.join(self.field_names)}")
        return self._file[f"frames/{name}"][self._check(frame)].astype(np.float64)

    def links(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Adhesion links present at ``frame``: (pairs (L, 2), rest_length (L,))."""
        frame = self._check(frame)
        f = self._file
        if "links/frame_offset" not in f or f["links/frame_offset"].shape[0] <= frame + 1:
            return np.zeros((0, 2), np.int64), np.zeros(0)
        a, b = f["links/frame_offset"][frame : frame + 2]
        return f["links/pairs"][a:b].astype(np.int64), f["links/rest_length"][a:b].astype(np.float64)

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
            if len(sel) == self.n_frames:
                return ds[: self.n_frames].astype(np.float64)
            return np.stack([ds[int(i)] for i in sel]).astype(np.float64)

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
        f.flush()

    def append(self, time: float, positions, velocities, fields: dict | None = None,
               link_pairs=None, link_rest_length=None) -> None:
        """Write one frame and flush it to disk (time last, so a partial frame is never counted)."""
        f = self._file
        i = self.n_frames
        fr = f["frames"]
        for name, data in (("positions", positions), ("velocities", velocities)):
            ds = fr[name]
            ds.resize(i + 1, axis=0)
            ds[i] = data
        for name in self.fields:
            ds = fr[name]
            ds.resize(i + 1, axis=0)
            ds[i] = (fields or {})[name]
        lk = f["links"]
        pairs = np.zeros((0, 2), np.int64) if link_pairs is None else np.asarray(link_pairs, np.int64)
        rest = np.zeros(0) if link_rest_length is None else np.asarray(link_rest_length, np.float64)
        off = lk["frame_offset"]
        start = int(off[i])
        if len(pairs):
            lk["pairs"].resize(start + len(pairs), axis=0)
            lk["pairs"][start:] = pairs
            lk["rest_length"].resize(start + len(pairs), axis=0)
            lk["rest_length"][start:] = rest
        off.resize(i + 2, axis=0)
        off[i + 1] = start + len(pairs)
        t = fr["time"]
        t.resize(i + 1, axis=0)
        t[i] = time
        self.n_frames = i + 1
        f.flush()

    def close(self):
        if self._file.id.valid:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
