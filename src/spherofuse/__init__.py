"""spherofuse: simulate the fusion of 3D-bioprinted cell spheroids.

The package follows a one-way data flow::

    scenario file -> initial state -> stepping -> trajectory.h5 -> surfaces / morphology / plots / reports

The solver (``scenario``, ``geometry``, ``kernels``, ``neighbors``, ``forces``, ``integrate``,
``simulation``) never imports the analysis side (``surface``, ``analysis``, ``viz``, ``studies``), and the
analysis side reads trajectory files through :mod:`spherofuse.io` only.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
