"""Verbs ``analyze``, ``measure``, ``compare`` and ``plot`` (see ``docs/morphology.md``)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError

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
                       description="Segment the spheroid doublet in each image (TIFF/PNG/JPEG, 8/16 bit, bright "
                                   "field or fluorescence; files or folders) and report length, width and neck "
                                   "in µm, with an overlay PNG per image.")
    p.add_argument("images", metavar="IMAGES", nargs="+", help="image files or folders")
    p.add_argument("--pixel-size", type=float, required=True, metavar="UM", help="µm per pixel")
    p.add_argument("--polarity", default="auto", choices=("auto", "dark", "bright"),
                   help="spheroids darker (bright field) or brighter (fluorescence) than the background")
    p.add_argument("--smooth", type=float, default=1.0, help="Gaussian smoothing in pixels (default 1)")
    p.add_argument("--min-area", type=int, default=200, help="smallest doublet in pixels (default 200)")
    p.add_argument("--min-contrast", type=float, default=4.0,
                   help="least object contrast in noise SDs (default 4)")
    p.add_argument("--channel", type=int, default=None, help="colour channel to use (default: luminance)")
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

    p = sub.add_parser("plot", help="time series of a run's morphology (sin²θ, density, sizes, volume/area)",
                       description="Plot RUN_DIR/morphology.csv over time (analysing the run first if it has "
                                   "none): sin²θ (paper fig. 22), mean density (fig. 23), doublet length, width "
                                   "and neck, volume and area; PNG (and SVG with --svg) in RUN_DIR/plots.")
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
    df = analyze_run(run_dir, opts, progress=not args.quiet)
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
MEASURE_COLUMNS = ("file", "status", "doublet_length_um", "doublet_width_um", "contact_length_um", "sin2_theta",
                   "fusion_angle_deg", "aspect_ratio", "projected_area_um2", "volume_um3", "surface_area_um2",
                   "fusion_class", "polarity",
                   "edge_blur_px", "overlay")


def cmd_measure(args) -> int:
    import numpy as np
    import pandas as pd
    from tqdm import tqdm

    from ..io.files import atomic_path, prepare_output_dir
    from .image import NoDoublet, SegmentOptions, collect_images, draw_overlay, measure_image, read_image
    from .profile import parse_thresholds

    if not (args.pixel_size > 0 and np.isfinite(args.pixel_size)):
        raise InputError(f"--pixel-size: {args.pixel_size}; allowed a positive number of µm per pixel")
    if args.smooth < 0:
        raise InputError(f"--smooth: {args.smooth}; allowed 0 or more pixels")
    thresholds = parse_thresholds(args.thresholds)
    files = collect_images(args.images)
    if not files:
        raise InputError(f"IMAGES: no .tif/.tiff/.png/.jpg/.jpeg files in {' '.join(args.images)}")
    missing = [str(f) for f in files if not f.exists()]
    if len(missing) == len(files):
        raise InputError(f"IMAGES: {', '.join(missing)} not found")
    opts = SegmentOptions(polarity=args.polarity, smooth=args.smooth, min_area=args.min_area,
                          min_contrast=args.min_contrast, deblur_neck=not args.no_deblur)
    out = prepare_output_dir(args.out or "measurements", args.force)
    rows, bad = [], []
    used_names: set[str] = set()
    for f in tqdm(files, disable=args.quiet, desc="measure", unit="image"):
        row = dict.fromkeys(MEASURE_COLUMNS, np.nan)
        row["file"] = str(f)
        try:
            img = read_image(f, args.channel)
        except InputError as exc:
            row["status"] = f"unreadable: {exc}"
            bad.append(f"{f.name} ({str(exc).split('(', 1)[-1].rstrip(')') if '(' in str(exc) else exc})")
            rows.append(row)
            continue
        try:
            res = measure_image(img, args.pixel_size, opts, thresholds)
        except NoDoublet as exc:
            row["status"] = str(exc)
            rows.append(row)
            continue
        m = res.measures
        row.update({"status": "ok", "doublet_length_um": m.length, "doublet_width_um": m.width,
                    "contact_length_um": m.contact, "sin2_theta": m.sin2_theta,
                    "fusion_angle_deg": m.fusion_angle_deg, "aspect_ratio": m.aspect_ratio,
                    "projected_area_um2": m.projected_area, "volume_um3": m.volume_of_revolution,
                    "surface_area_um2": m.area_of_revolution, "fusion_class": m.fusion_class,
                    "polarity": res.diagnostics.get("polarity"),
                    "edge_blur_px": res.diagnostics.get("edge_blur_px")})
        if not args.no_overlays:
            stem = f.stem
            k = 1
            while stem in used_names:
                k += 1
                stem = f"{f.stem}_{k}"
            used_names.add(stem)
            final = out / "overlays" / f"{stem}_overlay.png"
            with atomic_path(final) as tmp:
                draw_overlay(res, tmp, title=f.name)
            row["overlay"] = str(final.relative_to(out))
        rows.append(row)
    df = pd.DataFrame(rows, columns=list(MEASURE_COLUMNS))
    with atomic_path(out / "measurements.csv") as tmp:
        df.to_csv(tmp, index=False, float_format="%.6g")
    n_ok = int((df["status"] == "ok").sum())
    if not args.quiet:
        sys.stderr.write(f"wrote {out / 'measurements.csv'}: {n_ok} measured, "
                         f"{len(df) - n_ok - len(bad)} without a doublet, {len(bad)} unreadable\n")
    if bad:
        raise InputError(f"images: {len(bad)} of {len(files)} could not be read: {'; '.join(bad)} "
                         f"(the others are in {out / 'measurements.csv'})")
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
    from .plots import time_series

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
    out = prepare_output_dir(args.out or run_dir / "plots", args.force, inputs=[run_dir], purpose="plot")
    files = time_series(df, out, title=run_dir.name, formats=("png", "svg") if args.svg else ("png",))
    if not args.quiet:
        sys.stderr.write(f"wrote {len(files)} files to {out}/\n")
    return 0
