"""Verbs of the core engine: ``run``, ``check`` and ``demo``."""

from __future__ import annotations

import sys

from .errors import InputError
from .overrides import add_set_option, apply_overrides


def add_plugin_option(p):
    """``--plugin FILE.py`` (repeatable): load a user's own physical term before reading the scenario."""
    p.add_argument("--plugin", action="append", default=[], metavar="FILE.py",
                   help="load the physical terms defined in a Python file (repeatable; see docs/architecture.md)")


def _add_run_options(p):
    p.add_argument("--out", required=True, help="output folder (refused if it holds results, unless --force)")
    p.add_argument("--force", action="store_true", help="replace the results already in --out")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    add_plugin_option(p)
    add_set_option(p)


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

    p = sub.add_parser("check", help="validate a scenario and print it resolved (runs nothing)",
                       description="Validate SCENARIO.toml (with any --set applied) and print the resolved "
                                   "scenario, every default filled in, as the run folder would record it; "
                                   "nothing is run or written.")
    p.add_argument("scenario", metavar="SCENARIO.toml")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing; only the exit status tells")
    add_plugin_option(p)
    add_set_option(p)
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("precompile", help="compile the numerical kernels once, so that first runs start at once",
                       description="Compile the Numba kernels of solid, fluid and tissue runs and of make demo's "
                                   "post-processing (mesh, analyze, render) into Numba's cache, by running small "
                                   "cases in a temporary folder (nothing is kept). make runs it after installing; "
                                   "a run whose kernels are not cached compiles them itself (about half a minute).")
    p.add_argument("--runs-only", action="store_true", help="only the simulation kernels, not the post-processing")
    p.set_defaults(func=cmd_precompile)

    p = sub.add_parser("demo", help="run the default doublet (two equal solid spheroids)",
                       description="Run the built-in default scenario, two equal solid spheroids side by side "
                                   "(YM 1, PR 0.45, 100 particles each), and write the run folder --out.")
    _add_run_options(p)
    p.set_defaults(func=cmd_demo)


def _compile_notice(scenario, package=None) -> str:
    """A line saying the kernels are being compiled when Numba's cache holds none for this scenario yet.

    Numba caches each compiled kernel beside its module (``__pycache__/<module>.<function>-<line>.*.nbi``, or
    under ``NUMBA_CACHE_DIR``).  Without an index file for the neighbour search or a material's force module,
    the first steps compile instead of stepping, and the progress bar's rate and ETA mean nothing until then.
    """
    import os
    from pathlib import Path

    package = Path(package) if package is not None else Path(__file__).parent
    models = {m.get("model", "solid") for m in scenario.materials.values()}
    needed = [package / "neighbors.py"] + [package / "forces" / f"{'elastic' if m == 'solid' else m}.py"
                                           for m in sorted(models)]
    needed = [p for p in needed if p.exists()]
    # NUMBA_CACHE_DIR when set and usable (Numba creates it), else beside each module, where Numba falls back
    dirs = {p.parent / "__pycache__" for p in needed}
    if os.environ.get("NUMBA_CACHE_DIR"):
        try:
            Path(os.environ["NUMBA_CACHE_DIR"]).mkdir(parents=True, exist_ok=True)
        except OSError:
            pass
        else:
            dirs = {Path(os.environ["NUMBA_CACHE_DIR"])}
    cached = {f.name.split(".")[0] for d in dirs if d.is_dir() for f in d.rglob("*.nbi")}
    if all(p.stem in cached for p in needed):
        return ""
    return "compiling the numerical kernels once (about half a minute; later runs reuse them) ..."


def _warm_up(scenario) -> None:
    """Compile the kernels a run of the scenario uses: frame 0's outputs and one frame of steps, not written.

    Run before the real run when the cache is cold, so that its progress bar shows the real rate and ETA
    from the start instead of the first frame's compilation spread over the whole run.  The copy has the
    scenario's own sizes (the kernels and thread counts it picks depend on them) and costs one frame.
    """
    from .simulation import Simulation

    sim = Simulation(scenario)
    for _ in range(2):          # what a run does per frame: stability check, output fields, metrics, steps
        sim.check_stable(0)
        sim.metrics(sim.fields().get("density"))
        sim.step(int(scenario.solver["steps_per_frame"]))


def _run(scenario, args, inputs=()) -> int:
    from .io.files import check_output_dir
    from .simulation import Simulation

    scenario = apply_overrides(scenario, args.overrides)
    layout_file = (scenario.data.get("layout") or {}).get("file")
    check_output_dir(args.out, args.force, inputs=[*inputs, *([layout_file] if layout_file else [])])
    if not args.quiet:
        notice = _compile_notice(scenario)
        if notice:
            import time

            sys.stderr.write(notice)
            sys.stderr.flush()
            t0 = time.perf_counter()
            try:
                _warm_up(scenario)
            except Exception:  # noqa: BLE001 - only a head start: the real run below reports any real error
                sys.stderr.write(" (skipped)\n")
            else:
                sys.stderr.write(f" done in {time.perf_counter() - t0:.0f} s\n")
    sim = Simulation(scenario)
    out = sim.run(args.out, force=args.force, progress=not args.quiet)
    if not args.quiet:
        from .analysis.summary import run_summary

        sys.stderr.write(f"wrote {out}/ (trajectory.h5, metrics.csv, scenario.toml, run.log)\n")
        try:
            summary = run_summary(out)
        except InputError as exc:  # the run wrote its results; only its last frame cannot be measured
            summary = f"final state: not measured ({exc})"
        sys.stderr.write(summary + "\n")
    return 0


def cmd_run(args) -> int:
    from .scenario import Scenario

    _load_plugins(args)
    return _run(Scenario.from_toml(args.scenario), args, inputs=[args.scenario])


def cmd_demo(args) -> int:
    from .scenario import Scenario

    _load_plugins(args)
    return _run(Scenario.default(), args)


def precompile_scenarios() -> dict:
    """Small scenarios of each continuum model, whose runs compile the kernels that runs of that model use."""
    from .scenario import Scenario, default_dict

    fluid = default_dict()
    fluid["materials"] = {"cells": {"model": "fluid", "youngs_modulus": 3.0, "poisson_ratio": 0.45,
                                    "volume_constant": 1.4, "plastic_limit": 0.1}}
    tissue = default_dict()
    tissue.update(units={"length_um": 118.0}, tissue={"duration": 0.02}, sampling={"jitter": 0.15})
    tissue["materials"] = {"cells": {"model": "tissue", "surface_tension": 5.0, "viscosity": 1.0e5}}
    for sp in tissue["spheroids"]:
        sp["centre"][0] = 1.0 if sp["centre"][0] > 0 else -1.0
    return {"solid": Scenario.default(), "fluid": Scenario.from_dict(fluid), "tissue": Scenario.from_dict(tissue)}


def cmd_precompile(args) -> int:
    """Compile the kernels of runs and of ``make demo``'s post-processing into Numba's cache, timed by stage."""
    import tempfile
    import time
    from pathlib import Path

    from . import interrupt
    from .cli import build_parser

    t_all = time.perf_counter()
    sys.stderr.write("compiling the numerical kernels into Numba's cache, where they are not there yet (later "
                     "runs start at once):\n")

    def stage(name, work):
        t0 = time.perf_counter()
        sys.stderr.write(f"  {name} ...")
        sys.stderr.flush()
        try:
            work()
        except KeyboardInterrupt:
            sys.stderr.write("\n")
            raise
        except Exception:
            # a stop request raised inside a Numba kernel or h5py comes out as another error: it is a stop
            if interrupt.requested():
                sys.stderr.write("\n")
                raise KeyboardInterrupt from None
            raise
        sys.stderr.write(f" {time.perf_counter() - t0:.0f} s\n")
        interrupt.check()  # a request swallowed on the way (h5py, Numba) stops here

    for model, scenario in precompile_scenarios().items():
        stage(f"{model} model", lambda sc=scenario: _warm_up(sc))
    if not args.runs_only:
        with tempfile.TemporaryDirectory(prefix="spherofuse-precompile-") as tmp:
            run = str(Path(tmp) / "demo")

            parser = build_parser()

            def verb(*argv):  # in this process, under this command's own stop handling and error lines
                args = parser.parse_args(list(argv))
                args.func(args)

            # the demo's verbs on a run of four frames: the same kernels as the full demo, a fraction of the work
            stage("demo run", lambda: verb("demo", "--out", run, "-q", "--set", "solver.frames=4"))
            stage("surfaces (mesh)", lambda: verb("mesh", run, "-q"))
            stage("morphology (analyze)", lambda: verb("analyze", run, "-q"))
            stage("rendering (render)", lambda: verb("render", run, "--no-png", "--size", "320x180", "-q"))
    sys.stderr.write(f"done in {time.perf_counter() - t_all:.0f} s\n")
    return 0


def _frames_text(sc) -> str:
    """How the scenario's frames are stepped, for ``check``: a tissue run spreads them over its duration."""
    if any(m["model"] == "tissue" for m in sc.materials.values()):
        return (f"{sc.solver['frames']} frames over {sc.data['tissue']['duration']:g} τ (tissue: the step is "
                "chosen automatically, half the stable step)")
    from .limits import DT_UNLIMITED, nominal_frame_time

    frames, per_frame = sc.solver["frames"], sc.solver["steps_per_frame"]
    frame_time = nominal_frame_time(sc.solver)
    if sc.solver["dt"] == "auto":  # the frame time is steps_per_frame x the paper's step; the steps follow dt
        how = (f"steps_per_frame {per_frame} x the paper's step {DT_UNLIMITED:g}; dt auto: each frame takes as many "
               "steps as the stable step needs")
    else:  # a given dt: the frame time is steps_per_frame x dt, so changing dt changes the time simulated
        how = f"{per_frame} steps of dt {float(sc.solver['dt']):g}"
    return f"{frames} frames of time {frame_time:.5g} ({how}), end time {frames * frame_time:.5g}"


def cmd_check(args) -> int:
    from .scenario import Scenario

    _load_plugins(args)
    sc = apply_overrides(Scenario.from_toml(args.scenario), args.overrides)
    n = sum(s["particles"] for s in sc.spheroids)
    step = ""
    # the set-up resolves the step: a given dt must be below the stable step of the active terms, and the
    # automatic one must not make the run endless (both raise InputError, exit 2, naming solver.dt); beyond
    # CHECK_SETUP_MAX particles set-up takes long, so only a given dt is checked there (the run checks the rest)
    if sc.solver["dt"] != "auto" or n <= CHECK_SETUP_MAX:
        from .simulation import Simulation

        sim = Simulation(sc)
        limit, term = sim.stable_dt()
        if sim.auto_dt and term is not None:
            step = (f"; dt auto = {sim.state.dt:.4g} at the start ({round(sim.frame_time / sim.state.dt):,} steps "
                    f"per frame; at most half the stable step {limit:.4g} of the {term.name} term)")
    if not args.quiet:
        sys.stdout.write(sc.to_toml())
        sys.stderr.write(f"{args.scenario}: valid; {len(sc.spheroids)} spheroids, {n} particles, "
                         f"{_frames_text(sc)}{step}\n")
    return 0


#: most particles for which ``check`` sets the run up to resolve its automatic step (about 10 s at 10^6)
CHECK_SETUP_MAX = 1_000_000
