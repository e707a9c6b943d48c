"""Reading and writing files: trajectories, tables, atomic output helpers."""

from .trajectory import Trajectory, TrajectoryReader, TrajectoryWriter, load_trajectory

__all__ = ["Trajectory", "TrajectoryReader", "TrajectoryWriter", "load_trajectory"]
