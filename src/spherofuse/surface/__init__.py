"""Surfaces from particle frames: level-set advection and particle-based reconstruction (reads trajectories)."""
