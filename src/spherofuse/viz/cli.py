"""Verbs ``render``, ``view`` and ``report`` (heavy imports stay inside the functions)."""

from __future__ import annotations

import sys

from ..errors import InputError
from ..overrides import add_set_option, apply_overrides
from .scene import CAMERA_PRESETS, COLORMAPS, SHOW_CHOICES


def register(subparsers) -> None:
    """Add the ``render``, ``view`` and ``report`` verbs to the ``spherofuse`` command line."""
    p = subparsers.add_parser(
        "render",
        help="PNG frames and an MP4 of a run (particles and/or surfaces), off-screen",
        description="Render a run folder's frames off-screen: PNG frames in OUT/frames/ and OUT/fusion.mp4. "
        "Fields: spheroid, velocity, and those stored in the trajectory (density, stress_norm, "
        "plastic_strain, volume_ratio, tissue_stress when present).",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder (holds trajectory.h5)")
    p.add_argument("--out", help="output folder (default RUN_DIR/render)")
    p.add_argument("--force", action="store_true", help="replace an existing output folder")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    _look_options(p)
    p.add_argument(
        "--camera", default="side", help=f"camera preset: {', '.join(CAMERA_PRESETS)} (default side)"
    )
    p.add_argument(
        "--show",
        default="auto",
        help=f"{', '.join(SHOW_CHOICES)}: auto draws surfaces when every frame has a mesh in "
        "RUN_DIR/surfaces, else particles",
    )
    p.add_argument(
        "--frames", help="frames to render: START:STOP:STEP, an index or a comma list (default all)"
    )
    p.add_argument("--size", default="1280x720", help="picture size WIDTHxHEIGHT (default 1280x720)")
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate (default 30)")
    p.add_argument(
        "--ssaa", type=int, default=2, help="supersampling factor 1-4 for smooth edges (default 2)"
    )
    p.add_argument("--zoom", type=float, default=1.0, help="magnify the automatic framing (default 1)")
    p.add_argument(
        "--particle-scale",
        type=float,
        default=1.0,
        help="drawn particle radius relative to half the particle spacing (default 1)",
    )
    p.add_argument("--background", default="light", help="light or dark (default light)")
    p.add_argument("--surface-alpha", type=float, default=0.4, help="surface opacity with --show both")
    p.add_argument("--no-png", action="store_true", help="write the video only")
    p.add_argument("--no-video", action="store_true", help="write the PNG frames only")
    p.add_argument("--no-overlay", action="store_true", help="no time stamp, scale bar or legend")
    p.add_argument("--crf", type=int, default=20, help="H.264 quality, 0 (lossless) to 51 (default 20)")
    p.set_defaults(func=_render, flag_aliases={"vrange": "--range"})

    p = subparsers.add_parser(
        "view",
        help="interactive 3D viewer in the browser (localhost); a SCENARIO.toml is run and shown live",
        description="Serve an interactive viewer of RUN_DIR on http://127.0.0.1:PORT/ (time slider, "
        "play/pause, "
        "field and colour map, particles/surfaces, camera presets). Given a SCENARIO.toml, start "
        "`spherofuse run` on it and show the frames as they arrive; its material parameters can be "
        "edited in the page and the run started again.",
    )
    p.add_argument("target", metavar="RUN_DIR|SCENARIO.toml", help="run folder, or scenario file to run live")
    p.add_argument("--out", help="with a SCENARIO.toml: run folder to write (default ./view_runs/<name>)")
    p.add_argument(
        "--force", action="store_true", help="with a SCENARIO.toml: replace an existing run folder"
    )
    p.add_argument(
        "--port", type=int, default=8765, help="port on 127.0.0.1 (default 8765; 0 picks a free one)"
    )
    p.add_argument("--open", action="store_true", help="also open the page in a web browser")
    p.add_argument("--seconds", type=float, default=None, help="stop serving after this many seconds")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--plugin", action="append", default=[], metavar="FILE.py",
                   help="with a SCENARIO.toml: load the physical terms of a Python file for the live run "
                        "(repeatable; see docs/architecture.md)")
    add_set_option(p)
    p.set_defaults(func=_view)

    p = subparsers.add_parser(
        "report",
        help="one self-contained HTML page of a run (3D animation, plots, scenario, provenance)",
        description="Write RUN_DIR/report.html: scenario table, interactive 3D animation of the "
        "particles (and "
        "surfaces), the metrics.csv / morphology.csv / surface_metrics.csv plots and the provenance. "
        "Opens offline: everything is inside the file.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder (holds trajectory.h5)")
    p.add_argument("--out", help="HTML file to write (default RUN_DIR/report.html)")
    p.add_argument("--force", action="store_true", help="replace an existing report")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.add_argument(
        "--max-frames",
        type=int,
        default=1000,
        help="most frames embedded in the 3D animation (evenly picked; default 1000)",
    )
    p.add_argument(
        "--max-mesh-mb",
        type=float,
        default=2.0,
        help="budget for embedded surface meshes in MB (default 2); meshes of evenly picked frames, "
        "decimated to at most 4000 triangles each, fit it",
    )
    p.add_argument(
        "--field", default="spheroid", help="field the 3D view starts coloured by (default spheroid)"
    )
    p.add_argument("--cmap", default="viridis", help=f"starting colour map: {', '.join(COLORMAPS)}")
    p.add_argument("--camera", default="oblique", help=f"starting camera: {', '.join(CAMERA_PRESETS)}")
    p.set_defaults(func=_report)


def _look_options(p) -> None:
    p.add_argument(
        "--field",
        default="spheroid",
        help="colour by: spheroid (paper's red and green), velocity, density, stress_norm, "
        "plastic_strain, volume_ratio, tissue_stress (stored fields only)",
    )
    p.add_argument("--cmap", default="viridis", help=f"colour map for fields: {', '.join(COLORMAPS)}")
    p.add_argument(
        "--range",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="colour range of the field (default 1st-99th percentile over the frames)",
    )


def _render(args) -> int:
    from ..errors import InputError
    from .render import RenderOptions, parse_size, render_run

    if args.no_png and args.no_video:
        raise InputError("--no-png/--no-video: nothing left to write; drop one of them")
    w, h = parse_size(args.size)
    opts = RenderOptions(
        field=args.field,
        camera=args.camera,
        show=args.show,
        cmap=args.cmap,
        width=w,
        height=h,
        ssaa=args.ssaa,
        vrange=tuple(args.range) if args.range else None,
        particle_scale=args.particle_scale,
        zoom=args.zoom,
        background=args.background,
        surface_alpha=args.surface_alpha,
        overlay=not args.no_overlay,
    )
    res = render_run(
        args.run_dir,
        args.out,
        opts=opts,
        frames=args.frames,
        fps=args.fps,
        png=not args.no_png,
        video=not args.no_video,
        force=args.force,
        quiet=args.quiet,
        crf=args.crf,
    )
    if not args.quiet:
        n = len(res["frames"])
        where = [str(p) for p in (res["png_dir"], res["video"]) if p is not None]
        print(
            f"rendered {n} frames ({res['show']}, coloured by {res['field']}) in {res['seconds']:.1f} s: "
            + ", ".join(where)
        )
    return 0


def _view_target(args):
    """The input to view and, with ``--set``, the resolved scenario text to run (plug-ins loaded first, so that
    ``--set`` may name their terms); nothing is written here and the input itself stays ``force``-protected."""
    from pathlib import Path

    from ..plugins import load_plugins

    load_plugins(args.plugin)
    if not args.overrides:
        return args.target, None
    from ..scenario import Scenario

    target = Path(args.target)
    if not (target.is_file() and target.suffix == ".toml"):
        raise InputError(f"--set: changes a SCENARIO.toml; {target} is not a scenario file")
    return target, apply_overrides(Scenario.from_toml(target), args.overrides).to_toml()


def _view(args) -> int:
    import math

    from ..errors import InputError
    from .view import serve

    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds >= 0):
        raise InputError(f"--seconds: {args.seconds}; allowed a number of seconds >= 0")

    target, scenario_text = _view_target(args)
    serve(
        target,
        scenario_text=scenario_text,
        out=args.out,
        force=args.force,
        port=args.port,
        open_browser=args.open,
        seconds=args.seconds,
        quiet=args.quiet,
        stream=sys.stdout,
        plugins=args.plugin,
    )
    return 0


def _report(args) -> int:
    from .report import write_report

    path = write_report(
        args.run_dir,
        args.out,
        force=args.force,
        max_frames=args.max_frames,
        max_mesh_mb=args.max_mesh_mb,
        field=args.field,
        cmap=args.cmap,
        camera=args.camera,
    )
    if not args.quiet:
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0
