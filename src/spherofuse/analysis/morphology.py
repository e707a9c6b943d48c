"""Per-frame morphology of a run folder (``spherofuse analyze``): the paper's §4.7 measures in 3D and as a
microscope sees them.

For each frame: doublet length, width, contact (neck) length, sin^2(theta) (neck radius over current
spheroid radius, errata 9), fusion angle, aspect ratio and fusion class, both from the particles in 3D
(:mod:`.shape3d`) and from the silhouette of a projection along a view axis, rendered to an image and
measured by the code that measures microscope images (:func:`.image.measure_image`); the construct's
principal extents, volume, area, mean density.  With more than two spheroids the doublet measures are given
per touching pair (``pair_<i>_<j>_...``).  With physical units, lengths are also given in µm (``_um``),
areas in µm² (``_um2``), volumes in µm³ (``_um3``) and time in hours (``time_h``).
"""

from __future__ import annotations

import collections
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import interrupt
from ..errors import InputError
from .profile import DEFAULT_THRESHOLDS

#: Doublet measures: (3D key, column name)
DOUBLET_COLUMNS = (
    ("length", "doublet_length"), ("width", "doublet_width"), ("contact", "contact_length"),
    ("sin2_theta", "sin2_theta"), ("fusion_angle_deg", "fusion_angle_deg"), ("aspect_ratio", "aspect_ratio"),
    ("fusion_class", "fusion_class"),
)
LENGTH_COLUMNS = ("doublet_length", "doublet_width", "contact_length")


@dataclass
class AnalyzeOptions:
    """Settings of ``analyze``.

    Attributes
    ----------
    view : unit vector the silhouette is seen along (the microscope's optical axis; z by default)
    particle_radius : ball radius of a particle; None: half the median nearest-neighbour spacing at rest
    silhouette_pixels : pixels across the silhouette's largest extent
    silhouette : whether to measure silhouettes at all
    thresholds : fusion-class thresholds on sin^2(theta)
    every : analyse every n-th frame
    radius_um : spheroid radius in µm, for runs in simulation units: µm per length unit is
        ``radius_um / (mean initial spheroid radius)``; overrides the trajectory's own scale
    hours_per_time : hours per simulation time unit (with ``radius_um``; default 1)
    """

    view: tuple = (0.0, 0.0, 1.0)
    particle_radius: float | None = None
    silhouette_pixels: int = 400
    silhouette: bool = True
    thresholds: tuple = DEFAULT_THRESHOLDS
    every: int = 1
    radius_um: float | None = None
    hours_per_time: float | None = None


def parse_view(text: str) -> tuple[float, float, float]:
    """``x``, ``y``, ``z`` or three numbers ``a,b,c`` -> unit vector."""
    t = text.strip().lower()
    named = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
    if t in named:
        return named[t]
    try:
        v = np.array([float(p) for p in t.split(",")])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,) or not np.linalg.norm(v) > 0:
        raise InputError(f"view: {str(text)[:40]!r}; allowed x, y, z or a non-zero vector a,b,c")
    v = v / np.linalg.norm(v)
    return tuple(float(x) for x in v)


def median_spacing(points: np.ndarray) -> float:
    """Median nearest-neighbour distance of a point set."""
    from scipy.spatial import cKDTree

    if len(points) < 2:
        return 0.0
    d, _ = cKDTree(points).query(points, k=2)
    return float(np.median(d[:, 1]))


def silhouette_measures(points: np.ndarray, radius: float, view, pixels: int, thresholds) -> dict:
    """Measures of the silhouette of the union of balls seen along ``view`` (same code as for images)."""
    from .image import SILHOUETTE_OPTIONS, NoDoublet, measure_image, render_silhouette
    from .shape3d import orthonormal_basis

    e1, e2 = orthonormal_basis(np.asarray(view, float))
    q = np.column_stack([points @ e1, points @ e2])
    extent = float(np.max(q.max(axis=0) - q.min(axis=0))) + 2 * radius
    pixel = extent / max(int(pixels), 16)
    img = render_silhouette(q, radius, pixel)
    try:
        m = measure_image(img, pixel, SILHOUETTE_OPTIONS, thresholds=thresholds).measures
    except NoDoublet:
        return {}
    return {"length": m.length, "width": m.width, "contact": m.contact, "sin2_theta": m.sin2_theta,
            "fusion_angle_deg": m.fusion_angle_deg, "aspect_ratio": m.aspect_ratio,
            "fusion_class": m.fusion_class, "projected_area": m.projected_area,
            "volume": m.volume_of_revolution, "area": m.area_of_revolution}


#: two spheroids touch when some particles of the two lie within this many particle radii (half spacings): 2.5,
#: a quarter spacing above one spacing, because the solid's contact pressure holds the particles of fused
#: spheroids 1.00-1.03 spacings apart (validation/contact), so a bound at 2.05 radii missed fused pairs
TOUCHING_GAP = 2.5


def _doublet_row(prefix: str, m3: dict, m2: dict | None) -> dict:
    row = {}
    for key, col in DOUBLET_COLUMNS:
        row[prefix + col] = m3.get(key, np.nan if key != "fusion_class" else "")
    if m2 is not None:
        for key, col in DOUBLET_COLUMNS:
            row[prefix + "silhouette_" + col] = m2.get(key, np.nan if key != "fusion_class" else "")
        for key in ("projected_area", "volume", "area"):
            row[prefix + "silhouette_" + key] = m2.get(key, np.nan)
    return row


def analyze_frame(points: np.ndarray, labels: np.ndarray, radius: float, opts: AnalyzeOptions,
                  spacing: float, volume_per_particle: float, mass: np.ndarray | None = None,
                  density: np.ndarray | None = None, mesh_path: str | os.PathLike | None = None,
                  layer_spacing: float | None = None) -> dict:
    """All morphology columns of one frame (see the module docstring).

    ``layer_spacing`` is the particles' own spacing at rest, which sets the 3D neck's layer window
    (:func:`.shape3d.layer_window`); by default the frame's median nearest-neighbour distance.
    """
    from scipy.spatial import cKDTree

    from .shape3d import measure_pair, mesh_volume_area, particle_volume_area, principal_extents

    row: dict = {}
    ids = np.unique(labels)
    if len(ids) == 2:
        m3 = measure_pair(points, labels, radius, thresholds=opts.thresholds, spacing=layer_spacing)
        m2 = silhouette_measures(points, radius, opts.view, opts.silhouette_pixels, opts.thresholds) \
            if opts.silhouette else None
        row.update(_doublet_row("", m3, m2))
    elif len(ids) > 2:
        trees = {i: cKDTree(points[labels == i]) for i in ids}
        n_touch = 0
        for a in range(len(ids)):
            for b in range(a + 1, len(ids)):
                i, j = ids[a], ids[b]
                pre = f"pair_{i}_{j}_"
                d, _ = trees[j].query(points[labels == i], k=1, distance_upper_bound=TOUCHING_GAP * radius)
                touching = bool(np.isfinite(d).any())
                row[pre + "touching"] = int(touching)
                sel = (labels == i) | (labels == j)
                if touching:
                    n_touch += 1
                    m3 = measure_pair(points[sel], labels[sel], radius, thresholds=opts.thresholds,
                                      spacing=layer_spacing)
                    m2 = silhouette_measures(points[sel], radius, opts.view, opts.silhouette_pixels,
                                             opts.thresholds) if opts.silhouette else None
                else:
                    m3, m2 = {"fusion_class": "none"}, ({"fusion_class": "none"} if opts.silhouette else None)
                row.update(_doublet_row(pre, m3, m2))
        row["n_touching_pairs"] = n_touch
    ext, _ = principal_extents(points, radius)
    row["extent_1"], row["extent_2"], row["extent_3"] = (float(e) for e in ext)
    if mesh_path is not None and Path(mesh_path).exists():
        vol, area = mesh_volume_area(mesh_path)
        row["volume_source"] = "mesh"
    else:
        vol, area = particle_volume_area(points, spacing, volume_per_particle=volume_per_particle)
        row["volume_source"] = "particles"
    row["volume"], row["area"] = vol, area
    row["mean_density"] = float(np.mean(density)) if density is not None else np.nan
    row["bulk_density"] = float(np.sum(mass)) / vol if (mass is not None and vol > 0) else np.nan
    return row


def add_physical_columns(df, units: dict):
    """Append ``time_h`` and ``_um``/``_um2``/``_um3`` columns when the units are physical."""
    if units.get("system") != "physical":
        return df
    L = float(units["length_um"])
    T = float(units["time_h"])
    extra = {"time_h": df["time"] * T}
    for col in df.columns:
        base = col.split("pair_")[-1] if col.startswith("pair_") else col
        if any(base.endswith(n) for n in LENGTH_COLUMNS) or col.startswith("extent_"):
            extra[col + "_um"] = df[col] * L
        elif col.endswith("area"):
            extra[col + "_um2"] = df[col] * L ** 2
        elif col.endswith("volume"):
            extra[col + "_um3"] = df[col] * L ** 3
    import pandas as pd
    return pd.concat([df, pd.DataFrame(extra, index=df.index)], axis=1)


def analyze_run(run_dir: str | os.PathLike, opts: AnalyzeOptions | None = None, progress: bool = False,
                frames=None, workers: int = 1):
    """Morphology table (pandas DataFrame, one row per analysed frame) of a run folder.

    ``frames`` (indices; negative ones count from the end) analyses just those frames instead of every
    ``opts.every``-th one, e.g. ``[-1]`` for the last frame only.  With ``workers`` > 1 the frames are measured
    on that many threads (the trajectory is read on this one; much of the measuring releases the GIL): the same
    table, in frame order (``spherofuse analyze`` uses up to two; study workers, one each).

    Raises
    ------
    InputError
        If the folder has no readable trajectory or the trajectory holds no frames.
    """
    import pandas as pd

    from ..io import TrajectoryReader
    from ..progress import progress_bar as tqdm

    opts = opts or AnalyzeOptions()
    run_dir = Path(run_dir)
    if not run_dir.exists():
        raise InputError(f"RUN_DIR: {run_dir} does not exist")
    with TrajectoryReader(run_dir) as traj:
        if traj.n_frames == 0:
            raise InputError(f"RUN_DIR: {run_dir} holds no frames yet (trajectory.h5 is empty)")
        labels = traj.spheroid
        rest = traj.rest_position if traj.rest_position is not None else traj.positions(0)
        spacing = median_spacing(rest)
        layer_spacing = spacing             # the particles' own spacing, whatever ball radius is given
        if opts.particle_radius:            # the given ball radius also sets the spacing of the volume grid
            radius, spacing = opts.particle_radius, 2.0 * opts.particle_radius
        else:
            radius = 0.5 * spacing
        if not radius > 0:
            raise InputError("particle_radius: the particle spacing is zero; give a positive radius")
        radii = np.asarray(traj.spheroids["radius"], float)
        vpp = (4.0 / 3.0 * np.pi * np.sum(radii ** 3) / len(labels)) if np.all(radii > 0) else spacing ** 3
        has_density = "density" in traj.field_names
        time = traj.time()
        if frames is None:
            frames = range(0, traj.n_frames, max(1, int(opts.every)))
        else:
            frames = sorted({int(f) % traj.n_frames for f in frames})
        rows = []

        def measure(f, x, dens, mesh):
            row = {"frame": f, "time": float(time[f])}
            row.update(analyze_frame(x, labels, radius, opts, spacing, vpp, traj.mass, dens, mesh,
                                     layer_spacing=layer_spacing))
            return row

        bar = tqdm(total=len(frames), disable=not progress, desc="analyze", unit="frame", file=None)
        pool = ThreadPoolExecutor(max_workers=workers) if workers > 1 else None
        pending = collections.deque()
        try:
            for f in frames:
                interrupt.check()  # a Ctrl-C/SIGTERM swallowed inside h5py still stops here
                x = traj.positions(f)
                dens = traj.field("density", f) if has_density else None
                mesh = run_dir / "surfaces" / f"construct_{f:05d}.ply"
                if not mesh.exists():
                    mesh = mesh.with_suffix(".obj")
                if pool is None:
                    rows.append(measure(f, x, dens, mesh))
                    bar.update()
                    continue
                pending.append(pool.submit(measure, f, x, dens, mesh))
                while len(pending) >= 2 * workers or (pending and pending[0].done()):
                    rows.append(pending.popleft().result())
                    bar.update()
            while pending:
                rows.append(pending.popleft().result())
                bar.update()
        finally:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
            bar.close()
        units = dict(traj.units)
        if opts.radius_um is not None or opts.hours_per_time is not None:
            r_sim = float(np.mean(radii)) if np.all(radii > 0) else 0.0
            if opts.radius_um is not None and not r_sim > 0:
                raise InputError("radius_um: the trajectory gives no spheroid radius to scale")
            base = units if units.get("system") == "physical" else {"length_um": 1.0, "time_h": 1.0}
            units = {"system": "physical",
                     "length_um": opts.radius_um / r_sim if opts.radius_um is not None else base["length_um"],
                     "time_h": opts.hours_per_time if opts.hours_per_time is not None else base["time_h"]}
    df = pd.DataFrame(rows)
    metrics = run_dir / "metrics.csv"
    if df["mean_density"].isna().all() and metrics.exists():
        # no per-particle density in the trajectory: take the engine's mean density (metrics.csv) by frame
        try:
            m = pd.read_csv(metrics, usecols=["frame", "mean_density"])
            df["mean_density"] = df["frame"].map(dict(zip(m["frame"], m["mean_density"], strict=True)))
        except (ValueError, KeyError, OSError, pd.errors.ParserError):
            pass
    df = add_physical_columns(df, units)
    df.attrs["particle_radius"] = radius
    return df
