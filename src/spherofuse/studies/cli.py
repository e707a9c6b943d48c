"""Verbs of parameter studies: ``sweep``, ``sensitivity`` and ``calibrate`` (see ``docs/studies.md``)."""

from __future__ import annotations

import sys

from ..commands import add_plugin_option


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
                                   "fit.png to --out.")
    p.add_argument("target", metavar="TARGET.toml")
    _exec_options(p, "calibration")
    p.add_argument("--trials", type=int, default=None, metavar="N", help="override [calibration] trials")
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
    from .calibrate import run_calibration

    _load_plugins(args)
    _flagged(lambda: run_calibration(args.target, args.out, trials=args.trials, scheduler=args.scheduler,
                                     workers=args.workers, in_process=args.in_process, force=args.force,
                                     quiet=args.quiet))
    return 0
