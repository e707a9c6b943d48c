"""The default doublet's last frame at 100, 400 and 1,600 particles per spheroid: pictures and mesh volumes.

Usage::

    .venv/bin/python validation/resolution/final_shapes.py [--counts 100 400 1600] [--runs DIR]

For each count, ``spherofuse run`` of the default scenario with only ``spheroids.*.particles`` changed (so
1x, 4x and 16x the particles, nothing retuned), ``spherofuse mesh --method particles`` (splashsurf) of the first
and last frames, and ``spherofuse render`` of the last frame from the side.  Writes ``final_shapes.png`` (the
three renders side by side) and ``final_shapes.csv`` (mesh volume of the first and last frame, their ratio,
the engine's body volume ratio and overlap fraction of the last frame, the final centre distance), and prints
the table.  The command line is used as a user would, so the figures are those of the run folders.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def spherofuse(*args: str) -> None:
    """One quiet ``spherofuse`` command; its stderr is shown if it fails."""
    proc = subprocess.run([sys.executable, "-m", "spherofuse", *args, "-q"], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"spherofuse {' '.join(args)}: exit {proc.returncode}: {proc.stderr.strip()}")


def last_row(path: Path) -> dict:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))[-1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[100, 400, 1600])
    ap.add_argument("--runs", help="keep the run folders here (default: a temporary folder)")
    ap.add_argument("--out", default=str(HERE))
    args = ap.parse_args(argv)
    import imageio.v3 as iio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(args.runs) if args.runs else Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        pictures = []
        for n in args.counts:
            run = base / f"doublet_{n}"
            spherofuse("run", str(ROOT / "examples" / "doublet.toml"), "--out", str(run), "--force",
                       "--set", f"spheroids.*.particles={n}")
            spherofuse("mesh", str(run), "--method", "particles", "--frames", "0,500", "--force")
            spherofuse("render", str(run), "--frames", "500", "--camera", "side", "--no-video", "--size", "640x400",
                       "--force")
            with (run / "surface_metrics.csv").open(newline="") as fh:
                mesh = list(csv.DictReader(fh))
            v0, v1 = float(mesh[0]["volume"]), float(mesh[-1]["volume"])
            m = last_row(run / "metrics.csv")
            rows.append({"particles_per_spheroid": n, "mesh_volume_first": f"{v0:.4f}", "mesh_volume_last": f"{v1:.4f}",
                         "mesh_volume_ratio": f"{v1 / v0:.4f}", "body_volume_ratio": m["body_volume_ratio"],
                         "overlap_fraction": m["overlap_fraction"], "centre_distance": m["com_distance_0_1"]})
            pictures.append((n, iio.imread(sorted((run / "render" / "frames").glob("*.png"))[-1])))
            print(rows[-1], flush=True)
    out = Path(args.out)
    with (out / "final_shapes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    fig, axes = plt.subplots(1, len(pictures), figsize=(4.2 * len(pictures), 2.9))
    for ax, (n, img), row in zip(axes, pictures, rows, strict=True):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(f"{n} particles per spheroid\nmesh volume last/first {float(row['mesh_volume_ratio']):.3f}, "
                     f"centre distance {float(row['centre_distance']):.3f}", fontsize=9)
    fig.suptitle("Default doublet, last frame (t = 50), nothing retuned", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "final_shapes.png", dpi=90)
    return 0


ROOT = HERE.parents[1]

if __name__ == "__main__":
    raise SystemExit(main())
