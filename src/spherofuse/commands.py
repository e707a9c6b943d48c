"""Verbs of the core engine: ``run``, ``check`` and ``demo``."""

from __future__ import annotations

import sys


def _add_run_options(p):
    p.add_argument("--out", required=True, help="output folder (refused if it holds results, unless --force)")
    p.add_argument("--force", action="store_true", help="replace the results already in --out")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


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
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("demo", help="run the default doublet (two equal solid spheroids)")
    _add_run_options(p)
    p.set_defaults(func=cmd_demo)


def _run(scenario, args, inputs=()) -> int:
    from .io.files import check_output_dir
    from .simulation import Simulation

    layout_file = (scenario.data.get("layout") or {}).get("file")
    check_output_dir(args.out, args.force, inputs=[*inputs, *([layout_file] if layout_file else [])])
    sim = Simulation(scenario)
    out = sim.run(args.out, force=args.force, progress=not args.quiet)
    if not args.quiet:
        sys.stderr.write(f"wrote {out}/ (trajectory.h5, metrics.csv, scenario.toml, run.log)\n")
    return 0


def cmd_run(args) -> int:
    from .scenario import Scenario

    return _run(Scenario.from_toml(args.scenario), args, inputs=[args.scenario])


def cmd_demo(args) -> int:
    from .scenario import Scenario

    return _run(Scenario.default(), args)


def cmd_check(args) -> int:
    from .scenario import Scenario

    sc = Scenario.from_toml(args.scenario)
    if not args.quiet:
        sys.stdout.write(sc.to_toml())
        n = sum(s["particles"] for s in sc.spheroids)
        sys.stderr.write(f"{args.scenario}: valid; {len(sc.spheroids)} spheroids, {n} particles, "
                         f"{sc.solver['frames']} frames of {sc.solver['steps_per_frame']} steps\n")
    return 0
