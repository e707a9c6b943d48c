"""Microscopy files as they come: planes, channels and frames of TIFF / OME-TIFF / ImageJ stacks, PNG, JPEG.

:func:`open_micrograph` checks a file's header (what it holds, its size, its scale) without decoding the
pixels; :func:`read_micrograph` returns the grey frames to measure.  What each axis of a file means:

- OME-TIFF and ImageJ hyperstacks name their axes (``T`` time, ``Z`` planes, ``C`` channels, ``S`` samples
  of an RGB pixel); tifffile reads them.
- A plain multi-page TIFF (``I``: pages with no stated meaning, as MATLAB and many confocal exports write a
  channel stack) is read as channels unless ``pages`` says ``planes`` or ``frames``.

Channels: ``channel`` picks one (an index, or a name from the OME metadata or ImageJ labels); without it RGB
pixels give the luminance and a channel stack the maximum over its channels (each scaled by its type's
range), as a composite shows them.  Planes: ``project`` (``max`` or ``mean``) or ``plane`` (an index); a stack
of several planes needs one of them.  Frames: every frame is measured (a time-lapse).

Scale (µm per pixel), in this order:

1. OME ``PhysicalSizeX`` with its unit (source ``ome``);
2. ImageJ's ``unit`` with the resolution tag (``imagej``).  An OME size or ImageJ unit that is not a length
   in a known unit (ImageJ's ``pixel``, say) gives no scale (``--pixel-size`` is then needed, and the error
   says why): the resolution tag is not read on its own then, since it counts pixels per that unit;
3. the TIFF resolution tag with its unit (centimetre or inch; ``tiff-resolution``; unit NONE, like an empty
   ImageJ unit, states no length and gives no scale).  A resolution in inch
   coarser than 1000 pixels per inch (more than 25.4 µm per pixel) is a screen or print density, not a
   microscope's scale; when its value read as pixels per µm gives 0.05-50 µm per pixel it is taken so
   (``tiff-resolution-per-um``: software such as MATLAB writes pixels per µm and leaves the unit tag at its
   default, inch), otherwise it is ignored;
4. a PNG's ``pHYs`` density, as 3 (``png-density``).

A file whose pixels are not square (x and y sizes differ by more than 1 %) is refused: the outline would be
measured distorted.

Time between frames: OME ``TimeIncrement`` (or the planes' ``DeltaT``) with its unit, or ImageJ's
``finterval`` (seconds).
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError

IMAGE_SUFFIXES = (".tif", ".tiff", ".png", ".jpg", ".jpeg")
PAGES = ("channels", "planes", "frames")
PROJECTIONS = ("max", "mean")
#: more pixels than this in one file is refused before reading (about 4 GB of 16-bit pixels)
MAX_PIXELS = 2_000_000_000
_LENGTH_UNITS_UM = {"m": 1e6, "cm": 1e4, "mm": 1e3, "µm": 1.0, "μm": 1.0, "um": 1.0, "micron": 1.0,
                    "microns": 1.0, "micrometer": 1.0, "micrometre": 1.0, "nm": 1e-3, "pm": 1e-6}
_TIME_UNITS_H = {"h": 1.0, "hour": 1.0, "hours": 1.0, "min": 1 / 60, "minute": 1 / 60, "minutes": 1 / 60,
                 "s": 1 / 3600, "sec": 1 / 3600, "second": 1 / 3600, "seconds": 1 / 3600, "ms": 1 / 3.6e6,
                 "µs": 1 / 3.6e9, "d": 24.0, "day": 24.0}


@dataclass
class Micrograph:
    """What a file holds (from its header), and after :func:`read_micrograph` its grey frames.

    Attributes
    ----------
    path : the file
    axes : axis letters of the pixel array (tifffile's: T Z C S Y X, I for unnamed pages, Q unknown)
    shape : the pixel array's shape
    dtype : its type
    pixel_size : µm per pixel from the file (None when the file states none)
    pixel_size_source : where it came from (``ome``, ``imagej``, ``tiff-resolution``, ``tiff-resolution-per-um``,
        ``png-density``) or ``none``
    frame_interval_h : hours between frames from the file (None when not stated)
    time_source : ``ome``, ``imagej`` or ``none``
    channel_names : names of the channels (OME ``Channel Name`` or ImageJ labels) when the file gives them
    scale_note : why the file's metadata gives no scale although it states one (e.g. an ImageJ unit that is
        not a length); empty otherwise
    frames : the grey frames in [0, 1] (filled by :func:`read_micrograph`)
    """

    path: Path
    axes: str
    shape: tuple
    dtype: np.dtype
    pixel_size: float | None = None
    pixel_size_source: str = "none"
    frame_interval_h: float | None = None
    time_source: str = "none"
    channel_names: list = field(default_factory=list)
    scale_note: str = ""
    frames: list = field(default_factory=list)

    def size(self, letter: str) -> int:
        """Length of the axis ``letter`` (1 when absent)."""
        return int(self.shape[self.axes.index(letter)]) if letter in self.axes else 1


def _fail(path: Path, why: str) -> InputError:
    return InputError(f"image: {path.name}: {why}")


def _first_line(exc: Exception, path: Path) -> str:
    """The decoder's reason, on one line, with the file named by its name only (it is in the message)."""
    msg = str(exc).splitlines()[0] if str(exc).strip() else type(exc).__name__
    msg = msg.replace(f"'{path}'", "the file").replace(str(path), "the file")
    # Pillow says "cannot identify image file '<path>'": not "... image file the file"
    msg = msg.replace("image file the file", "the file as an image")
    return msg[:120]


def _check_file(path: Path) -> None:
    try:
        st = path.stat()
    except OSError:
        raise InputError(f"image: {path} does not exist") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"image: {path} is a folder, not an image file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"image: {path} is not a regular file (a pipe, socket or device)")
    if st.st_size == 0:
        raise _fail(path, "the file is empty")
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise _fail(path, f"unknown suffix {path.suffix!r}; allowed {', '.join(IMAGE_SUFFIXES)}")


#: µm per pixel a scale may have (1 pm to 1 m): beyond it a pixel size is a unit or metadata error, and areas and
#: volumes (pixel size cubed) would overflow or underflow
PIXEL_SIZE_RANGE_UM = (1e-6, 1e6)


def plausible_pixel_size(size: float) -> bool:
    """Whether ``size`` µm per pixel lies in :data:`PIXEL_SIZE_RANGE_UM` (and is finite)."""
    lo, hi = PIXEL_SIZE_RANGE_UM
    return bool(np.isfinite(size) and lo <= size <= hi)


def open_micrograph(path: str | os.PathLike, pages: str = "channels") -> Micrograph:
    """Read a file's header: axes, shape, type, scale and frame interval (no pixels are decoded).

    Raises
    ------
    InputError
        Naming the file, when it is missing, not a regular file, empty, not an image, or claims more than
        :data:`MAX_PIXELS` pixels.
    """
    if pages not in PAGES:
        raise InputError(f"pages: {pages!r}; allowed {', '.join(PAGES)}")
    path = Path(path)
    _check_file(path)
    if path.suffix.lower() in (".tif", ".tiff"):
        mg = _open_tiff(path, pages)
    else:
        mg = _open_pil(path)
    n = int(np.prod(mg.shape, dtype=np.float64))
    if n > MAX_PIXELS:
        raise _fail(path, f"claims {'x'.join(map(str, mg.shape))} pixels (more than {MAX_PIXELS:,}); "
                          "crop or split it")
    if mg.size("Y") < 8 or mg.size("X") < 8:
        raise _fail(path, f"{mg.size('Y')}x{mg.size('X')} pixels is too small for an image of a doublet")
    if np.dtype(mg.dtype).kind not in "uifb":
        raise _fail(path, f"pixel type {mg.dtype} is not a grey level")
    if mg.pixel_size is not None and not plausible_pixel_size(mg.pixel_size):
        lo, hi = PIXEL_SIZE_RANGE_UM
        mg.scale_note = (f"its {mg.pixel_size_source} pixel size {mg.pixel_size:g} µm is outside {lo:g} to {hi:g} µm "
                         "per pixel")
        mg.pixel_size, mg.pixel_size_source = None, "none"
    return mg


def _open_pil(path: Path) -> Micrograph:
    from PIL import Image

    try:
        with Image.open(path) as im:
            w, h = im.size
            mode = im.mode
            n_frames = int(getattr(im, "n_frames", 1))
            dpi = im.info.get("dpi")
    except Exception as exc:  # any decoder failure is a bad file
        raise _fail(path, f"could not be read ({_first_line(exc, path)})") from None
    bands = {"1": 1, "L": 1, "P": 3, "I": 1, "I;16": 1, "I;16B": 1, "F": 1, "LA": 2, "RGB": 3, "RGBA": 4,
             "RGBX": 4, "CMYK": 3, "YCbCr": 3, "PA": 4}.get(mode)   # CMYK is decoded to RGB (_read_pixels)
    if bands is None:
        raise _fail(path, f"colour mode {mode} is not supported")
    dtype = np.dtype(np.uint16) if mode.startswith("I;16") else (np.dtype(np.float32) if mode == "F" else
                                                                 np.dtype(np.uint8))
    axes, shape = ("YX", (h, w)) if bands == 1 else ("YXS", (h, w, bands))
    if n_frames > 1:
        axes, shape = "T" + axes, (n_frames,) + shape
    mg = Micrograph(path=path, axes=axes, shape=shape, dtype=dtype)
    if dpi:
        size, src = _scale_from_resolution(float(dpi[0]), "inch")
        if size is not None:
            mg.pixel_size, mg.pixel_size_source = size, "png-density"
            if len(dpi) > 1:
                _check_square(path, size, _scale_from_resolution(float(dpi[1]), "inch")[0])
    return mg


@contextlib.contextmanager
def _quiet_tifffile():
    """Hold back tifffile's own log warnings about a damaged file: the one-line error says what failed."""
    import logging

    log = logging.getLogger("tifffile")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def _open_tiff(path: Path, pages: str) -> Micrograph:
    import tifffile

    try:
        with _quiet_tifffile(), tifffile.TiffFile(path) as tif:
            if not tif.series:
                raise ValueError("no image series")
            series = tif.series[0]
            axes, shape, dtype = series.axes, tuple(series.shape), np.dtype(series.dtype)
            page = tif.pages[0]
            rgb = int(page.photometric) == 2
            tags = {t.name: t.value for t in page.tags.values()
                    if t.name in ("XResolution", "YResolution", "ResolutionUnit")}
            ome = tif.ome_metadata if tif.is_ome else None
            ij = tif.imagej_metadata if tif.is_imagej else None
    except Exception as exc:  # any decoder failure is a bad file
        raise _fail(path, f"could not be read ({_first_line(exc, path)})") from None
    # unnamed page axes: what ``pages`` says they are
    letter = {"channels": "C", "planes": "Z", "frames": "T"}[pages]
    axes = "".join(letter if a in "IQ" else a for a in axes)
    if "S" in axes and not rgb and "C" not in axes:     # samples of a grey (not RGB) pixel: channels last
        axes = axes.replace("S", "C")
    if len(set(axes)) != len(axes):
        raise _fail(path, f"axes {series.axes} repeat a meaning; pass another pages= reading")
    mg = Micrograph(path=path, axes=axes, shape=shape, dtype=dtype)
    if ome:
        _ome_metadata(mg, ome)
    if mg.pixel_size is None and not mg.scale_note and ij:
        _imagej_metadata(mg, ij, tags)
    elif ij and mg.frame_interval_h is None:
        _imagej_metadata(mg, ij, tags, scale=False)
    # the resolution tag is read on its own only when no OME or ImageJ unit said what it means (an ImageJ
    # file's tag counts pixels per its own unit, which may be no length at all)
    if mg.pixel_size is None and not mg.scale_note and "XResolution" in tags:
        value = _ratio(tags["XResolution"])
        unit = {1: "none", 2: "inch", 3: "cm"}.get(int(tags.get("ResolutionUnit", 2)), "none")
        if unit == "none":     # TIFF's unit NONE: pixels per no stated length, an aspect ratio, not a scale
            mg.scale_note = "its TIFF resolution unit is NONE, which states no length"
            return mg
        size, src = _scale_from_resolution(value, unit)
        if size is not None:
            mg.pixel_size, mg.pixel_size_source = size, src
            if "YResolution" in tags:
                _check_square(path, size, _scale_from_resolution(_ratio(tags["YResolution"]), unit)[0])
    return mg


def _ratio(res) -> float:
    """A TIFF RATIONAL tag value (numerator, denominator) or a number, as a float (0 when undefined)."""
    if isinstance(res, tuple):
        return res[0] / res[1] if len(res) == 2 and res[1] else 0.0
    try:
        return float(res)
    except (TypeError, ValueError):
        return 0.0


def _check_square(path: Path, x_um: float | None, y_um: float | None) -> None:
    """Refuse a file whose pixels are not square: the outline would be measured distorted."""
    if x_um is not None and y_um is not None and abs(y_um / x_um - 1.0) > 0.01:
        raise _fail(path, f"its pixels are not square ({x_um:.4g} µm wide, {y_um:.4g} µm high); resample it "
                          "to square pixels first")


def _scale_from_resolution(pixels_per_unit: float, unit: str) -> tuple[float | None, str]:
    """µm per pixel from a resolution (pixels per ``unit``: ``cm``, ``inch`` or ``none``), see the module."""
    if not (np.isfinite(pixels_per_unit) and pixels_per_unit > 0):
        return None, "none"
    if unit == "cm":
        size = 1e4 / pixels_per_unit
        return (size, "tiff-resolution") if 1e-3 <= size <= 1e3 else (None, "none")
    if unit == "inch":
        size = 25400.0 / pixels_per_unit
        if 1e-3 <= size <= 25.4:
            return size, "tiff-resolution"
    if unit != "inch":
        return None, "none"
    per_um = 1.0 / pixels_per_unit
    if pixels_per_unit != 1.0 and 0.05 <= per_um <= 50.0:
        return per_um, "tiff-resolution-per-um"
    return None, "none"


def _length_um(value, unit: str | None) -> float | None:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    f = _LENGTH_UNITS_UM.get((unit or "µm").strip().replace("\\u00B5", "µ"))
    return v * f if f is not None and np.isfinite(v) and v > 0 else None


def _ome_metadata(mg: Micrograph, xml: str) -> None:
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(xml)
    except ET.ParseError:
        return
    pixels = next((e for e in root.iter() if e.tag.endswith("}Pixels") or e.tag == "Pixels"), None)
    if pixels is None:
        return
    size = _length_um(pixels.get("PhysicalSizeX"), pixels.get("PhysicalSizeXUnit"))
    if size is not None:
        mg.pixel_size, mg.pixel_size_source = size, "ome"
        _check_square(mg.path, size, _length_um(pixels.get("PhysicalSizeY"), pixels.get("PhysicalSizeYUnit")))
    elif pixels.get("PhysicalSizeX") is not None:
        value, unit = pixels.get("PhysicalSizeX"), pixels.get("PhysicalSizeXUnit", "µm")
        if _length_um(1.0, unit) is None:
            mg.scale_note = (f"its OME PhysicalSizeXUnit {unit!r} is not one of the length units "
                             f"{', '.join(_LENGTH_UNITS_UM)}")
        else:
            mg.scale_note = f"its OME PhysicalSizeX {value!r} {unit} is not a positive length"
    mg.channel_names = [c.get("Name") or "" for c in pixels if c.tag.endswith("Channel")]
    dt = pixels.get("TimeIncrement")
    unit = pixels.get("TimeIncrementUnit", "s")
    if dt is None:       # the planes' DeltaT: the mean step between the first channel's successive frames
        stamps = sorted({float(p.get("DeltaT")) for p in pixels if p.tag.endswith("Plane") and p.get("DeltaT")
                         and p.get("TheC", "0") == "0" and p.get("TheZ", "0") == "0"})
        if len(stamps) > 1:
            dt = (stamps[-1] - stamps[0]) / (len(stamps) - 1)
            unit = next((p.get("DeltaTUnit", "s") for p in pixels if p.tag.endswith("Plane")), "s")
    try:
        h = float(dt) * _TIME_UNITS_H[unit] if dt is not None else None
    except (ValueError, KeyError):
        h = None
    if h is not None and np.isfinite(h) and h > 0:
        mg.frame_interval_h, mg.time_source = h, "ome"


def _imagej_metadata(mg: Micrograph, ij: dict, tags: dict, scale: bool = True) -> None:
    labels = ij.get("Labels")
    if isinstance(labels, (list, tuple)) and mg.size("C") > 1 and len(labels) >= mg.size("C"):
        mg.channel_names = [str(s) for s in labels[:mg.size("C")]]
    unit = str(ij.get("unit", "")).strip()
    if scale and "unit" in ij and "XResolution" in tags:
        ppu = _ratio(tags["XResolution"])
        if not unit:      # ImageJ writes the unit it calibrated in; an empty one says no length
            mg.scale_note = "its ImageJ unit is empty, which states no length"
        elif _length_um(1.0, unit) is None:
            mg.scale_note = f"its ImageJ unit {unit!r} is not one of the length units {', '.join(_LENGTH_UNITS_UM)}"
        elif not (np.isfinite(ppu) and ppu > 0):
            mg.scale_note = f"its resolution tag is {ppu:g} pixels per {unit}"
        else:
            size = _length_um(1.0 / ppu, unit)
            mg.pixel_size, mg.pixel_size_source = size, "imagej"
            ppu_y = _ratio(tags.get("YResolution", 0.0))
            _check_square(mg.path, size, _length_um(1.0 / ppu_y, unit) if ppu_y > 0 else None)
    fi = ij.get("finterval")
    try:
        fi = float(fi) if fi is not None else None
    except (TypeError, ValueError):
        fi = None
    if fi is not None and np.isfinite(fi) and fi > 0:
        mg.frame_interval_h, mg.time_source = fi / 3600.0, "imagej"


def parse_channel(text: str | None) -> int | str | None:
    """``--channel`` text: an index (0, 1, ...) or a channel name."""
    if text is None:
        return None
    t = str(text).strip()
    if re.fullmatch(r"[+-]?\d+", t):
        k = int(t)
        if k < 0:
            raise InputError(f"channel: {k}; allowed an index 0, 1, ... or a channel name")
        return k
    if not t:
        raise InputError("channel: empty; allowed an index 0, 1, ... or a channel name")
    return t


def select_channel(mg: Micrograph, channel: int | str | None) -> int | None:
    """Index of the channel to use (None: luminance or the maximum over channels); checks it exists."""
    if channel is None:
        return None
    if isinstance(channel, str):
        names = [s.lower() for s in mg.channel_names]
        if channel.lower() not in names:
            have = ", ".join(mg.channel_names) if mg.channel_names else "none (the file names no channels)"
            raise _fail(mg.path, f"no channel named {channel!r}; named channels: {have}")
        same = [k for k, s in enumerate(names) if s == channel.lower()]
        if len(same) > 1:        # which one is meant is not ours to guess
            raise _fail(mg.path, f"channel name {channel!r} is ambiguous: channels {', '.join(map(str, same))} "
                                 "bear it; give the channel by its index")
        return same[0]
    if "S" in mg.axes and mg.size("S") in (3, 4) and mg.size("C") == 1:
        n = 3
    elif "C" in mg.axes:
        n = mg.size("C")
    else:
        n = 1
    if channel >= n:
        allowed = f"0 to {n - 1}" if n > 1 else "none (one channel; leave channel out)"
        raise _fail(mg.path, f"channel {channel} out of range; this image has {n} channel(s): allowed {allowed}")
    return channel


def read_micrograph(path: str | os.PathLike, channel: int | str | None = None, project: str | None = None,
                    plane: int | None = None, pages: str = "channels") -> Micrograph:
    """Header and grey frames (2D float arrays in [0, 1], one per time point) of an image file.

    Raises
    ------
    InputError
        Naming the file, when it cannot be read, lacks the channel or plane asked for, holds several planes
        and neither ``project`` nor ``plane`` is given, or holds non-finite values.
    """
    if project is not None and project not in PROJECTIONS:
        raise InputError(f"project: {project!r}; allowed {', '.join(PROJECTIONS)}")
    mg = open_micrograph(path, pages)
    ch = select_channel(mg, channel)
    nz = mg.size("Z")
    if plane is not None and not 0 <= plane < nz:
        raise _fail(mg.path, f"plane {plane} out of range; this image has {nz} plane(s)")
    if nz > 1 and project is None and plane is None:
        raise _fail(mg.path, f"holds {nz} planes; choose a projection (project max or mean) or one plane")
    arr = _read_pixels(mg)
    axes = mg.axes
    if arr.shape != tuple(mg.shape):
        raise _fail(mg.path, f"pixel data {arr.shape} differ from the header {tuple(mg.shape)}")
    if arr.dtype == bool:
        arr = arr.astype(np.uint8) * 255
    scale = float(np.iinfo(arr.dtype).max) if arr.dtype.kind in "ui" else 1.0
    if arr.dtype.kind == "f" and np.all(np.isfinite(arr)):
        lo, hi = float(arr.min()), float(arr.max())
        if (lo < 0.0 or hi > 1.0) and hi > lo:
            # float pixels in another range (raw counts, an offset): the file's own min..max is the grey
            # range (one range for all frames, so a time-lapse keeps its brightness), not a clip to [0, 1]
            arr = (arr.astype(np.float64) - lo) / (hi - lo)
    # order the axes T, Z, C, S, Y, X (absent ones length 1)
    order = "TZCSYX"
    for a in order:
        if a not in axes:
            arr = np.expand_dims(arr, -1)
            axes = axes + a
    arr = np.transpose(arr, [axes.index(a) for a in order])           # (T, Z, C, S, Y, X)
    rgb = arr.shape[3] in (3, 4)
    on_samples = rgb and arr.shape[2] == 1          # the channel index picks a colour of RGB pixels
    frames = []
    for t in range(arr.shape[0]):
        stack = arr[t] if plane is None else arr[t, plane:plane + 1]
        stack = stack.astype(np.float64) / scale                        # (Z, C, S, Y, X)
        z = stack.max(axis=0) if project == "max" else stack.mean(axis=0)      # (C, S, Y, X)
        if rgb:
            z = z[:, :3]
            if on_samples and ch is not None:
                g = z[0, ch]
            else:
                g = np.tensordot(np.array([0.2125, 0.7154, 0.0721]), z, axes=([0], [1]))   # (C, Y, X)
                g = g[ch] if ch is not None else g.max(axis=0)
        else:
            z = z[:, 0] if z.shape[1] <= 2 else z.max(axis=1)         # (C, Y, X): grey (+ alpha)
            g = z[ch] if ch is not None else z.max(axis=0)
        if not np.all(np.isfinite(g)):
            raise _fail(mg.path, "holds non-finite values")
        frames.append(np.clip(g, 0.0, 1.0) if arr.dtype.kind == "f" else g)
    mg.frames = frames
    return mg


def _read_pixels(mg: Micrograph) -> np.ndarray:
    try:
        if mg.path.suffix.lower() in (".tif", ".tiff"):
            import tifffile
            with _quiet_tifffile(), tifffile.TiffFile(mg.path) as tif:
                arr = tif.series[0].asarray()
        else:
            import imageio.v3 as iio
            from PIL import Image

            with Image.open(mg.path) as im:
                # CMYK (print) JPEGs decode to 4 bands that are no RGBA: converted to RGB by Pillow
                kw = {"mode": "RGB"} if im.mode in ("CMYK", "YCbCr") else {}
            arr = iio.imread(mg.path, index=None, **kw) if "T" in mg.axes else iio.imread(mg.path, **kw)
    except Exception as exc:  # any decoder failure is a bad file
        raise _fail(mg.path, f"could not be read ({_first_line(exc, mg.path)})") from None
    arr = np.asarray(arr)
    if arr.dtype.kind == "O" or arr.size == 0:
        raise _fail(mg.path, "holds no pixel data")
    if mg.path.suffix.lower() not in (".tif", ".tiff"):     # PIL palette/bilevel decode to other band counts
        want = mg.shape
        if arr.ndim == len(want) - 1 and want[-1] == 3 and "S" in mg.axes:
            arr = np.repeat(arr[..., None], 3, axis=-1)
        elif arr.ndim == len(want) and arr.shape[-1] != want[-1] and "S" in mg.axes:
            mg.shape = arr.shape
    return arr


def natural_key(path: Path) -> list:
    """Sort key of a file name with its runs of digits read as numbers: ``f2`` before ``f10``."""
    return [(0, int(part), "") if part.isdigit() else (1, 0, part.lower())
            for part in re.split(r"(\d+)", path.name) if part]


def collect_images(inputs: list[str]) -> list[Path]:
    """Expand files and folders (non-recursive; .tif .tiff .png .jpg .jpeg) into a file list.

    A folder's files come in natural order of their names (``f2`` before ``f10``); files given keep their
    order.  A file named twice (directly, through a folder, or by another path to it) is listed once.
    """
    files: list[Path] = []
    seen: set = set()
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            found = sorted((q for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_SUFFIXES),
                           key=natural_key)
        else:
            found = [p]
        for q in found:
            key = _identity(q)
            if key not in seen:
                seen.add(key)
                files.append(q)
    return files


def _identity(path: Path):
    """What makes two paths the same file: device and inode when it exists, else the resolved path."""
    try:
        st = path.stat()
        return (st.st_dev, st.st_ino)
    except OSError:
        return str(path.resolve())
