"""``spherofuse sweep``: run every point of a study (restartable) and collect one results table.

Study folder layout::

    DIR/study.toml            the study file as given (marks DIR as a study folder)
    DIR/base.toml             the resolved base scenario
    DIR/runs/<digest>/        one run folder per resolved scenario (scenario.toml, trajectory.h5, metrics.csv,
                              run.log) and its point.json (status, error, timings), written by the worker
    DIR/study.log             one line per finished point
    DIR/results.parquet, DIR/results.csv   the table (see :mod:`spherofuse.studies.table`)

A point is keyed by :meth:`Scenario.digest` of its resolved scenario: rerunning the same (or an extended) study
into the same folder skips the points whose ``point.json`` exists; failed points are kept as failed unless
``retry_failed``.  A sweep whose table holds failed points says how many and why (:func:`failure_summary`);
the command line then exits with status 1, the table written all the same.
"""

from __future__ import annotations

import collections
import datetime as _dt
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from .execute import Executor
from .keys import ArgumentError, plural
from .spec import Point, Study
from .table import assemble, read_record, write_table
from .worker import WorkerSettings

STUDY_MARK = "study.toml"


@dataclass
class SweepSummary:
    points: int
    skipped: int
    ran: int
    done: int
    failed: int
    elapsed_s: float
    where: str
    table: Path | None = None
    failed_rows: int = 0                  # rows of the table whose point failed (also those failed before)
    failures: str = ""                    # how many failed and why (failure_summary), "" when none did


def run_dir_of(study_dir: Path, point: Point) -> Path:
    return study_dir / "runs" / point.digest


def known_metric_columns(study: Study) -> set[str]:
    """The columns metrics.csv will have for the base scenario (to validate outputs before running)."""
    from ..simulation import Simulation

    row = {"frame": 0, **Simulation(study.base).metrics()}
    if study.base.units["system"] == "physical":
        row["time_h"] = 0.0
        row.update({f"{k}_um": 0.0 for k in list(row) if k.startswith("com_distance_")})
    return set(row)


def probe_morphology_columns(study: Study) -> set[str]:
    """The columns morphology.csv will have: measured on a one-step run of the base scenario, with the study's
    morphology settings, in a temporary folder (about a second; nothing is written beside the study)."""
    import tempfile

    from ..analysis.morphology import analyze_run
    from ..simulation import Simulation

    probe = study.base.with_overrides({"solver.frames": 1, "solver.steps_per_frame": 1})
    with tempfile.TemporaryDirectory(prefix="spherofuse-probe-") as tmp:
        run = Simulation(probe).run(Path(tmp) / "run", force=True, progress=False)
        return set(analyze_run(run, worker_settings(study).analyze_options(), progress=False).columns)


def _spheroid_counts_vary(study: Study, points: list[Point]) -> bool:
    return any(len(p.scenario.spheroids) != len(study.base.spheroids) for p in points)


def validate_outputs(study: Study, points: list[Point]) -> None:
    """Outputs must name metrics.csv columns (or morphology.csv ones when the morphology is measured)."""
    o = study.outputs
    names = list(o.final or []) + list(o.series)
    if not names:
        return
    # several spheroid counts in one study: accept any pair/spheroid column of any point
    if _spheroid_counts_vary(study, points):
        return
    known = known_metric_columns(study)
    if o.time_column not in known:
        raise InputError(f"outputs.time_column: {o.time_column} is not a metrics.csv column here (time_h needs "
                         "physical [units] in the scenario)")
    unknown = [n for n in names if n not in known]
    if unknown and o.morphology:
        known |= probe_morphology_columns(study)
        unknown = [n for n in names if n not in known]
    if unknown:
        what = "a metrics.csv or morphology.csv column" if o.morphology else "a metrics.csv column"
        hint = "" if o.morphology else " (or set outputs.morphology = true for morphology.csv columns)"
        raise InputError(f"outputs: {unknown[0]}: not {what}; available: {', '.join(sorted(known))}{hint}")


#: Numeric bookkeeping columns of every results table (see :mod:`spherofuse.studies.table`).
BOOKKEEPING_COLUMNS = ("frames_done", "final_time", "wall_s", "sim_s", "sim_cpu_s")


def result_columns(study: Study, points: list[Point], morphology: bool = True) -> set[str] | None:
    """The measured columns the results table of ``study`` will have (``final_*``, ``*_at_*`` and
    :data:`BOOKKEEPING_COLUMNS`), known before anything runs; None where they cannot be (the spheroid count
    varies).  ``morphology=False`` leaves out the morphology columns (no probe run)."""
    from .table import TIME_COLUMNS, fmt_time

    if _spheroid_counts_vary(study, points):
        return None
    o = study.outputs
    if o.final is not None:
        finals = set(o.final)
    else:
        finals = known_metric_columns(study)
        if o.morphology and morphology:
            finals |= probe_morphology_columns(study)
        finals -= set(TIME_COLUMNS)
    cols = {f"final_{c}" for c in finals} | {f"{c}_at_{fmt_time(t)}" for c in o.series for t in o.times}
    return cols | set(BOOKKEEPING_COLUMNS)


def prepare_study_dir(out: str | Path, force: bool, study: Study) -> Path:
    """Create or reuse the study folder.

    A study folder (one holding ``study.toml`` and spherofuse's marker) is reused, to resume, unless ``force``;
    anything else goes through :func:`spherofuse.io.files.prepare_output_dir` like every other verb's output (a
    folder with other contents is refused, ``force`` replaces only a folder spherofuse made).
    """
    from ..io.files import marker_of, prepare_output_dir

    out = Path(out)
    if out.is_file():
        raise ArgumentError("out", f"{out} exists and is not a folder")
    resume = not force and out.is_dir() and (out / STUDY_MARK).is_file() and marker_of(out) is not None
    if not resume:
        inputs = [study.source] if study.source is not None else []
        out = prepare_output_dir(out, force, inputs=inputs, purpose="study")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    if study.source is not None:
        (out / STUDY_MARK).write_text(study.source.read_text(encoding="utf-8"), encoding="utf-8")
    else:
        (out / STUDY_MARK).write_text(f"# study {study.name} (built in Python)\n", encoding="utf-8")
    (out / "base.toml").write_text(study.base.to_toml(), encoding="utf-8")
    return out


def point_spec(point: Point, run_dir: Path) -> dict:
    """What a worker needs to run ``point`` (see :func:`spherofuse.studies.worker.run_point`)."""
    import json

    params = json.loads(json.dumps({k: v for k, v in point.values.items()}, default=str))
    return {"digest": point.digest, "scenario": point.scenario.to_dict(), "run_dir": str(run_dir),
            "params": params, "index": point.index, "replicate": point.replicate}


def worker_settings(study: Study) -> WorkerSettings:
    """The settings every point of ``study`` needs on its worker."""
    return WorkerSettings(morphology=study.outputs.morphology, analyze=dict(study.outputs.analyze))


def failure_reason(error: str | None) -> str:
    """An error message without the numbers that differ from point to point (frames, times, counts), so that
    points failing for the same reason count together."""
    text = (error or "no error recorded").splitlines()[0]
    text = re.sub(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "N", text)
    return text if len(text) <= 120 else text[:117] + "..."


def failure_summary(df, shown: int = 3) -> str:
    """``6 of 46 rows failed (6 SimulationUnstable: frame N: inverted elements ...); ...`` (the commonest reasons,
    ``shown`` at most, numbers as ``N``); "" when none failed."""
    bad = df[df["status"] == "failed"]
    if not len(bad):
        return ""
    counts = collections.Counter(failure_reason(e if isinstance(e, str) else None) for e in bad["error"])
    parts = [f"{n} {reason}" for reason, n in counts.most_common(shown)]
    if len(counts) > shown:
        parts.append(plural(len(counts) - shown, "other reason"))
    rows = plural(len(df), "row")
    return f"{len(bad)} of {rows} failed ({'; '.join(parts)}); see the error column of results.csv"


def pending_points(points: list[Point], study_dir: Path, retry_failed: bool = False) -> tuple[list[Point], int]:
    """The points still to run (one per digest) and the number of distinct finished ones."""
    todo: dict[str, Point] = {}
    skipped = set()
    for p in points:
        if p.digest in todo or p.digest in skipped:
            continue
        rec = read_record(run_dir_of(study_dir, p))
        if rec is not None and (rec.get("status") == "ok" or not retry_failed):
            skipped.add(p.digest)
        else:
            todo[p.digest] = p
    return list(todo.values()), len(skipped)


def execute_points(queue: list[Point], skipped: int, n_rows: int, study_dir: Path, executor: Executor, *,
                   quiet: bool = False, desc: str = "sweep", on_done=None) -> tuple[int, int]:
    """Run ``queue`` on ``executor`` (a bounded window in flight); return (done, failed).

    ``on_done(spec, record)``, if given, is called after each finished point (e.g. to sample memory).
    """
    from ..progress import progress_bar as tqdm

    done = failed = 0
    window = 2 * executor.slots + 2  # keeps every worker busy without holding the whole study in the scheduler
    log = (study_dir / "study.log").open("a", encoding="utf-8")
    log.write(f"{_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')} {desc}: {n_rows} rows, "
              f"{skipped} finished before, {len(queue)} to run on {executor.describe()}\n")
    bar = tqdm(total=len(queue), desc=desc, unit="run", disable=quiet, file=sys.stderr, dynamic_ncols=True)
    try:
        nxt = 0
        while nxt < len(queue) and executor.in_flight < window:
            executor.submit(point_spec(queue[nxt], run_dir_of(study_dir, queue[nxt])))
            nxt += 1
        while executor.in_flight:
            spec, rec = executor.next_done()
            if rec.get("status") == "ok":
                done += 1
            else:
                failed += 1
            wall = rec.get("wall_s")
            log.write(f"point {spec['index']} replicate {spec['replicate']} {spec['digest']} {rec.get('status')}"
                      f"{'' if wall is None else f' {wall:.3f} s'}{'' if not rec.get('error') else ': ' + rec['error']}"
                      "\n")
            log.flush()
            bar.set_postfix_str(f"done {done} failed {failed}", refresh=False)  # shown by update's redraw
            bar.update(1)
            if on_done is not None:
                on_done(spec, rec)
            if nxt < len(queue):
                executor.submit(point_spec(queue[nxt], run_dir_of(study_dir, queue[nxt])))
                nxt += 1
    finally:
        bar.close()
        log.close()
    return done, failed


def run_sweep(study: Study, out: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              in_process: bool = False, force: bool = False, retry_failed: bool = False, quiet: bool = False,
              points: list[Point] | None = None, desc: str | None = None):
    """Run a study and write its results table; return ``(DataFrame, SweepSummary)``.

    All input is checked first (every point resolved and validated, outputs named, scheduler reachable), so bad
    input raises :class:`InputError` before anything is written or started.
    """
    t0 = time.perf_counter()
    points = study.points() if points is None else points
    if not points:
        raise InputError("axes: the study has no points")
    validate_outputs(study, points)
    if study.replicates > 1 and study.base["sampling"]["jitter"] == 0 and not quiet:
        sys.stderr.write("note: sampling.jitter is 0, so replicates with different seeds give identical runs; "
                         "set it (e.g. [fixed] \"sampling.jitter\" = 0.1) for independent replicates\n")
    executor = Executor(scheduler=scheduler, workers=workers, in_process=in_process,
                        settings=worker_settings(study))  # reachability first
    study_dir = prepare_study_dir(out, force, study)
    queue, skipped = pending_points(points, study_dir, retry_failed)
    ran, done, failed, where = len(queue), 0, 0, "nowhere (every point had finished before)"
    if queue:
        try:
            with executor:
                where = executor.describe()
                if not quiet:
                    sys.stderr.write(f"study {study.name}: {plural(len(points), 'run')}, {len(queue)} to run on "
                                     f"{where}\n")
                done, failed = execute_points(queue, skipped, len(points), study_dir, executor, quiet=quiet,
                                              desc=desc or f"sweep {study.name}")
        except KeyboardInterrupt:  # keep what is finished: a partial table now, the rest on the next run
            df = assemble(points, [run_dir_of(study_dir, p) for p in points], study_dir, study.axes,
                          study.outputs, warn=False)
            write_table(df, study_dir)
            sys.stderr.write(f"interrupted: {int((df.status != 'pending').sum())} of {len(df)} rows finished are "
                             f"in {study_dir / 'results.csv'}; run the same command again to resume\n")
            raise
    df = assemble(points, [run_dir_of(study_dir, p) for p in points], study_dir, study.axes, study.outputs)
    pq, csv = write_table(df, study_dir)
    summary = SweepSummary(points=len(points), skipped=skipped, ran=ran, done=done, failed=failed,
                           elapsed_s=time.perf_counter() - t0, where=where, table=pq,
                           failed_rows=int((df["status"] == "failed").sum()), failures=failure_summary(df))
    if not quiet:
        this_time = (f"{plural(ran, 'point')} run now ({done} ok, {failed} failed)" if ran else "nothing to run")
        before = f", {skipped} finished before" if skipped else ""
        sys.stderr.write(f"study {study.name}: {this_time}{before}; wrote {pq} and {csv} in "
                         f"{summary.elapsed_s:.1f} s\n")
        sys.stderr.write(f"study {study.name}: {summary.failures}\n" if summary.failures else
                         f"study {study.name}: all {plural(len(df), 'row')} ok\n")
    return df, summary
