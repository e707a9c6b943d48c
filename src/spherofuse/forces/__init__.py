"""Forces, one module per physical effect, each a set of Numba kernels over flat float64 arrays.

- :mod:`.elastic`  — MLS elastic-plastic solid with volume conservation (paper §2.1)
- :mod:`.pairwise` — Lennard-Jones attraction (eq. 9) and elastic collisions (eq. 12) between spheroids
- :mod:`.pull`     — pull of each particle toward the other spheroids' centres of mass
"""
