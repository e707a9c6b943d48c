"""Surfaces from particle frames: particle-based reconstruction and level-set advection (reads trajectories).

``reconstruct(run_dir, method="particles" | "advect", ...)`` writes ``surfaces/`` (by default one binary PLY of
the construct a frame) and ``surface_metrics.csv``; see :mod:`spherofuse.surface.pipeline` and
``docs/surfaces.md``.  Heavy modules load on first use.
"""

__all__ = ["reconstruct", "parse_frames", "Mesh"]


def __getattr__(name):
    if name in ("reconstruct", "parse_frames"):
        from . import pipeline as _r
        return getattr(_r, name)
    if name == "Mesh":
        from .mesh import Mesh
        return Mesh
    raise AttributeError(f"module 'spherofuse.surface' has no attribute {name!r}")
