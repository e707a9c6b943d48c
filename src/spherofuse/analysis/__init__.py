"""Morphology, microscope-image measurement, statistics and plots (reads run folders, never the solver)."""
