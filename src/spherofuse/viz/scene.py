"""What the renderers show: a run folder's frames, fields, meshes, colours and camera presets.

Everything here reads run folders through :mod:`spherofuse.io` only; nothing imports the solver.

The colour conventions follow the paper (§3, figure 7: "the spheroid surfaces have been extracted and shown
with different colours (red and green)"): spheroid 0 is red, spheroid 1 green, further spheroids take the
next colours of :data:`SPHEROID_COLOURS`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

#: Per-spheroid colours (sRGB in 0..1): the paper's red and green first, then a qualitative palette.
SPHEROID_COLOURS = np.array(
    [
        (0.84, 0.15, 0.16),  # red (paper)
        (0.17, 0.63, 0.17),  # green (paper)
        (0.12, 0.47, 0.71),  # blue
        (1.00, 0.50, 0.05),  # orange
        (0.58, 0.40, 0.74),  # purple
        (0.09, 0.75, 0.81),  # cyan
        (0.74, 0.74, 0.13),  # olive
        (0.89, 0.47, 0.76),  # pink
        (0.55, 0.34, 0.29),  # brown
        (0.50, 0.50, 0.50),  # grey
    ]
)

#: Fields every renderer knows.  ``spheroid`` colours by spheroid; ``velocity`` is |v| computed from the
#: stored velocities; the others are optional ``/frames/<name>`` datasets of the trajectory.
KNOWN_FIELDS = ("spheroid", "velocity", "density", "stress_norm", "plastic_strain", "volume_ratio",
                "tissue_stress")

#: Colour maps offered by ``render``, ``view`` and ``report`` (sampled from matplotlib into 256-entry tables).
COLORMAPS = ("viridis", "plasma", "inferno", "magma", "cividis", "turbo", "coolwarm")

#: Camera presets: azimuth and elevation (degrees) of the eye as seen from the construct's centre.
#: ``side`` looks along +y (x to the right, z up), ``top`` down the z axis, ``front`` along -x.
CAMERA_PRESETS = {
    "side": (-90.0, 0.0),
    "top": (-90.0, 90.0),
    "front": (0.0, 0.0),
    "oblique": (-60.0, 25.0),
    "orbit": (-90.0, 20.0),  # the azimuth turns one full revolution over the frames rendered
}

SHOW_CHOICES = ("auto", "particles", "surfaces", "both")

_CONSTRUCT_RE = re.compile(r"^construct_(\d+)\.ply$")
_SPHEROID_RE = re.compile(r"^spheroid(\d+)_(\d+)\.ply$")


def spheroid_colours(n: int, centres=None, radii=None) -> np.ndarray:
    """Colours (n, 3) for ``n`` spheroids: the paper's red and green, then a palette.

    Up to ten spheroids take the palette in order.  Past ten, given the spheroids' (initial) ``centres`` and
    ``radii``, neighbours (centres closer than 1.25 times the sum of their radii) never share a colour: each
    spheroid takes the first palette colour that no earlier neighbour has (a sheet or a ring has at most six
    neighbours, so ten colours always suffice); without them the palette is cycled.
    """
    k = len(SPHEROID_COLOURS)
    if n <= k or centres is None or radii is None:
        return SPHEROID_COLOURS[np.arange(n) % k].copy()
    c = np.asarray(centres, np.float64).reshape(n, 3)
    r = np.asarray(radii, np.float64).reshape(n)
    d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=2)
    near = d < 1.25 * (r[:, None] + r[None, :])
    colour = np.zeros(n, np.int64)
    for i in range(n):
        taken = {int(colour[j]) for j in range(i) if near[i, j]}
        free = [q for q in range(k) if q not in taken]
        colour[i] = free[0] if free else i % k
    return SPHEROID_COLOURS[colour].copy()


def colormap_table(name: str, n: int = 256) -> np.ndarray:
    """A (n, 3) float table of the colour map ``name`` (one of :data:`COLORMAPS`)."""
    check_choice("cmap", name, COLORMAPS)
    import matplotlib

    cmap = matplotlib.colormaps[name]
    return np.asarray(cmap(np.linspace(0.0, 1.0, n))[:, :3], dtype=np.float64)


def check_choice(what: str, value: str, allowed) -> str:
    """Raise a one-line :class:`InputError` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise InputError(f"{what}: unknown value {value!r}; allowed: {', '.join(allowed)}")
    return value


def parse_frames(spec: str | None, n_frames: int) -> np.ndarray:
    """Frame indices from a ``START:STOP:STEP`` slice, a single index or a comma-separated list.

    ``None`` selects every frame.  Negative indices count from the end, as in Python.
    """
    if spec is None or spec == "":
        return np.arange(n_frames)
    try:
        if ":" in spec:
            parts = [int(p) if p.strip() else None for p in spec.split(":")]
            if len(parts) > 3:
                raise ValueError(spec)
            idx = np.arange(n_frames)[slice(*parts)]
        else:
            idx = np.array([int(p) for p in spec.split(",")], dtype=np.int64)
    except ValueError:
        raise InputError(f"frames: {spec[:40]!r} is not START:STOP:STEP, an index or a comma list") from None
    if ":" not in spec:
        idx = np.where(idx < 0, idx + n_frames, idx)
        if np.any((idx < 0) | (idx >= n_frames)):
            raise InputError(f"frames: {spec[:40]!r} names frames outside 0..{n_frames - 1}")
    if len(idx) == 0:
        raise InputError(f"frames: {spec[:40]!r} selects no frame of the {n_frames} held")
    return np.asarray(idx, dtype=np.int64)


@dataclass
class MeshSet:
    """The meshes of one frame: the construct's and/or one per spheroid (paths)."""

    construct: Path | None
    spheroids: dict


def find_meshes(run_dir: Path) -> dict[int, MeshSet]:
    """Scan ``RUN_DIR/surfaces`` for ``construct_{frame:05d}.ply`` and ``spheroid{s}_{frame:05d}.ply``."""
    out: dict[int, MeshSet] = {}
    folder = Path(run_dir) / "surfaces"
    if not folder.is_dir():
        return out
    for p in sorted(folder.iterdir()):
        m = _CONSTRUCT_RE.match(p.name)
        if m:
            out.setdefault(int(m.group(1)), MeshSet(None, {})).construct = p
            continue
        m = _SPHEROID_RE.match(p.name)
        if m:
            out.setdefault(int(m.group(2)), MeshSet(None, {})).spheroids[int(m.group(1))] = p
    return out


def load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a PLY (or any trimesh-readable) mesh: vertices (V, 3), faces (T, 3) int, vertex normals (V, 3).

    The binary triangle PLY that ``spherofuse mesh`` writes is read straight into numpy (a frame of a video
    reads one per frame); other files go through trimesh.  Vertex normals are trimesh's either way: face
    normals weighted by the corner angles (Thürrner & Wüthrich 1998), unit length.
    """
    fast = _read_triangle_ply(path)
    if fast is not None:
        v, f = fast
        if len(f) == 0:
            return v, f, np.zeros_like(v)
        return v, f, _vertex_normals(v, f)
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for a bad file
        raise InputError(f"surfaces: {path} is not a readable mesh ({exc})") from None
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if len(f) == 0:
        return v, f.reshape(0, 3), np.zeros_like(v)
    n = np.asarray(mesh.vertex_normals, dtype=np.float64)
    return v, f, n


_PLY_BODY = [
    "property float x",
    "property float y",
    "property float z",
    None,  # element face N
    "property list uchar int vertex_indices",
    "end_header",
]


def _read_triangle_ply(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices and faces of a binary little-endian PLY laid out as ``surface.writers.write_ply`` writes it.

    None when the file is laid out otherwise (another writer's PLY, ASCII, extra properties, polygons that are
    not triangles, a short file): the caller reads it with trimesh then.
    """
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError:
        return None
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\nformat binary_little_endian 1.0\n") or end < 0:
        return None
    lines = [ln for ln in data[:end + len("end_header")].decode("ascii", "replace").split("\n")
             if not ln.startswith("comment")]
    try:
        if not lines[2].startswith("element vertex ") or len(lines) != 3 + len(_PLY_BODY):
            return None
        nv = int(lines[2].split()[2])
        if not lines[6].startswith("element face "):
            return None
        nf = int(lines[6].split()[2])
    except (IndexError, ValueError):
        return None
    if any(want is not None and got != want for got, want in zip(lines[3:], _PLY_BODY, strict=True)):
        return None
    body = data[end + len("end_header\n"):]
    if nv < 0 or nf < 0 or len(body) != 12 * nv + 13 * nf:
        return None
    v = np.frombuffer(body, dtype="<f4", count=3 * nv).reshape(nv, 3).astype(np.float64)
    rec = np.frombuffer(body, dtype=[("n", "u1"), ("idx", "<i4", (3,))], count=nf, offset=12 * nv)
    if nf and (np.any(rec["n"] != 3) or rec["idx"].min() < 0 or rec["idx"].max() >= nv):
        return None
    return v, rec["idx"].astype(np.int64)


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Unit vertex normals as trimesh computes them: unit face normals weighted by each corner's angle."""
    tri = v[f]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    fn = np.cross(e1, e2)
    length = np.sqrt((fn * fn).sum(axis=1))
    ok = length > 0  # trimesh leaves degenerate faces out
    fn = fn[ok] / length[ok, None]
    tri, fk = tri[ok], f[ok]
    # corner angles from unit edge vectors (trimesh.triangles.angles)
    u = [tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], tri[:, 2] - tri[:, 1]]
    u = [e / np.maximum(np.sqrt((e * e).sum(axis=1)), 1e-300)[:, None] for e in u]
    a0 = np.arccos(np.clip((u[0] * u[1]).sum(axis=1), -1, 1))
    a1 = np.arccos(np.clip((-u[0] * u[2]).sum(axis=1), -1, 1))
    ang = np.column_stack([a0, a1, np.pi - a0 - a1])
    ang[(ang < 1e-8).any(axis=1)] = 0.0  # a degenerate corner: trimesh zeroes the face's weights
    if not ang.all():  # thin faces: weight equally where a vertex would get no weight at all
        weight = np.bincount(fk.ravel(), weights=ang.ravel(), minlength=len(v))
        ang = np.where(weight[fk] > 0.0, ang, 1.0)
    out = np.zeros_like(v)
    for k in range(3):
        for c in range(3):
            out[:, c] += np.bincount(fk[:, k], weights=ang[:, k] * fn[:, c], minlength=len(v))
    norm = np.sqrt((out * out).sum(axis=1))
    good = norm > 0
    out[good] /= norm[good, None]
    return out


class RunData:
    """A run folder opened for viewing: trajectory frames, fields, units, meshes, scenario and tables.

    Parameters
    ----------
    run_dir : folder written by ``spherofuse run`` (holds ``trajectory.h5``)
    trajectory : read this trajectory file instead of ``RUN_DIR/trajectory.h5`` (a live snapshot of it)

    Raises
    ------
    InputError
        If the folder or its trajectory is missing, unreadable, or holds no frames.
    """

    def __init__(self, run_dir, trajectory=None):
        from ..io import TrajectoryReader

        run_dir = Path(run_dir)
        if not run_dir.is_dir():
            raise InputError(f"RUN_DIR: {run_dir} is not a folder")
        if not (run_dir / "trajectory.h5").exists():
            raise InputError(
                f"RUN_DIR: {run_dir} holds no trajectory.h5; give a folder written by `spherofuse run`"
            )
        self.run_dir = run_dir
        self.reader = TrajectoryReader(Path(trajectory) if trajectory is not None else run_dir)
        if self.reader.n_frames == 0:
            self.reader.close()
            raise InputError(f"RUN_DIR: {run_dir}/trajectory.h5 holds no frames yet; nothing to show")
        self.n_frames = self.reader.n_frames
        self.spheroid = self.reader.spheroid
        self.n_spheroids = int(
            max(
                len(self.reader.spheroids["radius"]),
                int(self.spheroid.max()) + 1 if len(self.spheroid) else 0,
            )
        )
        self.time = self.reader.time()
        self.meshes = find_meshes(run_dir)
        self._cache: dict[tuple[str, int], np.ndarray] = {}

    def spheroid_geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """Initial centres (n, 3) and radii (n,) of the spheroids: the stored ones, else from frame 0."""
        x0 = self.positions(0)
        centres = np.zeros((self.n_spheroids, 3))
        radii = np.zeros(self.n_spheroids)
        stored_r = np.asarray(self.reader.spheroids["radius"], np.float64)
        for s in range(self.n_spheroids):
            pts = x0[self.spheroid == s]
            if len(pts):
                centres[s] = pts.mean(axis=0)
                radii[s] = np.sqrt(5.0 / 3.0 * np.mean(np.sum((pts - centres[s]) ** 2, axis=1)))
            if s < len(stored_r) and stored_r[s] > 0:
                radii[s] = stored_r[s]
        return centres, radii

    # ----------------------------------------------------------------- fields
    @property
    def field_names(self) -> list[str]:
        """Fields this run can be coloured by: ``spheroid``, ``velocity`` and the stored per-frame fields."""
        stored = [n for n in self.reader.field_names if n not in ("spheroid", "velocity")]
        return ["spheroid", "velocity"] + stored

    def check_field(self, name: str) -> str:
        if name in self.field_names:
            return name
        if name in KNOWN_FIELDS:
            raise InputError(
                f"field: {name!r} is not stored in this run's trajectory; fields available: "
                f"{', '.join(self.field_names)}"
            )
        raise InputError(f"field: unknown field {name!r}; allowed: {', '.join(self.field_names)}")

    def positions(self, frame: int) -> np.ndarray:
        return self.reader.positions(int(frame))

    def field(self, name: str, frame: int) -> np.ndarray:
        """Per-particle values (N,) of ``name`` at ``frame`` (spheroid ids as floats for ``spheroid``)."""
        if name == "spheroid":
            return self.spheroid.astype(np.float64)
        if name == "velocity":
            if "frames/velocities" not in self.reader._file:
                return np.zeros(len(self.spheroid))
            return np.linalg.norm(self.reader.velocities(int(frame)), axis=1)
        return self.reader.field(name, int(frame))

    def field_range(
        self, name: str, frames=None, lo_pct: float = 1.0, hi_pct: float = 99.0
    ) -> tuple[float, float]:
        """A colour range for ``name`` over ``frames`` (1st-99th percentile, robust to outliers)."""
        if frames is None:
            frames = np.arange(self.n_frames)
        frames = np.asarray(frames)
        if len(frames) > 64:
            frames = frames[np.linspace(0, len(frames) - 1, 64).round().astype(int)]
        vals = np.concatenate([self.field(name, int(f)) for f in frames])
        vals = vals[np.isfinite(vals)]
        if len(vals) == 0:
            return 0.0, 1.0
        lo, hi = np.percentile(vals, [lo_pct, hi_pct])
        if not hi > lo:
            lo, hi = float(vals.min()), float(vals.max())
        if not hi > lo:
            hi = lo + (abs(lo) * 1e-3 if lo else 1.0)
        return float(lo), float(hi)

    # ------------------------------------------------------------------ units
    @property
    def units(self) -> dict:
        return self.reader.units

    @property
    def physical(self) -> bool:
        u = self.units
        return u.get("system") == "physical" and float(u.get("length_um", 0) or 0) > 0

    def time_label(self, frame: int) -> str:
        t = float(self.time[int(frame)])
        u = self.units
        if u.get("system") == "physical" and float(u.get("time_h", 0) or 0) > 0:
            th = t * float(u["time_h"])
            return f"t = {th:.2f} h" if th < 100 else f"t = {th:.1f} h"
        return f"t = {t:.3g}"

    def length_unit(self) -> tuple[float, str]:
        """(factor, unit) turning simulation lengths into the shown unit: µm if physical, else sim. units."""
        if self.physical:
            return float(self.units["length_um"]), "µm"
        return 1.0, "sim. units"

    # -------------------------------------------------------------- particles
    def particle_radius(self) -> float:
        """Display radius of a particle: half the median nearest-neighbour distance in the first frame."""
        from scipy.spatial import cKDTree

        x = self.positions(0)
        if len(x) < 2:
            return 0.1
        d, _ = cKDTree(x).query(x, k=2)
        r = 0.5 * float(np.median(d[:, 1]))
        return r if r > 0 else 0.1

    def bounds(self, frames) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo, hi) of the particles over a sample of ``frames`` (and their meshes)."""
        frames = np.asarray(frames)
        if len(frames) > 48:
            frames = frames[np.linspace(0, len(frames) - 1, 48).round().astype(int)]
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for f in frames:
            x = self.positions(int(f))
            x = x[np.all(np.isfinite(x), axis=1)]
            if len(x):
                lo = np.minimum(lo, x.min(axis=0))
                hi = np.maximum(hi, x.max(axis=0))
        if not np.all(np.isfinite(lo)):
            lo, hi = -np.ones(3), np.ones(3)
        return lo, hi

    def close(self):
        self.reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ------------------------------------------------------------------ cameras
@dataclass
class Camera:
    """An orthographic camera: centre of view, unit right/up/back vectors, pixels per world unit."""

    centre: np.ndarray
    right: np.ndarray
    up: np.ndarray
    back: np.ndarray  # from the scene toward the eye
    scale: float  # pixels per simulation length unit

    def to_camera(self, x: np.ndarray) -> np.ndarray:
        """World points (n, 3) -> camera coordinates (x right, y up, z toward the eye)."""
        d = np.asarray(x, dtype=np.float64) - self.centre
        return np.stack([d @ self.right, d @ self.up, d @ self.back], axis=-1)

    def rotate_normals(self, n: np.ndarray) -> np.ndarray:
        n = np.asarray(n, dtype=np.float64)
        return np.stack([n @ self.right, n @ self.up, n @ self.back], axis=-1)


def camera_basis(azimuth_deg: float, elevation_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right, up and back unit vectors for an eye at (azimuth, elevation) around the z axis (z is up)."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    back = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    world_up = np.array([0.0, 0.0, 1.0])
    if abs(back @ world_up) > 0.999:
        # looking straight down (or up): screen-up is the horizontal direction away from the eye's azimuth
        world_up = np.array([-math.cos(az), -math.sin(az), 0.0]) * (1.0 if back[2] > 0 else -1.0)
    right = np.cross(world_up, back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    return right, up / np.linalg.norm(up), back


def preset_angles(preset: str, k: int, n: int) -> tuple[float, float]:
    """(azimuth, elevation) of ``preset`` for the k-th of n rendered frames (only ``orbit`` moves)."""
    check_choice("camera", preset, tuple(CAMERA_PRESETS))
    az, el = CAMERA_PRESETS[preset]
    if preset == "orbit":
        az = az + 360.0 * (k / max(n, 1))
    return az, el


def fit_scale(
    lo: np.ndarray, hi: np.ndarray, margin_world: float, width: int, height: int, angles, fill: float = 0.86
) -> tuple[np.ndarray, float]:
    """Centre and pixels per unit so the box [lo, hi] plus ``margin_world`` fits all views ``angles``."""
    centre = 0.5 * (lo + hi)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    corners = corners - centre
    scale = np.inf
    for az, el in angles:
        r, u, _ = camera_basis(az, el)
        ex = 2 * (np.abs(corners @ r).max() + margin_world)
        ey = 2 * (np.abs(corners @ u).max() + margin_world)
        scale = min(scale, fill * width / max(ex, 1e-12), fill * height / max(ey, 1e-12))
    return centre, float(scale)


def nice_length(target: float) -> float:
    """The 1-2-5 number nearest below ``target`` (for scale bars)."""
    if not target > 0:
        return 1.0
    e = math.floor(math.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10**e <= target:
            return m * 10**e
    return 10**e
