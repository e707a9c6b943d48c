"""Resolution is not a parameter: the default doublet at 100, 400 and 1,600 particles per spheroid.

Usage::

    .venv/bin/python validation/resolution/validate_resolution.py [--counts 100 400 1600] [--frames 500]

Runs the default scenario (``Scenario.default()``), changing only ``spheroids.*.particles``, to its last frame
(``Simulation.advance_frame``: with ``solver.dt = "auto"`` every resolution writes its frames at the same times),
and compares the centre-of-mass distance curves frame by frame with the finest resolution's.  Writes
``resolution.csv`` (one column per count), ``resolution.png`` and prints the largest relative difference.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from spherofuse import Scenario, Simulation

HERE = Path(__file__).resolve().parent


def run(count: int, frames: int, out_rows: dict) -> dict:
    sc = Scenario.default().with_overrides({"spheroids.0.particles": count, "spheroids.1.particles": count,
                                            "solver.frames": frames})
    sim = Simulation(sc)
    rows = [sim.metrics()]
    t0 = time.perf_counter()
    for _ in range(frames):
        sim.advance_frame()
        sim.check_stable(len(rows))
        rows.append(sim.metrics())
    wall = time.perf_counter() - t0
    out_rows[count] = rows
    last = rows[-1]
    return {"count": count, "particles": sim.n, "steps": sim.steps_done, "dt": sim.state.dt, "wall_s": wall,
            "final_distance": last["com_distance_0_1"], "body_volume_ratio": last["body_volume_ratio"],
            "overlap_fraction": last["overlap_fraction"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[100, 400, 1600])
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--out", default=str(HERE))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: dict = {}
    summary = [run(c, args.frames, rows) for c in args.counts]
    times = np.array([r["time"] for r in rows[args.counts[0]]])
    dist = {c: np.array([r["com_distance_0_1"] for r in rows[c]]) for c in args.counts}
    ref = dist[args.counts[-1]]
    with (out / "resolution.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time"] + [f"com_distance_{c}" for c in args.counts]
                   + [f"body_volume_ratio_{c}" for c in args.counts] + [f"overlap_fraction_{c}" for c in args.counts])
        for k in range(len(times)):
            w.writerow([f"{times[k]:.6g}"] + [f"{dist[c][k]:.6g}" for c in args.counts]
                       + [f"{rows[c][k]['body_volume_ratio']:.6g}" for c in args.counts]
                       + [f"{rows[c][k]['overlap_fraction']:.6g}" for c in args.counts])
    for s in summary:
        c = s["count"]
        s["max_rel_diff"] = float(np.max(np.abs(dist[c] - ref) / ref))
        print(f"{c:5d} per spheroid: {s['steps']} steps (last dt {s['dt']:.4g}), {s['wall_s']:.1f} s; final centre "
              f"distance {s['final_distance']:.4f}, body volume {s['body_volume_ratio']:.4f}, overlap "
              f"{s['overlap_fraction']:.4f}; largest difference from {args.counts[-1]}: "
              f"{100 * s['max_rel_diff']:.2f} %")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for c in args.counts:
        ax.plot(times, dist[c], label=f"{c} particles per spheroid")
    ax.set_xlabel("time")
    ax.set_ylabel("centre-of-mass distance")
    ax.set_title("Default doublet at several resolutions")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "resolution.png", dpi=120)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
