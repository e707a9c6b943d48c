"""Forces, one module per physical effect: Numba kernels over flat float64 arrays plus the effect's term.

A term (:class:`.base.Term`) declares the effect's scenario keys and the hooks one step calls; the built-in ones
are registered by :mod:`.terms` (see :mod:`spherofuse.registry` and ``docs/architecture.md``).

- :mod:`.elastic`  — MLS elastic-plastic solid with volume conservation (paper §2.1): ``solid``
- :mod:`.fluid`    — SPH fluid with an elastic-plastic stress (paper §2.2): ``fluid``
- :mod:`.pull`     — pull of each particle toward the other spheroids' centres of mass: ``[interactions.pull]``
- :mod:`.pairwise` — Lennard-Jones attraction (eq. 9) and elastic collisions (eq. 12) between spheroids:
  ``[interactions.lennard_jones]``, ``[interactions.collisions]``
- :mod:`.links`    — adhesion links between spheroids: ``[interactions.links]``
- :mod:`.hydrogel` — the hydrogel medium around the spheroids: ``[medium]``
"""
