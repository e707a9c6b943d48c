"""``spherofuse render``: PNG frames and an MP4 of a run, off-screen (software renderer of :mod:`.raster`).

Per frame: particles as shaded spheres and/or the surface meshes of ``RUN_DIR/surfaces`` (z-buffered
together), coloured by spheroid (the paper's red and green) or by a field through a colour map, seen by an
orthographic camera preset, supersampled and box-filtered, then annotated (time stamp, scale bar in µm when
the run has physical units, colour bar or spheroid legend).  PNGs are encoded on a thread pool and the MP4 by
ffmpeg (imageio-ffmpeg) in its own process, so rendering, PNG and video encoding overlap on the two cores.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import threading
import types
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import interrupt
from ..cores import usable_cores
from ..errors import InputError, SpherofuseError
from . import raster
from .scene import (
    CAMERA_PRESETS,
    COLORMAPS,
    SHOW_CHOICES,
    Camera,
    RunData,
    camera_basis,
    check_choice,
    colormap_table,
    fit_scale,
    load_mesh,
    nice_length,
    parse_frames,
    preset_angles,
    spheroid_colours,
)

BACKGROUNDS = {
    "light": ((0.98, 0.98, 0.99), (0.84, 0.86, 0.90)),
    "dark": ((0.16, 0.17, 0.20), (0.05, 0.05, 0.07)),
}


@dataclass
class RenderOptions:
    """What to draw and how (the ``render`` verb's options)."""

    field: str = "spheroid"
    camera: str = "side"
    show: str = "auto"
    cmap: str = "viridis"
    width: int = 1280
    height: int = 720
    ssaa: int = 2
    vrange: tuple[float, float] | None = None
    particle_scale: float = 1.0
    zoom: float = 1.0
    background: str = "light"
    surface_alpha: float = 0.4
    overlay: bool = True
    title: str | None = None


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"size: {text[:40]!r} is not WIDTHxHEIGHT, e.g. 1280x720") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise InputError(f"size: {text[:40]!r} is outside 16x16 .. 8192x8192")
    return w - w % 2, h - h % 2  # H.264 in yuv420p needs even sizes


def _font(size: int):
    from PIL import ImageFont

    try:
        import matplotlib

        return ImageFont.truetype(
            os.path.join(matplotlib.get_data_path(), "fonts", "ttf", "DejaVuSans.ttf"), size
        )
    except OSError:  # pragma: no cover - matplotlib always ships DejaVu
        return ImageFont.load_default(size=size)


class FrameRenderer:
    """Renders frames of one run with fixed options; :meth:`render` returns an (H, W, 3) uint8 image.

    The camera frames the particles' bounds over all selected frames (and over the whole orbit for ``orbit``),
    and colour ranges are fixed over the selected frames, so frames of one video compare.
    """

    def __init__(self, run: RunData, opts: RenderOptions, frames: np.ndarray):
        self.run = run
        self.opts = opts
        check_choice("camera", opts.camera, tuple(CAMERA_PRESETS))
        check_choice("show", opts.show, SHOW_CHOICES)
        check_choice("cmap", opts.cmap, COLORMAPS)
        check_choice("background", opts.background, tuple(BACKGROUNDS))
        self.field = run.check_field(opts.field)
        if opts.ssaa not in (1, 2, 3, 4):
            raise InputError(f"ssaa: {opts.ssaa} is not one of 1, 2, 3, 4")
        for name in ("particle_scale", "zoom"):
            v = getattr(opts, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 < v <= 1000):
                raise InputError(f"{name}: {v}; allowed a number in (0, 1000]")
        a = opts.surface_alpha
        if not (isinstance(a, int | float) and 0.0 <= a <= 1.0):
            raise InputError(f"surface_alpha: {a}; allowed an opacity in [0, 1]")
        self.frames, self.show = self._resolve_show(np.asarray(frames), opts.show)
        self.n = len(self.frames)
        self.table = colormap_table(opts.cmap)
        self.colours = spheroid_colours(run.n_spheroids, *run.spheroid_geometry())
        if self.field != "spheroid":
            if opts.vrange is not None:
                lo, hi = opts.vrange
                if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
                    raise InputError(f"vrange: {lo} {hi} is empty; give finite LO < HI")
                self.vrange = (float(lo), float(hi))
            else:
                self.vrange = run.field_range(self.field, self.frames)
        else:
            self.vrange = (0.0, float(max(run.n_spheroids - 1, 1)))
        self.radius = run.particle_radius() * opts.particle_scale
        w, h, f = opts.width, opts.height, opts.ssaa
        self.W, self.H, self.f = w, h, f
        lo, hi = run.bounds(self.frames)
        angles = (
            [preset_angles(opts.camera, k, 36) for k in range(36)]
            if opts.camera == "orbit"
            else [preset_angles(opts.camera, 0, 1)]
        )
        self.centre, scale = fit_scale(lo, hi, self.radius, w, h, angles)
        self.scale = scale * opts.zoom  # output pixels per unit
        self.sh = raster.shading()
        top, bottom = BACKGROUNDS[opts.background]
        self.bg = raster.background(h * f, top, bottom)
        # an empty frame downsampled once: each frame then filters only the block holding geometry
        self.bg_image = raster.background_image(self.bg, f, w)
        self._tls = threading.local()  # per-thread frame buffers: frames render in parallel
        self._fonts = (_font(max(12, h // 30)), _font(max(10, h // 42)))

    # ---------------------------------------------------------------- setup
    def _resolve_show(self, frames: np.ndarray, show: str):
        meshes = self.run.meshes
        with_mesh = np.array([int(f) in meshes for f in frames], dtype=bool)
        if show == "auto":
            show = "surfaces" if len(frames) and with_mesh.all() else "particles"
        if show in ("surfaces", "both") and not meshes:
            raise InputError(
                f"show: {show!r} needs meshes, but {self.run.run_dir}/surfaces holds none "
                "(run `spherofuse mesh RUN_DIR` first); allowed without meshes: particles"
            )
        if show == "surfaces":
            frames = frames[with_mesh]
            if len(frames) == 0:
                raise InputError(
                    f"show: 'surfaces': none of the selected frames has a mesh; frames with meshes: "
                    f"{_ranges(sorted(meshes))}"
                )
        return frames, show

    def camera(self, k: int) -> Camera:
        az, el = preset_angles(self.opts.camera, k, self.n)
        r, u, b = camera_basis(az, el)
        return Camera(self.centre, r, u, b, self.scale)

    # ------------------------------------------------------------- colours
    def particle_colours(self, frame: int) -> np.ndarray:
        if self.field == "spheroid":
            return self.colours[self.run.spheroid % len(self.colours)]
        v = self.run.field(self.field, frame)
        return raster.lut_colours(v, self.vrange[0], self.vrange[1], self.table)

    def _mesh_geometry(self, frame: int, x: np.ndarray, rgb: np.ndarray):
        """Vertices, normals, faces and vertex colours of the frame's meshes (concatenated)."""
        from scipy.spatial import cKDTree

        ms = self.run.meshes[int(frame)]
        parts = []
        if self.field == "spheroid" and ms.spheroids:
            for s, p in sorted(ms.spheroids.items()):
                v, f, n = load_mesh(p)
                parts.append((v, f, n, np.broadcast_to(self.colours[s % len(self.colours)], v.shape)))
        else:
            paths = (
                [ms.construct]
                if ms.construct is not None
                else [ms.spheroids[s] for s in sorted(ms.spheroids)]
            )
            tree = cKDTree(x) if len(x) else None
            for p in paths:
                v, f, n = load_mesh(p)
                if tree is None or len(v) == 0:
                    c = np.full(v.shape, 0.7)
                else:  # colour each vertex by inverse-distance weights of its 4 nearest particles
                    k = min(4, len(x))
                    d, idx = tree.query(v, k=k)
                    d, idx = d.reshape(len(v), k), idx.reshape(len(v), k)
                    wgt = 1.0 / np.maximum(d, 1e-9) ** 2
                    c = (rgb[idx] * wgt[..., None]).sum(axis=1) / wgt.sum(axis=1)[:, None]
                parts.append((v, f, n, c))
        if not parts:
            z = np.zeros((0, 3))
            return z, z, np.zeros((0, 3), np.int64), z
        off = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
        v = np.concatenate([p[0] for p in parts])
        n = np.concatenate([p[2] for p in parts])
        f = np.concatenate([p[1] + o for p, o in zip(parts, off, strict=True)])
        c = np.ascontiguousarray(np.concatenate([p[3] for p in parts]), dtype=np.float64)
        return v, n, f.astype(np.int64), c

    # --------------------------------------------------------------- render
    def _buffers(self):
        b = getattr(self._tls, "buffers", None)
        if b is None:
            w, h, f = self.W, self.H, self.f
            b = self._tls.buffers = types.SimpleNamespace(
                colour=np.empty((h * f, w * f, 3), np.float32),
                depth=np.empty((h * f, w * f), np.float32),
                dirty=(0, h * f, 0, w * f),  # rows, columns whose depth may be finite (all, at first)
            )
            if self.show == "both":
                b.colour2 = np.empty_like(b.colour)
                b.depth2 = np.empty_like(b.depth)
        return b

    def render(self, k: int, frame: int) -> np.ndarray:
        """Render the k-th selected frame (trajectory index ``frame``): an (H, W, 3) uint8 image."""
        cam = self.camera(k)
        f = self.f
        s = self.scale * f
        W, H = self.W * f, self.H * f
        b = self._buffers()
        # only the block drawn into last time can hold finite depths: clear that, not the whole buffer
        i0, i1, j0, j1 = b.dirty
        b.depth[i0:i1, j0:j1] = np.inf
        extent = _Extent(H, W)
        x = self.run.positions(frame)
        rgb = np.ascontiguousarray(self.particle_colours(frame), dtype=np.float64)
        if self.show in ("particles", "both"):
            c = cam.to_camera(x)
            order = np.argsort(-c[:, 2])  # near first: fewer overwritten pixels
            c = c[order]
            sx, sy = W / 2 + c[:, 0] * s, H / 2 - c[:, 1] * s
            extent.add(sx, sy, self.radius * s)
            raster.splat_spheres(
                b.colour,
                b.depth,
                sx,
                sy,
                -c[:, 2],
                np.full(len(c), self.radius * s),
                np.full(len(c), self.radius),
                rgb[order],
                self.sh,
            )
        if self.show in ("surfaces", "both") and int(frame) in self.run.meshes:
            v, n, faces, vc = self._mesh_geometry(frame, x, rgb)
            if len(faces):
                c = cam.to_camera(v)
                nc = np.ascontiguousarray(cam.rotate_normals(n))
                sx, sy = W / 2 + c[:, 0] * s, H / 2 - c[:, 1] * s
                extent.add(sx, sy, 0.0)
                # back faces of closed meshes are hidden: skip them.  An outward face toward the eye turns
                # counter-clockwise in camera space when the basis is right-handed, clockwise on screen
                # (y down), so the back faces' screen area has the sign of orientation * handedness
                hand = np.sign(np.linalg.det(np.stack([cam.right, cam.up, cam.back])))
                cull = float(raster.backface_cull_sign(v, faces) * hand)
                args = (
                    sx,
                    sy,
                    np.ascontiguousarray(-c[:, 2]),
                    nc,
                    vc,
                    faces,
                    self.sh,
                )
                if self.show == "surfaces":
                    raster.draw_triangles(b.colour, b.depth, *args, 1.0, cull)
                else:
                    raster.clear(b.colour2, b.depth2, self.bg)
                    raster.draw_triangles(b.colour2, b.depth2, *args, 1.0, cull)
                    raster.composite_front(
                        b.colour,
                        b.depth,
                        b.colour2,
                        b.depth2,
                        float(self.opts.surface_alpha),
                        self.bg,
                    )
        i0, i1, j0, j1 = b.dirty = extent.box()
        img = self.bg_image.copy()  # outside the geometry's block: the empty frame, filtered once
        raster.outline_downsample(
            b.colour,
            b.depth,
            self.bg,
            f,
            img,
            np.float32(0.6 * self.radius),
            np.float32(0.35),
            i0 // f,
            -(-i1 // f),
            j0 // f,
            -(-j1 // f),
        )
        if self.opts.overlay:
            img = self._annotate(img, k, frame)
        return img

    # -------------------------------------------------------------- overlay
    def _annotate(self, img: np.ndarray, k: int, frame: int) -> np.ndarray:
        from PIL import Image, ImageDraw

        im = Image.fromarray(img)
        d = ImageDraw.Draw(im)
        big, small = self._fonts
        ink = (20, 20, 25) if self.opts.background == "light" else (235, 235, 240)
        W, H = self.W, self.H
        pad = max(8, H // 40)
        d.text((pad, pad), self.run.time_label(frame), fill=ink, font=big)
        title = (
            self.opts.title
            if self.opts.title is not None
            else (f"frame {int(frame)}" + ("" if self.field == "spheroid" else f" · {self.field}"))
        )
        d.text((pad, pad + big.size * 1.3), title, fill=ink, font=small)
        # scale bar (orthographic: exact everywhere in the picture)
        factor, unit = self.run.length_unit()
        target = 0.2 * W / self.scale * factor
        length = nice_length(target)
        px = length / factor * self.scale
        y = H - pad - small.size * 1.6
        d.rectangle([pad, y, pad + px, y + max(3, H // 180)], fill=ink)
        label = f"{length:g} {unit[:-1] if length == 1 and unit.endswith('units') else unit}"   # 1 sim. unit
        d.text((pad, y - small.size * 1.4), label, fill=ink, font=small)
        if self.field == "spheroid":
            n = self.run.n_spheroids
            box = small.size
            for i in range(min(n, 10)):
                yy = pad + i * box * 1.4
                xx = W - pad - box - 8.5 * box
                col = tuple(int(255 * c) for c in self.colours[i % len(self.colours)])
                d.rectangle([xx, yy, xx + box, yy + box], fill=col, outline=ink)
                d.text((xx + box * 1.4, yy - box * 0.1), f"spheroid {i}", fill=ink, font=small)
            if n > 10:
                d.text(
                    (W - pad - 8.5 * small.size, pad + 10 * box * 1.4),
                    f"... {n} in all",
                    fill=ink,
                    font=small,
                )
        else:
            bw, bh = max(120, W // 5), max(8, H // 45)
            x0, y0 = W - pad - bw, H - pad - bh - small.size * 1.6
            ramp = (self.table[np.linspace(0, len(self.table) - 1, bw).astype(int)] * 255).astype(np.uint8)
            im.paste(Image.fromarray(np.repeat(ramp[None], bh, axis=0)), (int(x0), int(y0)))
            d.rectangle([x0 - 1, y0 - 1, x0 + bw, y0 + bh], outline=ink)
            lo, hi = self.vrange
            d.text((x0, y0 + bh + 3), f"{lo:.3g}", fill=ink, font=small)
            hs = f"{hi:.3g}"
            d.text((x0 + bw - d.textlength(hs, font=small), y0 + bh + 3), hs, fill=ink, font=small)
            name = {"velocity": "|velocity|"}.get(self.field, self.field)
            d.text((x0, y0 - small.size * 1.4), name, fill=ink, font=small)
        return np.asarray(im)


class _Extent:
    """The block of an (H, W) supersampled buffer that a frame's geometry can touch (rows, columns)."""

    def __init__(self, height: int, width: int):
        self.h, self.w = height, width
        self.lo = [math.inf, math.inf]  # x, y
        self.hi = [-math.inf, -math.inf]

    def add(self, sx: np.ndarray, sy: np.ndarray, pad: float) -> None:
        """Add points at pixel coordinates (sx, sy) with a margin of ``pad`` pixels (a disc's radius)."""
        ok = np.isfinite(sx) & np.isfinite(sy)
        if not ok.any():
            return
        sx, sy = sx[ok], sy[ok]
        self.lo = [min(self.lo[0], float(sx.min()) - pad), min(self.lo[1], float(sy.min()) - pad)]
        self.hi = [max(self.hi[0], float(sx.max()) + pad), max(self.hi[1], float(sy.max()) + pad)]

    def box(self) -> tuple[int, int, int, int]:
        """Rows i0:i1 and columns j0:j1 (clipped, with a pixel to spare: the kernels round outward)."""
        if not self.lo[0] <= self.hi[0]:
            return 0, 0, 0, 0
        j0 = max(0, int(math.floor(max(self.lo[0], -1.0))) - 2)
        j1 = min(self.w, int(math.ceil(min(self.hi[0], self.w + 1.0))) + 3)
        i0 = max(0, int(math.floor(max(self.lo[1], -1.0))) - 2)
        i1 = min(self.h, int(math.ceil(min(self.hi[1], self.h + 1.0))) + 3)
        return i0, max(i0, i1), j0, max(j0, j1)


def _ranges(values) -> str:
    """Compact text of sorted integers: 0-10, 20, 30-35."""
    values = list(values)
    if not values:
        return "none"
    out, start, prev = [], values[0], values[0]
    for v in values[1:] + [None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        out.append(f"{start}-{prev}" if prev != start else f"{start}")
        if v is not None:
            start = prev = v
    text = ", ".join(out)
    return text if len(text) < 120 else text[:117] + "..."


def render_run(
    run_dir,
    out=None,
    *,
    opts: RenderOptions | None = None,
    frames: str | None = None,
    fps: float = 30.0,
    png: bool = True,
    video: bool = True,
    force: bool = False,
    quiet: bool = False,
    video_name: str = "fusion.mp4",
    crf: int = 20,
    threads: int | None = None,
) -> dict:
    """Render a run folder to ``out`` (default ``RUN_DIR/render``): PNG frames and/or an MP4.

    Returns
    -------
    dict with ``frames`` (trajectory indices rendered), ``png_dir`` (or None), ``video`` (path or None),
    ``seconds`` (wall time), ``show`` (what was drawn), ``field``.

    Raises
    ------
    InputError
        Bad options or a run folder without frames (nothing is written then).
    """
    import time

    from ..io.files import atomic_path, prepare_output_dir
    from ..progress import progress_bar as tqdm

    t0 = time.perf_counter()
    opts = opts or RenderOptions()
    if not png and not video:
        raise InputError("png, video: both false; nothing left to write")
    if not (isinstance(fps, int | float) and 0 < fps <= 240):
        raise InputError(f"fps: {fps} must be a finite number > 0 (at most 240)")
    if isinstance(crf, bool) or not isinstance(crf, int) or not 0 <= crf <= 51:
        raise InputError(f"crf: {crf}; allowed an H.264 quality 0 (lossless) to 51")
    run = RunData(run_dir)
    try:
        idx = parse_frames(frames, run.n_frames)
        r = FrameRenderer(run, opts, idx)
        for frame in r.frames:  # a damaged or non-finite frame is refused before anything is written
            run.positions(int(frame))
        out = Path(out) if out is not None else Path(run_dir) / "render"
        out = prepare_output_dir(out, force=force, inputs=[run_dir], purpose="render")
        png_tmp = out / ".frames.partial"
        if png:
            png_tmp.mkdir()
        workers = min(2, usable_cores()) if threads is None else max(1, int(threads))
        pool = ThreadPoolExecutor(max_workers=workers)
        writer = None
        video_path = out / video_name
        try:
            with atomic_path(video_path) if video else contextlib.nullcontext(None) as vtmp:
                if video:
                    import imageio_ffmpeg

                    writer = imageio_ffmpeg.write_frames(
                        str(vtmp),
                        (r.W, r.H),
                        fps=fps,
                        codec="libx264",
                        pix_fmt_in="rgb24",
                        pix_fmt_out="yuv420p",
                        macro_block_size=1,
                        quality=None,
                        ffmpeg_log_level="error",
                        output_params=[
                            "-crf",
                            str(crf),
                            "-preset",
                            "veryfast",
                            "-movflags",
                            "+faststart",
                            "-f",
                            "mp4",
                        ],
                    )
                    writer.send(None)

                # frames render on `workers` threads (the Numba kernels release the GIL), each thread
                # also encoding its PNG; this thread hands the images to ffmpeg in order
                def job(k, frame):
                    img = r.render(k, frame)
                    if png:
                        _save_png(img, png_tmp / f"frame_{frame:05d}.png")
                    return img

                pending = collections.deque()
                bar = tqdm(total=len(r.frames), desc="render", unit="frame", disable=quiet)

                def take():
                    img = pending.popleft().result()
                    if writer is not None:
                        writer.send(np.ascontiguousarray(img))
                    bar.update()

                for k, frame in enumerate(r.frames):
                    interrupt.check()  # a Ctrl-C/SIGTERM swallowed inside h5py still stops here
                    pending.append(pool.submit(job, k, int(frame)))
                    if len(pending) >= 2 * workers:
                        take()
                while pending:
                    take()
                bar.close()
                if writer is not None:
                    writer.close()
                    writer = None
        except (OSError, RuntimeError) as exc:
            raise SpherofuseError(
                f"render: writing into {out} failed ({exc}); partial output left there"
            ) from exc
        finally:
            pool.shutdown(wait=True)
            if writer is not None:
                writer.close()
        png_dir = None
        if png:
            png_dir = out / "frames"
            os.replace(png_tmp, png_dir)
        return {
            "frames": r.frames,
            "png_dir": png_dir,
            "video": video_path if video else None,
            "seconds": time.perf_counter() - t0,
            "show": r.show,
            "field": r.field,
            "out": out,
        }
    finally:
        run.close()


def _save_png(img: np.ndarray, path: Path) -> None:
    from PIL import Image

    Image.fromarray(img).save(path, compress_level=2)


def render_still(run_dir, frame: int = -1, path=None, opts: RenderOptions | None = None) -> np.ndarray:
    """Render one frame (default the last) and optionally save it as PNG; returns the image."""
    run = RunData(run_dir)
    try:
        f = frame + run.n_frames if frame < 0 else frame
        idx = parse_frames(str(f), run.n_frames)
        r = FrameRenderer(run, opts or RenderOptions(), idx)
        img = r.render(0, int(r.frames[0]))
    finally:
        run.close()
    if path is not None:
        from PIL import Image

        Image.fromarray(img).save(path, optimize=True)
    return img
