"""Verbs ``analyze``, ``measure``, ``compare`` and ``plot`` (see ``docs/morphology.md``)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..cores import usable_cores
from ..errors import InputError
from .micrograph import PAGES, PIXEL_SIZE_RANGE_UM, PROJECTIONS, plausible_pixel_size

#: Largest silhouette raster side (pixels): a 8192² grid is 64 M cells, far above what a doublet needs.
MAX_SILHOUETTE_PIXELS = 8192
#: How every morphology.csv that ``analyze`` writes begins: ``force`` replaces only such a file.
MORPHOLOGY_SIGNATURE = b"frame,time,"


def _common(p, writes: bool = True, out_help: str = "output folder"):
    if writes:
        p.add_argument("--out", help=out_help)
        p.add_argument("--force", action="store_true", help="replace existing outputs")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")


def register(sub) -> None:
    p = sub.add_parser("analyze", help="morphology per frame of a run (writes morphology.csv)",
                       description="Measure doublet length, width, contact (neck) length, sin²θ (neck radius / "
                                   "spheroid radius, squared), fusion angle and class, volume, area, density per "
                                   "frame, in 3D and as the silhouette seen along --view.")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--view", default="z", help="view axis of the silhouette: x, y, z (default) or a,b,c")
    p.add_argument("--particle-radius", type=float, default=None,
                   help="ball radius of a particle (default: half the median spacing at rest)")
    p.add_argument("--silhouette-pixels", type=int, default=400,
                   help="pixels across the silhouette's largest extent (default 400)")
    p.add_argument("--no-silhouette", action="store_true", help="3D measures only")
    p.add_argument("--thresholds", default=None,
                   help="sin²θ thresholds none|low|medium|complete (default 0.02,0.25,0.75)")
    p.add_argument("--every", type=int, default=1, help="analyse every N-th frame (default 1)")
    p.add_argument("--radius-um", type=float, default=None, metavar="UM",
                   help="spheroid radius in µm: adds µm columns for a run in simulation units")
    p.add_argument("--hours-per-time", type=float, default=None, metavar="H",
                   help="hours per simulation time unit: adds time_h (default: the run's own, else 1)")
    _common(p, out_help="folder for morphology.csv (default RUN_DIR)")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("measure", help="measure doublets in microscope images (CSV in µm + overlays)",
                       description="Segment the spheroid doublet in each image (TIFF, OME-TIFF, ImageJ "
                                   "hyperstack, PNG, JPEG; 8/16 bit; bright field or fluorescence; files or "
                                   "folders) at the scale of the body, and report length, width and neck in µm, "
                                   "one row per image or frame, with an overlay PNG each.  The pixel size is "
                                   "read from the file (OME, ImageJ, resolution tags) unless --pixel-size.")
    p.add_argument("images", metavar="IMAGES", nargs="+", help="image files or folders")
    p.add_argument("--pixel-size", type=float, default=None, metavar="UM",
                   help="µm per pixel (default: from each file's metadata; needed when a file has none: "
                        "of several files, those without one are skipped and named)")
    p.add_argument("--channel", default=None, metavar="N|NAME",
                   help="channel to measure: index from 0 or a name in the file (default: luminance of RGB, "
                        "maximum over the channels of a stack); checked against all channels together, a "
                        "row that disagrees is not ok")
    p.add_argument("--project", default=None, choices=PROJECTIONS,
                   help="combine the planes (Z) of a stack: max or mean projection")
    p.add_argument("--plane", type=int, default=None, metavar="K", help="use plane K (from 0) of a Z stack")
    p.add_argument("--pages", default="channels", choices=PAGES,
                   help="what the pages of a plain multi-page TIFF are (default channels; OME and ImageJ "
                        "files say it themselves)")
    p.add_argument("--series", action="store_true",
                   help="the image files (sorted by name, f2 before f10) are the frames of one time-lapse")
    p.add_argument("--interval", type=float, default=None, metavar="H",
                   help="hours between frames of a time-lapse (default: from the file's metadata)")
    p.add_argument("--polarity", default="auto", choices=("auto", "dark", "bright"),
                   help="spheroids darker (bright field) or brighter (fluorescence) than the background")
    p.add_argument("--smooth", type=float, default=1.0,
                   help="least Gaussian smoothing in pixels (default 1; raised to the body's scale)")
    p.add_argument("--fixed-smooth", action="store_true",
                   help="smooth by exactly --smooth (no search for the body's scale)")
    p.add_argument("--min-area", type=int, default=200, help="smallest doublet in pixels (default 200)")
    p.add_argument("--min-contrast", type=float, default=4.0,
                   help="least object contrast in noise SDs (default 4)")
    p.add_argument("--no-deblur", action="store_true", help="do not restore a blur-rounded cusped neck")
    p.add_argument("--thresholds", default=None, help="sin²θ class thresholds (default 0.02,0.25,0.75)")
    p.add_argument("--no-overlays", action="store_true", help="skip the overlay PNGs")
    _common(p, out_help="output folder (default: measurements)")
    p.set_defaults(func=cmd_measure)

    p = sub.add_parser("compare", help="in-vitro vs in-silico: Welch t-tests (table 5) and box plots (fig. 21)",
                       description="Group by fusion type and variable; Welch two-sample t-test, Hedges' g and "
                                   "Mann–Whitney U; CSV, Markdown and box plots (PNG, SVG).")
    p.add_argument("--in-vitro", required=True, metavar="CSV", help="measurements (e.g. from `measure`)")
    p.add_argument("--in-silico", required=True, nargs="+", metavar="RUN_DIR",
                   help="run folders (or morphology CSV files)")
    p.add_argument("--in-silico-types", nargs="+", default=None, metavar="TYPE",
                   help="fusion type of each run (none|low|medium|complete), replacing the measured class")
    p.add_argument("--source", default="silhouette", choices=("silhouette", "3d"),
                   help="in-silico measures: silhouette (as a microscope sees it; default) or 3d")
    p.add_argument("--sample", default="last", choices=("last", "all"),
                   help="one sample per run (last frame; default) or every analysed frame")
    p.add_argument("--length-scale", type=float, default=None, metavar="UM",
                   help="µm per simulation length, for runs without physical units")
    p.add_argument("--alpha", type=float, default=0.05, help="significance level (default 0.05)")
    _common(p, out_help="output folder (default: comparison)")
    p.set_defaults(func=cmd_compare, flag_aliases={"run_dirs": "--in-silico", "types": "--in-silico-types"})

    p = sub.add_parser("plot", help="time series of a run's morphology (sin²θ, density, sizes, volume/area, "
                                    "fused body)",
                       description="Plot RUN_DIR/morphology.csv over time (analysing the run first if it has "
                                   "none): sin²θ (paper fig. 22), mean density (fig. 23), doublet length, width "
                                   "and neck, volume and area, and the fused body's volume ratio and overlap "
                                   "fraction (from metrics.csv); PNG (and SVG with --svg) in RUN_DIR/plots.")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--svg", action="store_true", help="also write SVG beside each PNG")
    _common(p, out_help="output folder (default RUN_DIR/plots)")
    p.set_defaults(func=cmd_plot)


# ----------------------------------------------------------------------------------------------- analyze
def cmd_analyze(args) -> int:
    import math

    from ..io import TrajectoryReader
    from ..io.files import atomic_path, replaceable_file, writable_folder
    from .morphology import AnalyzeOptions, analyze_run, parse_view
    from .profile import parse_thresholds

    if args.every < 1:
        raise InputError(f"--every: {args.every}; allowed a positive integer")
    if not 32 <= args.silhouette_pixels <= MAX_SILHOUETTE_PIXELS:
        raise InputError(f"--silhouette-pixels: {args.silhouette_pixels}; allowed 32 to {MAX_SILHOUETTE_PIXELS}")
    if args.particle_radius is not None and not (math.isfinite(args.particle_radius) and args.particle_radius > 0):
        raise InputError(f"--particle-radius: {args.particle_radius}; allowed a positive length")
    for name in ("radius_um", "hours_per_time"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InputError(f"--{name.replace('_', '-')}: {v}; allowed a positive number")
    opts = AnalyzeOptions(view=parse_view(args.view), particle_radius=args.particle_radius,
                          silhouette_pixels=args.silhouette_pixels, silhouette=not args.no_silhouette,
                          thresholds=parse_thresholds(args.thresholds), every=args.every,
                          radius_um=args.radius_um, hours_per_time=args.hours_per_time)
    run_dir = Path(args.run_dir)
    out = Path(args.out) if args.out else run_dir
    final = out / "morphology.csv"
    replaceable_file(final, args.force, signature=MORPHOLOGY_SIGNATURE)  # only our own table is replaced
    # frames are measured on two threads where there are two cores (the second core is idle otherwise)
    df = analyze_run(run_dir, opts, progress=not args.quiet, workers=min(2, usable_cores()))
    writable_folder(out)
    with atomic_path(final) as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    if not args.quiet:
        sys.stderr.write(f"wrote {final} ({len(df)} frames, particle radius {df.attrs['particle_radius']:.4g})\n")
        from .summary import describe

        last = df.iloc[-1].to_dict()
        with TrajectoryReader(run_dir) as traj:
            last["n_spheroids"] = int(traj.spheroid.max()) + 1 if len(traj.spheroid) else 0
        sys.stderr.write(f"last frame analysed ({int(last['frame'])}, time {last['time']:.4g}): "
                         f"{describe(last)}\n")
    return 0


# ----------------------------------------------------------------------------------------------- measure
MEASURE_COLUMNS = ("file", "series", "frame", "time_h", "time_source", "status", "bodies", "doublet_length_um",
                   "doublet_width_um", "contact_length_um", "sin2_theta", "fusion_angle_deg", "aspect_ratio",
                   "projected_area_um2", "volume_um3", "surface_area_um2", "fusion_class", "pixel_size_um",
                   "pixel_size_source", "polarity", "smooth_px", "edge_blur_px", "overlay")


#: the ``fusion_class`` of an outline with no neck: one body, not a fused doublet
ONE_BODY = "single"


def _finite(value, flag: str, allowed: str, low: float, strict: bool) -> None:
    import math

    if value is None:
        return
    ok = math.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        raise InputError(f"{flag}: {value}; allowed {allowed}")


def _check_measure_options(args) -> None:
    """Every option of ``measure``, before any file is opened (one line naming the flag)."""
    _finite(args.pixel_size, "--pixel-size", "a positive number of µm per pixel", 0.0, True)
    if args.pixel_size is not None and not plausible_pixel_size(args.pixel_size):
        lo, hi = PIXEL_SIZE_RANGE_UM
        raise InputError(f"--pixel-size: {args.pixel_size:g}; allowed {lo:g} to {hi:g} µm per pixel")
    _finite(args.smooth, "--smooth", "0 or more pixels", 0.0, False)
    _finite(args.min_contrast, "--min-contrast", "0 or more noise SDs", 0.0, False)
    _finite(args.interval, "--interval", "a positive number of hours", 0.0, True)
    if args.min_area < 1:
        raise InputError(f"--min-area: {args.min_area}; allowed a positive number of pixels")
    if args.plane is not None and args.plane < 0:
        raise InputError(f"--plane: {args.plane}; allowed an index 0, 1, ...")
    if args.plane is not None and args.project is not None:
        raise InputError("--plane: not allowed with --project (one plane or a projection of all)")
    if args.smooth > 1000:
        raise InputError(f"--smooth: {args.smooth}; allowed at most 1000 pixels")


#: largest relative difference in length or width between a chosen channel's outline and all channels'
#: (the accuracy asked of ``measure`` on real images)
CHANNEL_TOLERANCE = 0.05


def _channel_check(m, composite, pixel: float, opts, thresholds, name) -> str:
    """Why a chosen channel's outline is not the body's ("" when it agrees with all channels together).

    One channel of a stack may show only some of the cells (a FUCCI colour marks cells in one phase: a sparse
    ring at the rim), and its outline is then the outline of a sparse speckle, not of the body.  The maximum
    over all channels shows every cell; when the chosen channel's length or width differs from it by more than
    ``CHANNEL_TOLERANCE``, or only one of them has a neck, the row is not ``ok`` (its numbers stay, for
    reading) and the status says so.
    """
    from .image import NoDoublet, measure_image

    try:
        ref = measure_image(composite, pixel, opts, thresholds).measures
    except NoDoublet:
        return ""
    diffs = {"length": m.length / ref.length - 1.0, "width": m.width / ref.width - 1.0}
    worst = max(diffs, key=lambda k: abs(diffs[k]))
    if abs(diffs[worst]) > CHANNEL_TOLERANCE:
        return (f"channel {name} disagrees with all channels together ({worst} {100 * diffs[worst]:+.0f} %): it "
                "shows too few cells to outline the body; measure without --channel or choose another channel")
    if m.has_waist != ref.has_waist:
        return (f"channel {name} disagrees with all channels together (a neck in only one of them): measure "
                "without --channel or choose another channel")
    return ""


def _check_series_frames(headers, own_scale: bool) -> None:
    """Refuse a time-lapse whose frames differ in image size or (``own_scale``: from each file) pixel size."""
    first = headers[0]
    for mg in headers[1:]:
        if (mg.size("Y"), mg.size("X")) != (first.size("Y"), first.size("X")):
            raise InputError(f"--series: frames differ in size: {first.path.name} {first.size('X')}x"
                             f"{first.size('Y')} pixels, {mg.path.name} {mg.size('X')}x{mg.size('Y')}; the "
                             "frames of one time-lapse are taken alike")
        if own_scale and abs(mg.pixel_size / first.pixel_size - 1.0) > 0.01:
            raise InputError(f"--series: frames differ in pixel size: {first.path.name} {first.pixel_size:.4g} "
                             f"µm, {mg.path.name} {mg.pixel_size:.4g} µm; the frames of one time-lapse are taken "
                             "alike (give --pixel-size if the files' metadata are wrong)")


def cmd_measure(args) -> int:
    import numpy as np
    import pandas as pd

    from ..io.files import atomic_path, prepare_output_dir
    from ..progress import progress_bar as tqdm
    from .image import NoDoublet, SegmentOptions, draw_overlay, measure_image
    from .micrograph import (
        collect_images,
        natural_key,
        open_micrograph,
        parse_channel,
        read_micrograph,
        select_channel,
    )
    from .profile import parse_thresholds

    _check_measure_options(args)
    try:
        channel = parse_channel(args.channel)
    except InputError as exc:
        raise InputError(f"--channel: {args.channel!r}; allowed an index 0, 1, ... or a channel name") from exc
    thresholds = parse_thresholds(args.thresholds)
    for item in args.images:
        if not Path(item).exists():
            raise InputError(f"IMAGES: {item} not found")
    files = collect_images(args.images)
    if not files:
        raise InputError(f"IMAGES: no .tif/.tiff/.png/.jpg/.jpeg files in {' '.join(args.images)}")
    if args.series:      # the frames of a time-lapse in the natural order of their names (f2 before f10)
        files = sorted(files, key=natural_key)
    # every file's header, channel, planes and scale, before any work
    headers = []
    for f in files:
        mg = open_micrograph(f, args.pages)
        try:
            select_channel(mg, channel)
        except InputError as exc:
            raise InputError(f"--channel: {exc}") from None
        if args.plane is not None and args.plane >= mg.size("Z"):
            raise InputError(f"--plane: {args.plane} out of range for {f.name} ({mg.size('Z')} plane(s))")
        if mg.size("Z") > 1 and args.project is None and args.plane is None:
            raise InputError(f"--project: {f.name} holds {mg.size('Z')} planes; pass --project max|mean or "
                             "--plane K")
        read_micrograph(f, channel=channel, project=args.project, plane=args.plane, pages=args.pages)
        headers.append(mg)             # decoded once here (a truncated file fails now), again for the work
    skipped = []
    if args.pixel_size is None:
        lacking = [mg for mg in headers if mg.pixel_size is None]
        if lacking and (args.series or len(lacking) == len(headers)):
            # a time-lapse needs every frame's scale; a lone file or a folder of unscaled files has nothing
            # to measure
            names = [mg.path.name + (f" ({mg.scale_note})" if mg.scale_note else "") for mg in lacking]
            more = f" and {len(lacking) - 3} more" if len(lacking) > 3 else ""
            raise InputError(f"--pixel-size: needed (µm per pixel): no pixel size in the metadata of "
                             f"{', '.join(names[:3])}{more}")
        # several files, some with their scale: those are measured, the others listed as skipped
        skipped = lacking
        headers = [mg for mg in headers if mg.pixel_size is not None]
    if args.series and any(mg.size("T") > 1 for mg in headers):
        raise InputError("--series: the files are frames of one time-lapse, but some hold several frames "
                         "themselves; measure such a stack on its own")
    if args.series:
        _check_series_frames(headers, args.pixel_size is None)
    opts = SegmentOptions(polarity=args.polarity, smooth=args.smooth, min_area=args.min_area,
                          min_contrast=args.min_contrast, deblur_neck=not args.no_deblur,
                          auto_scale=not args.fixed_smooth)
    out = prepare_output_dir(args.out or "measurements", args.force)
    rows = []
    for mg in skipped:
        row = dict.fromkeys(MEASURE_COLUMNS, np.nan)
        row.update({"file": str(mg.path), "frame": 0, "series": "", "time_source": "none",
                    "pixel_size_source": "none",
                    "status": "skipped: no pixel size in the file" + (f" ({mg.scale_note})" if mg.scale_note
                                                                     else "") + "; give --pixel-size"})
        rows.append(row)
    if skipped and not args.quiet:
        names = ", ".join(mg.path.name for mg in skipped[:5]) + (f" and {len(skipped) - 5} more"
                                                                if len(skipped) > 5 else "")
        sys.stderr.write(f"skipped {len(skipped)} file(s) without a pixel size (give --pixel-size): {names}\n")
    used_names: set[str] = set()
    series_name = Path(args.images[0]).name if args.series else None
    for k_file, mg in enumerate(tqdm(headers, disable=args.quiet, desc="measure", unit="file")):
        f = mg.path
        # a chosen channel of several is checked against all of them together (see _channel_check)
        several = channel is not None and (mg.size("C") > 1 or mg.size("S") in (3, 4))
        mg = read_micrograph(f, channel=channel, project=args.project, plane=args.plane, pages=args.pages)
        composite = (read_micrograph(f, channel=None, project=args.project, plane=args.plane, pages=args.pages)
                     if several else None)
        pixel = args.pixel_size if args.pixel_size is not None else mg.pixel_size
        source = "option" if args.pixel_size is not None else mg.pixel_size_source
        n_frames = len(mg.frames)
        for k, img in enumerate(mg.frames):
            frame = k_file if args.series else k
            row = dict.fromkeys(MEASURE_COLUMNS, np.nan)
            row.update({"file": str(f), "frame": frame, "pixel_size_um": pixel, "pixel_size_source": source,
                        "series": series_name if args.series else (f.name if n_frames > 1 else "")})
            if args.interval is not None:
                row.update({"time_h": frame * args.interval, "time_source": "interval"})
            elif mg.frame_interval_h is not None and n_frames > 1:
                row.update({"time_h": frame * mg.frame_interval_h, "time_source": mg.time_source})
            else:
                row["time_source"] = "none"
            try:
                res = measure_image(img, pixel, opts, thresholds)
            except NoDoublet as exc:
                row["status"] = str(exc)
                rows.append(row)
                continue
            m = res.measures
            disagreement = (_channel_check(m, composite.frames[k], pixel, opts, thresholds, args.channel)
                            if composite is not None else "")
            # no neck: one round body (a single spheroid, or a doublet fused into one: an image cannot tell),
            # not a doublet with a contact, so no contact length, sin^2(theta), fusion angle or class
            one = not m.has_waist
            row.update({"status": disagreement or "ok", "bodies": 1 if one else 2, "doublet_length_um": m.length,
                        "doublet_width_um": m.width, "contact_length_um": np.nan if one else m.contact,
                        "sin2_theta": np.nan if one else m.sin2_theta,
                        "fusion_angle_deg": np.nan if one else m.fusion_angle_deg, "aspect_ratio": m.aspect_ratio,
                        "projected_area_um2": m.projected_area, "volume_um3": m.volume_of_revolution,
                        "surface_area_um2": m.area_of_revolution,
                        "fusion_class": ONE_BODY if one else m.fusion_class,
                        "polarity": res.diagnostics.get("polarity"), "smooth_px": res.diagnostics.get("smooth_px"),
                        "edge_blur_px": res.diagnostics.get("edge_blur_px")})
            if not args.no_overlays:
                base = f.stem if n_frames == 1 else f"{f.stem}_t{k:04d}"
                stem, j = base, 1
                while stem in used_names:
                    j += 1
                    stem = f"{base}_{j}"
                used_names.add(stem)
                final = out / "overlays" / f"{stem}_overlay.png"
                title = f.name if n_frames == 1 else f"{f.name} frame {k}"
                with atomic_path(final) as tmp:
                    draw_overlay(res, tmp, title=title)
                row["overlay"] = str(final.relative_to(out))
            rows.append(row)
    df = pd.DataFrame(rows, columns=list(MEASURE_COLUMNS))
    flagged = df["status"].astype(str).str.startswith("channel ")
    if flagged.any():     # also when quiet: numbers that are not trustworthy must not pass unnoticed
        sys.stderr.write(f"warning: {int(flagged.sum())} row(s) not ok: {df.loc[flagged, 'status'].iloc[0]}\n")
    with atomic_path(out / "measurements.csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    n_ok = int((df["status"] == "ok").sum())
    if not args.quiet:
        sys.stderr.write(f"wrote {out / 'measurements.csv'}: {n_ok} measured, {len(df) - n_ok - len(skipped)} "
                         f"without a doublet, {len(skipped)} skipped\n")
    return 0


# ----------------------------------------------------------------------------------------------- compare
def cmd_compare(args) -> int:
    from ..io.files import atomic_path, check_output_dir, prepare_output_dir
    from .plots import box_plots
    from .stats import VARIABLES, compare_tables, in_silico_samples, read_in_vitro, to_markdown

    if not 0 < args.alpha < 1:
        raise InputError(f"--alpha: {args.alpha}; allowed a number in (0, 1)")
    if args.length_scale is not None and not args.length_scale > 0:
        raise InputError(f"--length-scale: {args.length_scale}; allowed a positive number of µm")
    vitro = read_in_vitro(args.in_vitro)
    # the output folder is checked before the runs are analysed (minutes), so a refusal comes at once
    check_output_dir(args.out or "comparison", args.force, inputs=[args.in_vitro, *args.in_silico])
    for rd in args.in_silico:
        if not (Path(rd).is_dir() or (Path(rd).is_file() and rd.endswith(".csv"))):
            raise InputError(f"--in-silico: {rd} is not a run folder or a morphology CSV")
    silico = in_silico_samples(args.in_silico, source=args.source, sample=args.sample,
                               length_scale=args.length_scale, types=args.in_silico_types,
                               progress=not args.quiet)
    table = compare_tables(vitro, silico, alpha=args.alpha)
    out = prepare_output_dir(args.out or "comparison", args.force, inputs=[args.in_vitro, *args.in_silico],
                             purpose="compare")
    with atomic_path(out / "comparison.csv") as tmp:
        table.to_csv(tmp, index=False, float_format="%.6g")
    with atomic_path(out / "comparison.md") as tmp:
        tmp.write_text(to_markdown(table, args.alpha), encoding="utf-8")
    with atomic_path(out / "in_silico_samples.csv") as tmp:
        silico.to_csv(tmp, index=False, float_format="%.6g")
    box_plots(vitro, silico, VARIABLES, out)
    if not args.quiet:
        sys.stderr.write(f"wrote {out}/ (comparison.csv, comparison.md, boxplots.png, boxplots.svg)\n")
    return 0


# -------------------------------------------------------------------------------------------------- plot
def cmd_plot(args) -> int:
    import pandas as pd

    from ..io.files import prepare_output_dir
    from .morphology import analyze_run
    from .plots import add_engine_metrics, time_series

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise InputError(f"RUN_DIR: {run_dir} is not a folder")
    csv = run_dir / "morphology.csv"
    if csv.exists():
        from ..io.files import input_file

        input_file(csv, "run_dir")  # a FIFO or device would block for ever
        try:
            df = pd.read_csv(csv)
        except Exception as exc:
            raise InputError(f"RUN_DIR: {csv} is not a readable CSV ({exc})") from None
        for col in ("time", "volume", "area"):
            if col not in df.columns:
                raise InputError(f"RUN_DIR: {csv.name} lacks the column '{col}'; rerun `spherofuse analyze`")
    else:
        df = analyze_run(run_dir, progress=not args.quiet)
    if len(df) == 0:
        raise InputError(f"RUN_DIR: {csv} holds no frames")
    notes: list[tuple[str, bool]] = []      # why the fused body's columns from metrics.csv are missing or incomplete
    df = add_engine_metrics(df, run_dir / "metrics.csv", notes)   # the fused body's volume and overlap, by frame
    out = prepare_output_dir(args.out or run_dir / "plots", args.force, inputs=[run_dir], purpose="plot")
    skipped: list[str] = []
    files = time_series(df, out, title=run_dir.name, formats=("png", "svg") if args.svg else ("png",),
                        skipped=skipped)
    # why the fused-body plot is missing or drawn with gaps: a defect of metrics.csv (unreadable, values that
    # are not numbers) is a warning, said even with -q; a run without those metrics is said as progress is
    body_why = "; ".join(text for text, _ in notes)
    defects = [text for text, defect in notes if defect]
    if defects:
        what = "skipped body" if "body" in skipped else "body"
        sys.stderr.write(f"warning: {what}: {'; '.join(defects)}\n")
    if not args.quiet:
        rest = [s for s in skipped if s != "body" or not body_why]
        if rest:
            sys.stderr.write(f"skipped {', '.join(rest)}: no data for this run\n")
        if "body" in skipped and body_why and not defects:
            sys.stderr.write(f"skipped body: {body_why}\n")
        sys.stderr.write(f"wrote {len(files)} files to {out}/\n")
    return 0
