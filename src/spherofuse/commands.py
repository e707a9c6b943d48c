"""Verbs of the core engine: ``run``, ``check`` and ``demo``."""

from __future__ import annotations

import sys


def add_plugin_option(p):
    """``--plugin FILE.py`` (repeatable): load a user's own physical term before reading the scenario."""
    p.add_argument("--plugin", action="append", default=[], metavar="FILE.py",
                   help="load the physical terms defined in a Python file (repeatable; see docs/architecture.md)")


def _add_run_options(p):
    p.add_argument("--out", required=True, help="output folder (refused if it holds results, unless --force)")
    p.add_argument("--force", action="store_true", help="replace the results already in --out")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_plugin_option(p)


def _load_plugins(args) -> None:
    from .plugins import load_plugins

    load_plugins(args.plugin)


def register(sub) -> None:
    p = sub.add_parser("run", help="run a scenario file and write a run folder",
                       description="Run SCENARIO.toml and write scenario.toml, trajectory.h5, metrics.csv and "
                                   "run.log to --out.")
    p.add_argument("scenario", metavar="SCENARIO.toml")
    _add_run_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("check", help="validate a scenario and print it resolved (runs nothing)")
    p.add_argument("scenario", metavar="SCENARIO.toml")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing; only the exit status tells")
    add_plugin_option(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("demo", help="run the default doublet (two equal solid spheroids)")
    _add_run_options(p)
    p.set_defaults(func=cmd_demo)


def _run(scenario, args) -> int:
    from .simulation import Simulation

    sim = Simulation(scenario)
    out = sim.run(args.out, force=args.force, progress=not args.quiet)
    if not args.quiet:
        sys.stderr.write(f"wrote {out}/ (trajectory.h5, metrics.csv, scenario.toml, run.log)\n")
    return 0


def cmd_run(args) -> int:
    from .scenario import Scenario

    _load_plugins(args)
    return _run(Scenario.from_toml(args.scenario), args)


def cmd_demo(args) -> int:
    from .scenario import Scenario

    _load_plugins(args)
    return _run(Scenario.default(), args)


def cmd_check(args) -> int:
    from .scenario import Scenario

    _load_plugins(args)
    sc = Scenario.from_toml(args.scenario)
    if sc.solver["dt"] != "auto":  # a given step must be below the stable step of the active terms
        from .simulation import Simulation

        Simulation(sc)  # raises InputError (exit 2) naming solver.dt and the limit it breaks
    if not args.quiet:
        sys.stdout.write(sc.to_toml())
        n = sum(s["particles"] for s in sc.spheroids)
        sys.stderr.write(f"{args.scenario}: valid; {len(sc.spheroids)} spheroids, {n} particles, "
                         f"{sc.solver['frames']} frames of {sc.solver['steps_per_frame']} steps\n")
    return 0
