"""``reconstruct``: a mesh of the construct for every frame of a run (per spheroid on request), with metrics.

Output layout (read by the morphology code and the viewers; see ``docs/surfaces.md``)::

    OUT/surfaces/construct_{frame:05d}.ply            union of all spheroids (binary PLY: the default)
    OUT/surfaces/construct_{frame:05d}.obj            the same as Wavefront OBJ (format obj)
    OUT/surfaces/spheroid{s}_{frame:05d}.{ply,obj}    one surface per spheroid (per_spheroid only)
    OUT/surfaces/construct_{frame:05d}.vtp            format vtk: VTK XML PolyData of the construct,
    OUT/surfaces/surfaces_{frame:05d}.vtp               the spheroid surfaces (cell field ``spheroid``,
    OUT/surfaces/surfaces.pvd                           per_spheroid only) and a ParaView time series
    OUT/surfaces/particles_{frame:05d}.vtp, .pvd        (part 0 construct, part 1 spheroids); the particles
    OUT/surfaces/parameters.json                      how the meshes were made
    OUT/surface_metrics.csv                           one row per meshed frame

``OUT`` is the run folder unless told otherwise.  Everything is written into a hidden temporary folder and
renamed into place only when complete, so an interrupted or failed run leaves no half-written results.
"""

from __future__ import annotations

import json
import os
import shutil
import time as _time
from pathlib import Path

import numpy as np

from .. import interrupt
from ..errors import InputError, SpherofuseError
from .mesh import Mesh, check_watertight, connected_bodies, extract_isosurface, merge, simplify, volume_area

METHODS = ("particles", "advect")
FORMATS = ("obj", "ply", "vtk")
#: what ``mesh`` writes unless told otherwise: one binary file a frame, the construct only
DEFAULT_FORMATS = ("ply",)
#: default ``advect`` grid spacing as a fraction of the smallest spheroid radius
DEFAULT_CELLS_PER_RADIUS = 16


def parse_frames(spec, n_frames: int) -> np.ndarray:
    """Frame selection: None/"all", an int, "A:B[:C]" (a slice) or "i,j,k"; returns sorted unique indices.

    Raises
    ------
    InputError
        If the selection is malformed, out of range or empty.
    """
    if spec is None or (isinstance(spec, str) and spec.strip().lower() in ("", "all")):
        return np.arange(n_frames)
    if isinstance(spec, slice):
        idx = np.arange(n_frames)[spec]
    elif isinstance(spec, int | np.integer):
        idx = np.array([int(spec)])
    elif isinstance(spec, list | tuple | np.ndarray):
        idx = np.asarray(spec, dtype=np.int64)
    else:
        text = str(spec).strip()
        try:
            if ":" in text:
                parts = [int(p) if p.strip() else None for p in text.split(":")]
                if len(parts) > 3:
                    raise ValueError
                idx = np.arange(n_frames)[slice(*parts)]
            else:
                idx = np.array([int(p) for p in text.split(",") if p.strip()], dtype=np.int64)
        except ValueError:
            raise InputError(f"frames: {str(spec)[:40]!r} is not a frame selection; "
                             "use all, N, A:B[:C] or i,j,k") from None
    idx = np.where(idx < 0, idx + n_frames, idx)
    if len(idx) and (idx.min() < 0 or idx.max() >= n_frames):
        raise InputError(f"frames: {str(spec)[:40]!r} is out of range; the trajectory holds frames 0..{n_frames - 1}")
    idx = np.unique(idx.astype(np.int64))
    if len(idx) == 0:
        raise InputError(f"frames: {str(spec)[:40]!r} selects no frame (the trajectory holds {n_frames})")
    return idx


def available_memory() -> int:
    """Bytes of memory available now (see :func:`spherofuse.limits.available_memory`)."""
    from ..limits import available_memory as _available

    return _available()


def _gib(n: float) -> str:
    return f"{n / 1024 ** 3:.3g} GiB"


def _particle_spacing(x: np.ndarray) -> float:
    """Median nearest-neighbour distance of the particles (the sampling spacing)."""
    from scipy.spatial import cKDTree

    if len(x) < 2:
        return 1.0
    d, _ = cKDTree(x).query(x, k=2)
    s = float(np.median(d[:, 1]))
    return s if s > 0 else 1.0


def _spheroid_geometry(reader, x0):
    """Labels, number of spheroids, initial centres (centroids) and radii (stored, else estimated)."""
    labels = np.asarray(reader.spheroid, np.int64)
    n_sph = max(int(labels.max()) + 1 if len(labels) else 0, len(reader.spheroids["radius"]))
    centres = np.zeros((n_sph, 3))
    radii = np.zeros(n_sph)
    stored = np.asarray(reader.spheroids["radius"], np.float64)
    for s in range(n_sph):
        pts = x0[labels == s]
        if len(pts) == 0:
            continue
        centres[s] = pts.mean(axis=0)
        if s < len(stored) and stored[s] > 0:
            radii[s] = stored[s]
        else:
            # a uniformly filled ball of radius R has <|x - c|^2> = 3 R^2 / 5
            radii[s] = np.sqrt(5.0 / 3.0 * np.mean(np.sum((pts - centres[s]) ** 2, axis=1)))
    return labels, n_sph, centres, radii


def _outputs_exist(out: Path) -> bool:
    surf = out / "surfaces"
    return (surf.exists() and any(surf.iterdir())) or (out / "surface_metrics.csv").exists()


def _check_replaceable(out: Path) -> None:
    """``force`` replaces surfaces/ and surface_metrics.csv only if ``mesh`` wrote them (never a user's own)."""
    from ..io.files import replaceable_file

    surf = out / "surfaces"
    if surf.is_symlink() or (surf.exists() and not surf.is_dir()):
        raise InputError(f"out: {surf} is not a folder spherofuse wrote; never replaced")
    if surf.is_dir() and any(surf.iterdir()) and not (surf / "parameters.json").is_file():
        raise InputError(f"out: {surf} holds files not written by `spherofuse mesh` (no parameters.json); force "
                         "replaces only spherofuse's own surfaces: move them or choose another out")
    replaceable_file(out / "surface_metrics.csv", True, signature=b"frame,time,")


class _Timer:
    def __init__(self):
        self.t = {}

    def add(self, key, dt):
        self.t[key] = self.t.get(key, 0.0) + dt


def reconstruct(run_dir, method: str = "particles", spacing: float | None = None, band: int = 3,
                simplify_ratio: float = 0.0, frames=None, formats=DEFAULT_FORMATS, out=None, force: bool = False,
                progress: bool = False, max_memory: float | None = None, velocity: str = "difference",
                reinit_distance: float = 1.0, write_particles: bool = True, field: str = "spheroid",
                per_spheroid: bool = False) -> dict:
    """Mesh the frames of a run folder and write surfaces, VTK series and ``surface_metrics.csv``.

    Parameters
    ----------
    run_dir : run folder holding ``trajectory.h5`` (or the trajectory file itself)
    method : ``"particles"`` (pysplashsurf per frame, the default) or ``"advect"`` (the paper's level-set
        advection, §2.4)
    spacing : marching-cubes voxel size (``particles``) or grid spacing (``advect``), simulation length units;
        default: the particle radius (``particles``), the smallest spheroid radius / 16 (``advect``)
    band : narrow-band half-width in voxels (``advect``; OpenVDB's default 3; at least 2)
    simplify_ratio : fraction of the triangles to remove by quadric edge collapse (0 keeps every triangle)
    frames : frames to mesh (see :func:`parse_frames`); ``advect`` still advects through every frame before
        the last selected one
    formats : subset of ``("obj", "ply", "vtk")`` (default ``("ply",)``); ``vtk`` writes the .vtp/.pvd
        series (surfaces, particles)
    out : folder receiving ``surfaces/`` and ``surface_metrics.csv`` (default: the run folder)
    force : replace existing surface outputs
    progress : show a progress bar on stderr
    max_memory : refuse grids needing more than this many bytes (default: 80 % of the available memory)
    velocity : ``"difference"`` (x(n+1) - x(n), the paper's choice) or ``"stored"`` (v(n) dt)
    reinit_distance : re-initialise a level set after its surface travelled this many voxels
    write_particles : also write the particle .vtp series (with ``vtk`` in formats)
    field : ``"spheroid"`` (each level set is carried by the velocity field of its own particles, the
        default) or ``"global"`` (one field interpolated from all particles, as the paper words it)
    per_spheroid : also mesh, measure and write each spheroid's own surface (``spheroid{s}_*`` files and the
        ``volume_{s}``, ``area_{s}``, ``watertight_{s}`` columns)

    Returns
    -------
    dict with ``metrics`` (a pandas DataFrame), ``out`` (folder), ``spacing``, ``shape`` (advect grid),
    ``seconds`` (wall time) and ``timings`` (seconds per stage)

    Raises
    ------
    InputError
        Missing/unreadable trajectory, no frames, bad option values, existing outputs without ``force``, or a
        resolution whose memory estimate exceeds the limit (checked before anything is allocated or written).
    """
    from ..io.trajectory import TrajectoryReader

    t_start = _time.perf_counter()
    if method not in METHODS:
        raise InputError(f"method: {method!r} is not a method; choose one of {', '.join(METHODS)}")
    if isinstance(formats, str):
        formats = tuple(f.strip().lower() for f in formats.split(",") if f.strip())
    formats = tuple(formats)
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise InputError(f"formats: {','.join(bad) or 'nothing'} not allowed; "
                         f"choose among {', '.join(FORMATS)}")
    if spacing is not None and not (np.isfinite(spacing) and spacing > 0):
        raise InputError(f"spacing: {spacing} must be a positive length (simulation units)")
    if int(band) != band or band < 2:
        raise InputError(f"band: {band} must be an integer number of voxels >= 2")
    band = int(band)
    if not 0.0 <= simplify_ratio < 1.0:
        raise InputError(f"simplify_ratio: {simplify_ratio} must be a fraction of triangles to remove in [0, 1)")
    if field not in ("spheroid", "global"):
        raise InputError(f"field: {field!r} must be 'spheroid' or 'global'")
    if velocity not in ("difference", "stored"):
        raise InputError(f"velocity: {velocity!r} must be 'difference' or 'stored'")

    if out is not None:
        out_dir = Path(out)
    else:
        out_dir = Path(run_dir) if Path(run_dir).is_dir() else Path(run_dir).parent
    with TrajectoryReader(run_dir) as reader:
        n_frames = reader.n_frames
        if n_frames == 0:
            raise InputError(f"trajectory: {reader.path} holds no frames (was the run started?)")
        sel = parse_frames(frames, n_frames)
        if out_dir.exists() and not out_dir.is_dir():
            raise InputError(f"out: {out_dir} exists and is not a folder")
        if _outputs_exist(out_dir) and not force:
            raise InputError(f"out: {out_dir} already holds surfaces (surfaces/ or surface_metrics.csv); "
                             "pass force=True to replace them")
        if force:
            _check_replaceable(out_dir)
        last = int(sel[-1])
        times = reader.time()
        try:
            x0 = reader.positions(0)
        except (OSError, KeyError) as exc:
            raise InputError(f"trajectory: {reader.path} frame 0 cannot be read ({exc}); "
                             "truncated file?") from None
        labels, n_sph, centres, radii = _spheroid_geometry(reader, x0)
        if n_sph == 0 or not np.all(radii[np.bincount(labels, minlength=n_sph) > 0] > 0):
            raise InputError(f"trajectory: {reader.path} has no spheroid with particles")
        present = np.bincount(labels, minlength=n_sph) > 0
        r_min = float(radii[present].min())
        r_max = float(radii[present].max())
        pspacing = _particle_spacing(x0)
        limit = float(max_memory) if max_memory is not None else 0.8 * available_memory()
        units = reader.units if isinstance(reader.units, dict) else {"system": "simulation"}
        physical = units.get("system") == "physical"

        if method == "advect":
            h = float(spacing) if spacing is not None else r_min / DEFAULT_CELLS_PER_RADIUS
            from .levelset import GUARD
            stored = (band + GUARD) * h
            # bounds of every frame the level sets visit (reading positions frame by frame)
            lo = np.min(centres[present] - radii[present, None], axis=0)
            hi = np.max(centres[present] + radii[present, None], axis=0)
            for f in range(last + 1):
                x = _read_positions(reader, f)
                lo = np.minimum(lo, x.min(axis=0))
                hi = np.maximum(hi, x.max(axis=0))
            margin = max(pspacing, 0.25 * r_max) + stored + 2 * h
            origin = lo - margin
            shape = tuple(int(n) for n in np.ceil((hi - lo + 2 * margin) / h).astype(np.int64) + 1)
            from .levelset import estimate_memory
            need = estimate_memory(shape, int(present.sum()))
            if need > limit:
                factor = (need / limit) ** (1.0 / 3.0)
                raise InputError(
                    f"spacing: {h:.4g} needs about {_gib(need)} for the level-set grid "
                    f"({shape[0]}x{shape[1]}x{shape[2]} nodes x {int(present.sum())} spheroids) but "
                    f"{_gib(limit)} is available; use spacing={h * factor * 1.05:.3g} or coarser")
        else:
            from .particles import estimate_memory as est_p
            from .particles import particle_radius
            rp = particle_radius(pspacing)
            h = float(spacing) if spacing is not None else rp
            # the construct, and the spheroids in turn
            need = (2 if per_spheroid else 1) * est_p(reader.n_particles, rp, h)
            if need > limit:
                factor = (need / limit) ** (1.0 / 3.0)
                raise InputError(
                    f"spacing: {h:.4g} needs about {_gib(need)} for the splashsurf grid of "
                    f"{reader.n_particles} particles but {_gib(limit)} is available; use spacing="
                    f"{h * factor * 1.05:.3g} or coarser")
            shape = None

        # every frame the method reads is checked first: a damaged frame is refused before anything is written
        for f in (range(last + 1) if method == "advect" else sel):
            reader.positions(int(f))
        # ------------------------------------------------------------------ write into a temporary folder
        out_dir.mkdir(parents=True, exist_ok=True)
        tmp = out_dir / ".surfaces.partial"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir()
        try:
            result = _run(reader, method, sel, last, times, labels, n_sph, present, centres, radii, pspacing,
                          h,
                          band, shape if method == "advect" else None, origin if method == "advect" else None,
                          simplify_ratio, formats, tmp, progress, velocity, reinit_distance, write_particles,
                          units, physical, field, per_spheroid)
            params = {"method": method, "spacing": h, "band": band, "simplify": simplify_ratio,
                      "frames": [int(f) for f in sel], "formats": list(formats), "velocity": velocity,
                      "reinit_distance": reinit_distance, "particle_spacing": pspacing, "field": field,
                      "per_spheroid": per_spheroid,
                      "grid_shape": list(shape) if shape else None, "units": units,
                      "trajectory": str(reader.path)}
            (tmp / "parameters.json").write_text(json.dumps(params, indent=2))
            metrics_tmp = tmp / ".surface_metrics.csv"
            result["metrics"].to_csv(metrics_tmp, index=False)
            # ------------------------------------------------------------ rename into place
            final = out_dir / "surfaces"
            old = out_dir / ".surfaces.old"
            if old.exists():
                shutil.rmtree(old)
            if final.exists():
                os.replace(final, old)
            metrics_final = out_dir / "surface_metrics.csv"
            os.replace(metrics_tmp, out_dir / ".surface_metrics.csv.partial")
            os.replace(tmp, final)
            os.replace(out_dir / ".surface_metrics.csv.partial", metrics_final)
            from ..io.files import record_outputs

            record_outputs(out_dir, ["surfaces", "surface_metrics.csv"])  # spherofuse's, for a later --force
            if old.exists():
                shutil.rmtree(old)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            p = out_dir / ".surface_metrics.csv.partial"
            if p.exists():
                p.unlink()
            raise
    result.update(out=out_dir, spacing=h, shape=shape, seconds=_time.perf_counter() - t_start)
    return result


def _run(reader, method, sel, last, times, labels, n_sph, present, centres, radii, pspacing, h, band, shape,
         origin, simplify_ratio, formats, tmp, progress, velocity, reinit_distance, write_particles, units,
         physical, field, per_spheroid):
    from concurrent.futures import ThreadPoolExecutor

    import pandas as pd

    from ..progress import progress_bar as tqdm
    from .writers import write_pvd

    timer = _Timer()
    want = set(int(f) for f in sel)
    rows = []
    pvd_surf, pvd_part = [], []
    sph_ids = [s for s in range(n_sph) if present[s]]
    rp = None
    if method == "advect":
        from .levelset import LevelSet, coarse_need, mls_displacement_grid
        sets = {s: LevelSet(origin, h, shape, band, centres[s], radii[s], reinit_distance) for s in sph_ids}
        hv = max(h, 0.5 * pspacing)        # the MLS field is smooth on the particle scale
        vshape = np.ceil((np.asarray(shape) - 1) * h / hv).astype(np.int64) + 2
        support = 2.5 * pspacing
        if field == "spheroid":
            Dbuf = {s: np.zeros(tuple(vshape) + (3,)) for s in sph_ids}
        else:
            Dglobal = np.zeros(tuple(vshape) + (3,))
        need = {s: np.zeros(tuple(vshape), np.bool_) for s in sph_ids}
        zero3 = np.zeros(3)
        frame_iter = range(last + 1)
    else:
        from .particles import particle_radius
        rp = particle_radius(pspacing)
        frame_iter = [int(f) for f in sel]
    # the bar counts frames meshed and written (the work a user waits for), so it ends at its total
    bar = tqdm(total=len(sel), desc=f"mesh ({method})", unit="frame", disable=not progress, leave=False)
    x_next = None
    # meshing, metrics and writing of a frame run in a worker thread while the main thread advects on (the
    # Numba kernels release the GIL), which puts the second core to work
    pool = ThreadPoolExecutor(max_workers=1)
    pending = []
    try:
        for f in frame_iter:
            interrupt.check()  # a Ctrl-C/SIGTERM swallowed inside h5py still stops here
            if method == "advect" and progress:
                bar.set_postfix_str(f"advecting frame {f}/{last}", refresh=f % 10 == 0)
            t0 = _time.perf_counter()
            x = x_next if x_next is not None else _read_positions(reader, f)
            x_next = None
            timer.add("read", _time.perf_counter() - t0)
            if f in want:
                # gather what the frame's meshes need (copies: the level sets move on while a worker meshes)
                t0 = _time.perf_counter()
                if method == "advect":
                    crops = {}
                    for s in (sph_ids if per_spheroid else ()):
                        phi, o = sets[s].crop()
                        crops[s] = (phi.copy(), o, sets[s].stored)
                    pad = sets[sph_ids[0]].stored
                    boxes = np.array([sets[s].box for s in sph_ids])
                    u0 = boxes[:, 0::2].min(axis=0)
                    u1 = boxes[:, 1::2].max(axis=0)
                    union = np.full(tuple(u1 - u0), pad)
                    for s in sph_ids:
                        b = sets[s].box
                        sl = (slice(b[0] - u0[0], b[1] - u0[0]), slice(b[2] - u0[1], b[3] - u0[1]),
                              slice(b[4] - u0[2], b[5] - u0[2]))
                        np.minimum(union[sl], sets[s].phi[b[0]:b[1], b[2]:b[3], b[4]:b[5]], out=union[sl])
                    job = {"crops": crops, "union": (union, origin + h * u0, pad)}
                else:
                    job = {}
                pdata = None
                if "vtk" in formats and write_particles:
                    pdata = {"spheroid": labels.astype(np.int32)}
                    try:
                        pdata["velocity"] = reader.velocities(f)
                    except (KeyError, OSError):
                        pass
                    for fname in reader.field_names:
                        try:
                            pdata[fname] = reader.field(fname, f)
                        except (KeyError, ValueError, OSError):
                            continue
                job.update(frame=f, time=float(times[f]), x=x, pdata=pdata)
                timer.add("gather", _time.perf_counter() - t0)
                while len(pending) >= 2:                 # bound the memory held by queued frames
                    _collect(pending.pop(0), rows, pvd_surf, pvd_part, bar)
                pending.append(pool.submit(_mesh_frame, job, method, sph_ids, n_sph, labels, h, rp,
                                           simplify_ratio, formats, tmp, units, physical, timer, per_spheroid))
            if method == "advect" and f < last:
                t0 = _time.perf_counter()
                x_next = _read_positions(reader, f + 1)
                if velocity == "difference":
                    d = x_next - x
                else:
                    d = reader.velocities(f) * float(times[f + 1] - times[f])
                if not np.all(np.isfinite(d)):
                    raise SpherofuseError(f"mesh: frame {f + 1} holds non-finite positions or velocities; "
                                          "no surfaces were written")
                timer.add("read", _time.perf_counter() - t0)
                t0 = _time.perf_counter()
                boxes = {}
                for s in sph_ids:
                    b = sets[s].box
                    nb = np.empty(6, np.int64)
                    for a in range(3):
                        nb[2 * a] = max(int(np.floor(b[2 * a] * h / hv)) - 2, 0)
                        nb[2 * a + 1] = min(int(np.ceil(b[2 * a + 1] * h / hv)) + 3, int(vshape[a]))
                    boxes[s] = nb
                    coarse_need(sets[s].phi, b, sets[s].stored, h, zero3, hv, need[s], nb)
                if field == "global":
                    nb = np.array([min(boxes[s][a] for s in sph_ids) if a % 2 == 0
                                   else max(boxes[s][a] for s in sph_ids) for a in range(6)], np.int64)
                    allneed = np.logical_or.reduce([need[s] for s in sph_ids])
                    mls_displacement_grid(x, d, origin, hv, vshape, support, Dglobal, nb, allneed)
                    sub = Dglobal[nb[0]:nb[1], nb[2]:nb[3], nb[4]:nb[5]]
                    max_disp = float(np.sqrt(np.max(np.sum(sub * sub, axis=3)))) if sub.size else 0.0
                    D = Dglobal
                timer.add("velocity", _time.perf_counter() - t0)
                for s in sph_ids:
                    if field == "spheroid":
                        # the spheroid's own particles drive its level set, on the coarse nodes around its
                        # band
                        t0 = _time.perf_counter()
                        nb = boxes[s]
                        mine = labels == s
                        mls_displacement_grid(x[mine], d[mine], origin, hv, vshape, support, Dbuf[s], nb,
                                              need[s])
                        D = Dbuf[s]
                        sub = D[nb[0]:nb[1], nb[2]:nb[3], nb[4]:nb[5]]
                        max_disp = float(np.sqrt(np.max(np.sum(sub * sub, axis=3)))) if sub.size else 0.0
                        timer.add("velocity", _time.perf_counter() - t0)
                    t0 = _time.perf_counter()
                    sets[s].step(D, origin, hv, max_disp)
                    timer.add("advect", _time.perf_counter() - t0)
        while pending:
            _collect(pending.pop(0), rows, pvd_surf, pvd_part, bar)
    finally:
        for fut in pending:
            fut.cancel()
        pool.shutdown(wait=True)
        bar.close()
    if "vtk" in formats:
        write_pvd(tmp / "surfaces.pvd", pvd_surf)
        if write_particles:
            write_pvd(tmp / "particles.pvd", pvd_part)
    return {"metrics": pd.DataFrame(rows), "timings": timer.t}


def _collect(future, rows, pvd_surf, pvd_part, bar):
    row, surf, part = future.result()
    rows.append(row)
    pvd_surf.extend(surf)
    pvd_part.extend(part)
    bar.update(1)


def _mesh_frame(job, method, sph_ids, n_sph, labels, h, rp, simplify_ratio, formats, tmp, units, physical,
                timer, per_spheroid):
    """Meshes, metrics and files of one frame (runs in the worker thread)."""
    from .writers import write_obj, write_ply, write_vtp

    f, t, x = job["frame"], job["time"], job["x"]
    t0 = _time.perf_counter()
    meshes = {}
    if method == "advect":
        for s, (phi, o, stored) in job["crops"].items():
            meshes[s] = extract_isosurface(phi, o, h, stored)
        union, o, pad = job["union"]
        construct = extract_isosurface(union, o, h, pad)
    else:
        from .particles import reconstruct_particles
        for s in (sph_ids if per_spheroid else ()):
            meshes[s] = reconstruct_particles(x[labels == s], rp, h)
        construct = reconstruct_particles(x, rp, h)
    timer.add("isosurface", _time.perf_counter() - t0)
    if simplify_ratio > 0:
        t0 = _time.perf_counter()
        meshes = {s: simplify(m, simplify_ratio) for s, m in meshes.items()}
        construct = simplify(construct, simplify_ratio)
        timer.add("simplify", _time.perf_counter() - t0)
    t0 = _time.perf_counter()
    row = _metrics_row(f, t, construct, meshes, n_sph if per_spheroid else 0, units, physical)
    timer.add("metrics", _time.perf_counter() - t0)
    t0 = _time.perf_counter()
    comment = f"spherofuse mesh ({method}): frame {f}, time {t:.9g}"
    name = f"{f:05d}"
    writers = [(ext, fn) for ext, fn in (("obj", write_obj), ("ply", write_ply)) if ext in formats]
    for ext, write in writers:
        write(tmp / f"construct_{name}.{ext}", construct, f"{comment}, construct")
        for s in (range(n_sph) if per_spheroid else ()):
            write(tmp / f"spheroid{s}_{name}.{ext}", meshes.get(s, Mesh.empty()), f"{comment}, spheroid {s}")
    surf, part = [], []
    if "vtk" in formats:
        write_vtp(tmp / f"construct_{name}.vtp", construct.vertices, construct.faces)
        surf = [(t, 0, f"construct_{name}.vtp")]
        if per_spheroid:
            merged, owner = merge([meshes.get(s, Mesh.empty()) for s in range(n_sph)])
            write_vtp(tmp / f"surfaces_{name}.vtp", merged.vertices, merged.faces,
                      cell_data={"spheroid": owner.astype(np.int32)})
            surf.append((t, 1, f"surfaces_{name}.vtp"))
        if job["pdata"] is not None:
            write_vtp(tmp / f"particles_{name}.vtp", x, None, point_data=job["pdata"])
            part = [(t, 0, f"particles_{name}.vtp")]
    timer.add("write", _time.perf_counter() - t0)
    return row, surf, part


def _read_positions(reader, f):
    try:
        x = reader.positions(f)
    except (OSError, KeyError) as exc:
        raise InputError(f"trajectory: frame {f} of {reader.path} cannot be read ({exc}); "
                         "truncated file?") from None
    if not np.all(np.isfinite(x)):
        raise InputError(f"trajectory: frame {f} of {reader.path} holds non-finite positions")
    return x


def _metrics_row(frame, t, construct, meshes, n_sph, units, physical):
    """One row of surface_metrics.csv: the construct, and ``n_sph`` spheroids' own meshes (0: none)."""
    volume, area = volume_area(construct)
    row = {"frame": frame, "time": t, "volume": volume, "area": area, "n_bodies": connected_bodies(construct),
           "watertight": bool(check_watertight(construct))}
    per = {}
    for s in range(n_sph):
        m = meshes.get(s, Mesh.empty())
        v, a = volume_area(m)
        row[f"volume_{s}"] = v
        row[f"area_{s}"] = a
        per[s] = bool(check_watertight(m)) if m.n_faces else False
    for s in range(n_sph):
        row[f"watertight_{s}"] = per[s]
    if physical:
        L = float(units.get("length_um", 1.0))
        T = float(units.get("time_h", 1.0))
        row["time_h"] = t * T
        row["volume_um3"] = volume * L ** 3
        row["area_um2"] = area * L ** 2
        for s in range(n_sph):
            row[f"volume_{s}_um3"] = row[f"volume_{s}"] * L ** 3
            row[f"area_{s}_um2"] = row[f"area_{s}"] * L ** 2
    return row
