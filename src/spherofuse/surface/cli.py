"""The ``mesh`` verb: ``spherofuse mesh RUN_DIR`` writes surfaces per frame, per spheroid and for the
construct."""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``mesh`` verb to the ``spherofuse`` command line."""
    p = subparsers.add_parser(
        "mesh", help="reconstruct surfaces (OBJ/PLY/VTK per frame) and surface_metrics.csv from a run",
        description="Reconstruct the spheroid surfaces of every frame of a run (paper §2.4): one mesh per "
                    "spheroid and one for the construct, as OBJ, PLY and a VTK (.pvd) time series, the "
                    "particles as a VTK series, and RUN_DIR/surface_metrics.csv (volume, area, bodies).")
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder holding trajectory.h5")
    p.add_argument("--method", choices=("advect", "particles"), default="advect",
                   help="advect: the paper's level-set advection (default); particles: splashsurf per frame")
    p.add_argument("--spacing", type=float, default=None,
                   help="grid spacing / voxel size in simulation length units "
                        "(default: smallest radius / 16)")
    p.add_argument("--band", type=int, default=3, help="narrow-band half-width in voxels (advect; default 3)")
    p.add_argument("--simplify", type=float, default=0.0,
                   help="fraction of triangles to remove by edge collapse, 0..1 (default 0: none)")
    p.add_argument("--frames", default="all", help="frames to mesh: all, N, A:B[:C] or i,j,k (default all)")
    p.add_argument("--format", default="obj,ply,vtk",
                   help="comma-separated outputs among obj, ply, vtk (default obj,ply,vtk)")
    p.add_argument("--out", default=None,
                   help="folder for surfaces/ and surface_metrics.csv (default RUN_DIR)")
    p.add_argument("--max-memory-gb", type=float, default=None,
                   help="refuse grids needing more memory than this (default 80%% of the available memory)")
    p.add_argument("--force", action="store_true", help="replace existing surfaces")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=_mesh, flag_aliases={"simplify_ratio": "--simplify", "formats": "--format"})


def _mesh(args) -> int:
    import math
    import sys

    from ..errors import InputError
    from .pipeline import reconstruct

    if args.max_memory_gb is not None and not (math.isfinite(args.max_memory_gb) and args.max_memory_gb > 0):
        raise InputError(f"--max-memory-gb: {args.max_memory_gb}; allowed a positive number of GiB")

    result = reconstruct(
        args.run_dir, method=args.method, spacing=args.spacing, band=args.band, simplify_ratio=args.simplify,
        frames=args.frames, formats=args.format, out=args.out, force=args.force, progress=not args.quiet,
        max_memory=None if args.max_memory_gb is None else args.max_memory_gb * 1024 ** 3)
    if not args.quiet:
        m = result["metrics"]
        last = m.iloc[-1]
        sys.stderr.write(
            f"mesh: {len(m)} frames in {result['seconds']:.1f} s -> {result['out']}/surfaces, "
            f"{result['out']}/surface_metrics.csv; last frame volume {last['volume']:.4g}, area "
            f"{last['area']:.4g}, {int(last['n_bodies'])} bodies\n")
    return 0
