"""Verbs of parameter studies: ``sweep``, ``sensitivity`` and ``calibrate`` (see ``docs/studies.md``)."""

from __future__ import annotations

import sys

from ..commands import add_plugin_option

#: the measured columns a tissue calibration can fit (spherofuse.studies.calibrate.tissue.METRICS)
TISSUE_METRICS = ("fusion_angle_deg", "sin2_theta", "contact_length_um", "doublet_length_um", "doublet_width_um",
                  "aspect_ratio")


def _exec_options(p, what: str) -> None:
    p.add_argument("--out", required=True, help=f"{what} folder (rerun into it to resume; --force starts afresh)")
    p.add_argument("--force", action="store_true", help="delete what --out holds and start afresh")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on an existing Dask scheduler (tcp://HOST:PORT) instead of a local cluster")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local Dask cluster (default: this machine's cores)")
    p.add_argument("--in-process", action="store_true", help="run the points one by one in this process (no Dask)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    add_plugin_option(p)


def _load_plugins(args) -> None:
    """Load the ``--plugin`` files here; the workers load the same files (``WorkerSettings.plugins``)."""
    from ..plugins import load_plugins

    load_plugins(args.plugin)


def register(sub) -> None:
    p = sub.add_parser("sweep", help="run a parameter study (grid, Latin hypercube, Sobol) into one results table",
                       description="Run every point of STUDY.toml (a base scenario plus axes) on Dask and write "
                                   "results.parquet and results.csv (one row per run) to --out. Rerun to resume: "
                                   "finished points are skipped.")
    p.add_argument("study", metavar="STUDY.toml")
    _exec_options(p, "study")
    p.add_argument("--retry-failed", action="store_true", help="run again the points that failed before")
    p.add_argument("--dry-run", action="store_true", help="list the points and exit (runs nothing)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("sensitivity", help="Sobol or Morris sensitivity indices (SALib) with a bar plot",
                       description="Sample the axes of STUDY.toml (min/max bounds) with SALib, run the points as "
                                   "a sweep, and write sensitivity.csv and sensitivity.png to --out.")
    p.add_argument("study", metavar="STUDY.toml")
    _exec_options(p, "study")
    p.add_argument("--method", choices=("sobol", "morris"), default=None, help="override [sensitivity] method")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="override [sensitivity] samples (Sobol base samples, Morris trajectories)")
    p.set_defaults(func=cmd_sensitivity)

    p = sub.add_parser("calibrate", help="fit parameters to measurements or a target shape (Optuna on Dask)",
                       description="Search the [[parameters]] of TARGET.toml for values whose runs reproduce its "
                                   "[[targets]]; write calibration.json, best_scenario.toml, trials.csv and "
                                   "fit.png to --out. Or, with --run and --measured instead of TARGET.toml, fit "
                                   "a tissue's visco-capillary velocity γ/η to a measured doublet time series "
                                   "(CSV with time_h and e.g. fusion_angle_deg, as `spherofuse measure` writes) "
                                   "by rescaling the time of one tissue doublet run (docs/tissue-workflow.md).")
    p.add_argument("target", metavar="TARGET.toml", nargs="?", default=None)
    _exec_options(p, "calibration")
    p.add_argument("--trials", type=int, default=None, metavar="N", help="override [calibration] trials")
    g = p.add_argument_group("tissue γ/η from a measured doublet (instead of TARGET.toml)")
    g.add_argument("--run", metavar="RUN_DIR", default=None,
                   help="run folder of a tissue doublet (e.g. of examples/sintering_doublet.toml)")
    g.add_argument("--measured", metavar="CSV", default=None,
                   help="measured series: time_h and one of " + ", ".join(TISSUE_METRICS) + " [, sd, status]")
    g.add_argument("--metric", default=None, choices=TISSUE_METRICS,
                   help="the measured column to fit (default: the first of the list the CSV has)")
    g.add_argument("--radius-um", type=float, default=None, metavar="UM",
                   help="radius of the measured spheroids in µm (default: the run's)")
    g.add_argument("--surface-tension", type=float, default=None, metavar="MN_M",
                   help="known surface tension (mN/m): the fit then gives the viscosity")
    g.add_argument("--viscosity", type=float, default=None, metavar="PA_S",
                   help="known viscosity (Pa s): the fit then gives the surface tension")
    p.set_defaults(func=cmd_calibrate)


#: The flag that sets each argument of the studies' API, for messages (the library names the argument).
FLAGS = {"out": "--out", "force": "--force", "scheduler": "--scheduler", "workers": "--workers",
         "in_process": "--in-process", "method": "--method", "samples": "--samples", "trials": "--trials"}


def _flagged(call):
    """Run ``call()``; an :class:`ArgumentError` is shown with the flag that set the argument."""
    from ..errors import InputError
    from .keys import ArgumentError

    try:
        return call()
    except ArgumentError as exc:
        raise InputError(f"{FLAGS.get(exc.argument, exc.argument)}: {exc.detail}") from None


def cmd_sweep(args) -> int:
    from .keys import plural
    from .spec import load_study
    from .sweep import run_sweep

    _load_plugins(args)
    study = load_study(args.study)
    if args.dry_run:
        points = study.points()
        axes = [a.name for a in study.axes]
        sys.stdout.write("point,replicate,seed,digest," + ",".join(axes) + "\n")
        for p in points:
            vals = [str(a.label_of(p.values[a.name] if a.name in p.values else p.scenario.get(a.paths[0])))
                    for a in study.axes]
            sys.stdout.write(f"{p.index},{p.replicate},{p.seed},{p.digest}," + ",".join(vals) + "\n")
        sys.stderr.write(f"{args.study}: {plural(len(points), 'run')} ({study.sampling}, "
                         f"{plural(len(study.axes), 'axis', 'axes')}, {plural(study.replicates, 'replicate')}); "
                         "nothing run\n")
        return 0
    _, summary = _flagged(lambda: run_sweep(study, args.out, scheduler=args.scheduler, workers=args.workers,
                                            in_process=args.in_process, force=args.force,
                                            retry_failed=args.retry_failed, quiet=args.quiet))
    if summary.failed_rows:
        if args.quiet:  # the summary said it otherwise
            sys.stderr.write(f"spherofuse sweep: {summary.failures}\n")
        return 1
    return 0


def cmd_sensitivity(args) -> int:
    from .sensitivity import run_sensitivity

    _load_plugins(args)
    _flagged(lambda: run_sensitivity(args.study, args.out, method=args.method, samples=args.samples,
                                     scheduler=args.scheduler, workers=args.workers, in_process=args.in_process,
                                     force=args.force, quiet=args.quiet))
    return 0


def cmd_calibrate(args) -> int:
    from ..errors import InputError
    from .calibrate import run_calibration

    tissue = args.run is not None or args.measured is not None
    if tissue:
        if args.target is not None:
            raise InputError("TARGET.toml: give either TARGET.toml or --run and --measured, not both")
        if args.run is None or args.measured is None:
            raise InputError(f"{'--run' if args.run is None else '--measured'}: required with "
                             f"{'--measured' if args.run is None else '--run'}")
        from .calibrate.tissue import calibrate_tissue

        _load_plugins(args)
        calibrate_tissue(args.run, args.measured, args.out, metric=args.metric, radius_um=args.radius_um,
                         surface_tension=args.surface_tension, viscosity=args.viscosity, force=args.force,
                         quiet=args.quiet)
        return 0
    if args.target is None:
        raise InputError("TARGET.toml: required (or --run RUN_DIR and --measured CSV for a tissue's γ/η)")
    for flag, value in (("--metric", args.metric), ("--radius-um", args.radius_um),
                        ("--surface-tension", args.surface_tension), ("--viscosity", args.viscosity)):
        if value is not None:
            raise InputError(f"{flag}: only with --run and --measured")
    _load_plugins(args)
    _flagged(lambda: run_calibration(args.target, args.out, trials=args.trials, scheduler=args.scheduler,
                                     workers=args.workers, in_process=args.in_process, force=args.force,
                                     quiet=args.quiet))
    return 0
