"""Method ``particles``: reconstruct each frame's surfaces directly from the particles with splashsurf.

pysplashsurf (Löschner et al., the splashsurf library) evaluates an SPH "colour field" of the particles on a
sparse marching-cubes grid and extracts its ``iso`` level set.  Unlike ``advect`` it needs no history, so any
frame can be meshed alone, and it scales to many particles per spheroid (it is parallel and sparse).
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh, volume_area

#: splashsurf's usual settings, in multiples of the particle radius (its documentation's defaults)
SMOOTHING_LENGTH = 2.0
ISO_THRESHOLD = 0.6


def particle_radius(spacing: float) -> float:
    """Radius of a sphere with the volume of one lattice particle of ``spacing``: (3/(4 pi))^(1/3) s."""
    return float(spacing) * (3.0 / (4.0 * np.pi)) ** (1.0 / 3.0)


def estimate_memory(n_particles: int, radius: float, cube: float) -> int:
    """Bytes splashsurf needs, roughly: the grid points within the kernel support of the particles (sparse),
    a few float64 values each, plus the particle neighbour lists."""
    support = 2.0 * SMOOTHING_LENGTH * radius
    per_particle_points = (2.0 * support / cube) ** 3
    # each point is shared by many particles: the sparse grid holds about the particle volume dilated by the
    # support
    points = n_particles * max(1.0, (4.0 / 3.0 * np.pi * (radius + support) ** 3) / cube ** 3)
    points = min(points, n_particles * per_particle_points)
    return int(points * 32 + n_particles * 60 * 8)


def reconstruct_particles(x: np.ndarray, radius: float, cube: float, threads: bool = True) -> Mesh:
    """Surface of the particle cloud ``x`` (N, 3) by pysplashsurf, oriented with outward normals.

    Parameters
    ----------
    x : particle positions
    radius : particle radius (see :func:`particle_radius`)
    cube : marching-cubes voxel size (absolute length)
    """
    import pysplashsurf

    if len(x) == 0:
        return Mesh.empty()
    mesh_with_data, _rec = pysplashsurf.reconstruction_pipeline(
        np.ascontiguousarray(x, dtype=np.float64), particle_radius=float(radius), rest_density=1000.0,
        smoothing_length=SMOOTHING_LENGTH, cube_size=float(cube) / float(radius),
        iso_surface_threshold=ISO_THRESHOLD, multi_threading=threads, mesh_cleanup=False)
    m = mesh_with_data.mesh
    verts = np.asarray(m.vertices, dtype=np.float64)
    faces = np.asarray(m.triangles, dtype=np.int64).reshape(-1, 3)
    mesh = Mesh(verts, faces)
    if len(faces) and volume_area(mesh)[0] < 0:      # inward normals: flip every triangle
        mesh = Mesh(verts, faces[:, ::-1].copy())
    return mesh
