"""Scenario builders and drivers of the tissue validation cases (used by the scripts beside this file).

Every case runs the tissue model through :class:`spherofuse.Simulation` and measures the particles with
:mod:`spherofuse.analysis.sintering`; nothing here knows the model's internals except the measured pressure.
"""

from __future__ import annotations

import math
import time

import numpy as np

from spherofuse import Scenario, Simulation
from spherofuse.analysis.sintering import angle_from_length, angle_from_neck, doublet_geometry
from spherofuse.geometry import sample_pressed_half

#: the sampling's random displacement (fraction of the spacing) of the validation cases: an exact lattice under the
#: tissue's positive pressure behaves as a solid with a yield threshold (a pressed 500-particle doublet's neck
#: stalls for ~1 τ, then jumps; results.md), a disordered start flows from the first step
JITTER = 0.15


def tissue_material(surface_tension=5.0, viscosity=1e5, **extra) -> dict:
    return {"model": "tissue", "surface_tension": surface_tension, "viscosity": viscosity, **extra}


def doublet_scenario(particles=500, radius=1.0, surface_tension=5.0, viscosity=1e5, length_um=118.0,
                     duration=10.0, frames=40, ohnesorge=3.0, threads=1, seed=1, jitter=JITTER,
                     **material) -> Scenario:
    """Two equal touching tissue spheroids on the x axis (one material), run ``duration`` τ; ``jitter``: the
    sampling's random displacement (fraction of the spacing)."""
    return Scenario.from_dict({
        "name": "sintering_doublet", "seed": seed,
        "materials": {"tissue": tissue_material(surface_tension, viscosity, **material)},
        "spheroids": [{"centre": [-radius, 0.0, 0.0], "radius": radius, "particles": particles, "material": "tissue"},
                      {"centre": [radius, 0.0, 0.0], "radius": radius, "particles": particles, "material": "tissue"}],
        "units": {"length_um": length_um},
        "tissue": {"duration": duration, "ohnesorge": ohnesorge},
        "solver": {"frames": frames, "threads": threads},
        "sampling": {"jitter": jitter},
    })


def settled_pressed_half(scenario: Scenario, theta0: float, seed: int, settle_tau: float = 2.0) -> np.ndarray:
    """One half of the doublet pressed to ``theta0`` (rad), cut from a settled liquid drop (beyond x = 0).

    A drop of the pressed half's full ball, radius a = a0 (4 / ((1 + cos θ0)² (2 - cos θ0)))^(1/3), with the
    doublet's particle volume (a ball of a0 over its count n), sampled with the scenario's jitter and ``seed``,
    runs ``settle_tau`` τ alone under its own surface tension: its particles take the disordered arrangement
    of the resting liquid.  The drop is placed with its centroid at x = a cos θ0 (the pressed half's ball centre:
    the cut x = 0 is the two-cap geometry's neck plane, whatever the particles near it) and its n particles
    farthest along +x are kept (the 1-3 beyond the cut at 20° and these resolutions are dropped; a kept one may
    lie a fraction of a spacing across it).
    """
    from spherofuse.analysis.sintering import cap_radius

    s0 = scenario.spheroids[0]
    a0, n = s0["radius"], s0["particles"]
    a = float(cap_radius(theta0, a0))
    cap = a - a * math.cos(theta0)  # height of the cap beyond the cut
    ball = (4.0 / 3.0) * math.pi * a**3
    cap_volume = math.pi * cap * cap * (3.0 * a - cap) / 3.0
    n_full = int(round(n * ball / (ball - cap_volume)))
    data = scenario.data
    drop = Scenario.from_dict({
        "name": "settling_half", "seed": seed,
        "materials": data["materials"],
        "spheroids": [{"centre": [0.0, 0.0, 0.0], "radius": a, "particles": n_full, "material": s0["material"]}],
        "units": {"length_um": data["units"]["length_um"]},
        "tissue": {**data["tissue"], "duration": settle_tau},
        "solver": {"frames": 4, "threads": data["solver"]["threads"]},
        "sampling": {"jitter": data["sampling"]["jitter"]},
    })
    sim = Simulation(drop)
    for _ in range(drop.solver["frames"]):
        sim.advance_frame()
    x = sim.x - sim.x.mean(axis=0) + np.array([a * math.cos(theta0), 0.0, 0.0])
    return x[np.argsort(x[:, 0])[-n:]]


def run_doublet(scenario: Scenario, progress=False, theta0_deg: float | None = None,
                keep_positions: bool = False, settled: bool = False) -> dict[str, np.ndarray]:
    """Step a doublet scenario frame by frame; per frame: time (τ and h), neck and length over a0, the angles
    from the neck and from the length (degrees), the volume ratio and the gyration radii over a0.

    With ``theta0_deg`` the doublet starts pressed into contact at that sintering angle: the scenario's two
    touching balls of radius a0 (which set every particle's mass and rest volume: a ball of a0 over its count) are
    replaced, before the first step, by :func:`sample_pressed_half` and its mirror, the same count and volume; the
    tissue's kernel support was set from the (jittered) balls' spacing; the unjittered pressed and ball samplings'
    median nearest spacings agree within 6 % (checked here: 500 particles 5.8 %, 1,000 3.3 %, 2,000 and 4,000
    0.5 %).  ``settled``: the halves are instead cut from two drops settled under their own tension
    (:func:`settled_pressed_half`, seeds 2 S and 2 S + 1 for the scenario's seed S); needs ``theta0_deg``."""
    if settled and theta0_deg is None:
        raise ValueError("run_doublet: settled=True needs theta0_deg (the pressed start it replaces)")
    sim = Simulation(scenario)
    st = sim.state
    if theta0_deg is not None:
        a0 = scenario.spheroids[0]["radius"]
        n = scenario.spheroids[0]["particles"]
        rng = np.random.default_rng(scenario.seed)
        if settled:  # two independently settled liquid halves (seeds 2 s and 2 s + 1)
            half = settled_pressed_half(scenario, math.radians(theta0_deg), 2 * scenario.seed)
            mirror = settled_pressed_half(scenario, math.radians(theta0_deg), 2 * scenario.seed + 1)
        else:
            half, _ = sample_pressed_half(a0, math.radians(theta0_deg), n, scenario["sampling"]["jitter"], rng)
            mirror, _ = sample_pressed_half(a0, math.radians(theta0_deg), n, scenario["sampling"]["jitter"], rng)
        mirror = mirror * np.array([-1.0, 1.0, 1.0])
        pts = np.vstack([mirror, half])
        from spherofuse.geometry import nearest_spacing, sample_sphere

        spacing = float(np.median(nearest_spacing(sample_pressed_half(a0, math.radians(theta0_deg), n)[0])))
        balls = float(np.median(nearest_spacing(sample_sphere(a0, n)[0])))  # unjittered, like the pressed one
        if abs(spacing / balls - 1.0) > 0.07:
            raise ValueError(f"pressed doublet: spacing {spacing:.4g} differs from the balls' {balls:.4g}")
        st.x[:] = pts
        st.x0[:] = pts
    term = sim.term("tissue")
    a0 = scenario.spheroids[0]["radius"]
    label = st.spheroid
    rows = []
    positions = []
    t0 = time.perf_counter()

    def record():
        if keep_positions:
            positions.append(st.x.astype(np.float32))
        g = doublet_geometry(st.x, label, st.spacing)
        vol = float(np.sum(term.model.volume) / np.sum(term.model.vol0))
        rows.append([st.time / term.tau, st.time * scenario.units["time_h"], g["neck"] / a0, g["length"] / a0,
                     math.degrees(float(angle_from_neck(g["neck"] / a0))),
                     math.degrees(float(angle_from_length(g["length"] / a0))), vol, *(g["gyration_radii"] / a0)])

    record()
    for frame in range(scenario.solver["frames"]):
        sim.advance_frame()
        record()
        if progress:
            print(f"  frame {frame + 1}: t/tau {rows[-1][0]:.3f} angle {rows[-1][4]:.1f} deg", flush=True)
    out = np.asarray(rows)
    names = ["t_tau", "time_h", "neck", "length", "angle_neck", "angle_length", "volume_ratio", "gyr0", "gyr1",
             "gyr2"]
    result = {k: out[:, i] for i, k in enumerate(names)}
    result["wall_s"] = time.perf_counter() - t0
    result["cpu_s"] = time.process_time()
    if keep_positions:
        result["positions"] = np.asarray(positions)
        result["label"] = label.copy()
        result["spacing"] = st.spacing
    result["steps"] = st.steps_done
    result["particles"] = st.n
    result["gyration_single"] = _single_gyration(scenario) / a0
    return result


def _single_gyration(scenario: Scenario) -> float:
    """sqrt(5 λ) of one sampled spheroid at rest (the same measure as the fused doublet's, for ratios)."""
    from spherofuse.geometry import sample_sphere

    s = scenario.spheroids[0]
    pts, _ = sample_sphere(s["radius"], s["particles"])
    return float(np.sqrt(5.0 * np.mean(np.sum(pts**2, axis=1)) / 3.0))
