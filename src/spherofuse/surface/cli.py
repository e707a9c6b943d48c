"""The ``mesh`` verb: ``spherofuse mesh RUN_DIR`` writes the construct's surface for every frame (binary PLY),
each spheroid's on request, and ``surface_metrics.csv``."""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``mesh`` verb to the ``spherofuse`` command line."""
    p = subparsers.add_parser(
        "mesh", help="reconstruct surfaces (PLY per frame; OBJ, VTK on request) and surface_metrics.csv",
        description="Reconstruct the surface of the construct in every frame of a run (paper §2.4): one binary "
                    "PLY a frame in RUN_DIR/surfaces and RUN_DIR/surface_metrics.csv (volume, area, bodies). "
                    "--format adds OBJ or a VTK (.pvd) time series with the particles; --per-spheroid adds "
                    "each spheroid's own surface.")
    p.add_argument("run_dir", metavar="RUN_DIR", help="run folder holding trajectory.h5")
    p.add_argument("--method", choices=("particles", "advect"), default="particles",
                   help="particles: splashsurf on each frame's particles (default); advect: the paper's "
                        "level-set advection")
    p.add_argument("--spacing", type=float, default=None,
                   help="voxel size / grid spacing in simulation length units (default: the particle radius "
                        "for particles, the smallest spheroid radius / 16 for advect)")
    p.add_argument("--band", type=int, default=3, help="narrow-band half-width in voxels (advect; default 3)")
    p.add_argument("--simplify", type=float, default=0.0,
                   help="fraction of triangles to remove by edge collapse, 0..1 (default 0: none)")
    p.add_argument("--frames", default="all", help="frames to mesh: all, N, A:B[:C] or i,j,k (default all)")
    p.add_argument("--format", default="ply",
                   help="comma-separated outputs among ply, obj, vtk (default ply)")
    p.add_argument("--per-spheroid", action="store_true",
                   help="also mesh each spheroid on its own (spheroid<s>_<frame> files, per-spheroid metrics)")
    p.add_argument("--out", default=None,
                   help="folder for surfaces/ and surface_metrics.csv (default RUN_DIR)")
    p.add_argument("--max-memory-gb", type=float, default=None,
                   help="refuse grids needing more memory than this (default 80%% of the available memory)")
    p.add_argument("--force", action="store_true", help="replace existing surfaces")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=_mesh, flag_aliases={"simplify_ratio": "--simplify", "formats": "--format"})


def _folder_size(folder) -> tuple[int, int]:
    files = [p for p in folder.rglob("*") if p.is_file()]
    return len(files), sum(p.stat().st_size for p in files)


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
        max_memory=None if args.max_memory_gb is None else args.max_memory_gb * 1024 ** 3,
        per_spheroid=args.per_spheroid)
    if not args.quiet:
        m = result["metrics"]
        last = m.iloc[-1]
        bodies = int(last["n_bodies"])
        n_files, size = _folder_size(result["out"] / "surfaces")
        sys.stderr.write(
            f"mesh: {len(m)} frames in {result['seconds']:.1f} s -> {result['out']}/surfaces ({n_files} files, "
            f"{size / 1e6:.1f} MB), {result['out']}/surface_metrics.csv; last frame volume "
            f"{last['volume']:.4g}, area {last['area']:.4g}, {bodies} {'body' if bodies == 1 else 'bodies'}\n")
    return 0
