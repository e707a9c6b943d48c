"""Small scenario texts shared by the engine's command-line tests."""

#: two touching 30-particle solid spheroids, 3 frames of 2 steps: valid and a run takes a fraction of a second
TINY_DOUBLET = """
name = "tiny"
[solver]
frames = 3
steps_per_frame = 2
[materials.cells]
youngs_modulus = 1.0
[[spheroids]]
centre = [-1.05, 0, 0]
radius = 1.0
particles = 30
material = "cells"
[[spheroids]]
centre = [1.05, 0, 0]
radius = 1.0
particles = 30
material = "cells"
"""
