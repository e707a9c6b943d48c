"""Adhesion links between spheroids: formation on contact, rest length, creep, breaking, forces, run output."""

import csv
import math

import numpy as np
import pytest

from spherofuse.forces.links import Links, link_forces
from spherofuse.io.trajectory import TrajectoryReader
from spherofuse.neighbors import neighbour_list
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation

GROUP = np.array([0, 1], np.int64)


def pair(r):
    return np.array([[0.0, 0.0, 0.0], [r, 0.0, 0.0]])


def update(links, x, group=GROUP, radius=1.0):
    start, index = neighbour_list(x, radius, group, cross_only=True)
    links.update(x, start, index)


def test_link_forms_on_contact_with_rest_length_at_formation_and_only_once():
    links = Links(2, distance=0.35, stiffness=0.1, creep_time=0.0, breaking_strain=0.5, dt=0.01)
    update(links, pair(0.5))
    assert len(links) == 0  # not in contact
    update(links, pair(0.3))
    assert len(links) == 1 and links.rest[0] == pytest.approx(0.3)
    update(links, pair(0.25))
    assert len(links) == 1 and links.rest[0] == pytest.approx(0.3)  # kept, not formed again
    assert links.pairs.tolist() == [[0, 1]]
    same = Links(2, 0.35, 0.1, 0.0, 0.5, 0.01)
    start, index = neighbour_list(pair(0.3), 1.0, np.zeros(2, np.int64), cross_only=True)
    same.update(pair(0.3), start, index)
    assert len(same) == 0  # particles of the same spheroid never link


def test_link_breaks_past_its_breaking_strain_and_can_reform():
    links = Links(2, distance=0.35, stiffness=0.1, creep_time=0.0, breaking_strain=0.5, dt=0.01)
    update(links, pair(0.3))
    update(links, pair(0.3 * 1.45))  # strain 0.45 < 0.5: kept
    assert len(links) == 1 and links.broken == 0
    update(links, pair(0.3 * 1.55))  # strain 0.55: broken
    assert len(links) == 0 and links.broken == 1
    update(links, pair(0.32))
    assert len(links) == 1 and links.rest[0] == pytest.approx(0.32) and links.formed == 2


def test_rest_length_creeps_toward_the_current_length():
    dt, tau = 0.01, 0.5
    links = Links(2, distance=0.35, stiffness=0.1, creep_time=tau, breaking_strain=10.0, dt=dt)
    start, index = neighbour_list(pair(0.4), 1.0, GROUP, cross_only=True)  # the pair list stays valid
    links.update(pair(0.3), start, index)
    for _ in range(100):
        links.update(pair(0.4), start, index)
    # L0(t) = 0.4 - 0.1 exp(-t / tau) (exact for the discrete update with a = 1 - exp(-dt/tau))
    assert links.rest[0] == pytest.approx(0.4 - 0.1 * math.exp(-100 * dt / tau), rel=1e-12)


def test_link_forces_are_springs_and_conserve_momentum():
    x = pair(0.4)
    f = np.zeros_like(x)
    energy = link_forces(x, np.array([0]), np.array([1]), np.array([0.3]), 0.2, f)
    assert f[0, 0] == pytest.approx(0.2 * 0.1) and f[1, 0] == pytest.approx(-0.2 * 0.1)  # pulls together
    assert energy == pytest.approx(0.5 * 0.2 * 0.01)
    f[:] = 0
    link_forces(pair(0.3), np.array([0]), np.array([1]), np.array([0.3]), 0.2, f)
    assert np.abs(f).max() == 0.0  # no force at the rest length


def test_merge_matches_brute_force_and_stays_sorted():
    rng = np.random.default_rng(5)
    n = 400
    x = rng.uniform(0, 3, size=(n, 3))
    group = rng.integers(0, 4, size=n).astype(np.int64)
    links = Links(n, distance=0.3, stiffness=0.1, creep_time=0.0, breaking_strain=0.5, dt=0.01)
    update(links, x, group, radius=0.4)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    i, j = np.nonzero((d < 0.3) & (group[:, None] != group[None]))
    expected = {(a, b) for a, b in zip(i.tolist(), j.tolist(), strict=True) if a < b}
    assert set(map(tuple, links.pairs.tolist())) == expected and len(links) == len(expected) > 20
    assert links.is_sorted()
    np.testing.assert_allclose(links.rest, d[links.i, links.j])
    x2 = x + rng.normal(scale=0.05, size=x.shape)  # move: some break, some form, none duplicated
    update(links, x2, group, radius=0.4)
    keys = links.i * n + links.j
    assert links.is_sorted() and len(np.unique(keys)) == len(keys)


def test_links_in_a_fusing_doublet_are_saved_and_counted(tmp_path):
    sc = Scenario.default().with_overrides({
        "spheroids.0.particles": 60, "spheroids.1.particles": 60, "solver.frames": 6,
        "solver.steps_per_frame": 100, "interactions.links.enabled": True, "interactions.links.creep_time": 5.0})
    out = Simulation(sc).run(tmp_path / "run", progress=False)
    with open(out / "metrics.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    counts = [int(r["n_links"]) for r in rows]
    assert counts[0] == 0 and counts[-1] > 0  # links form as the spheroids touch
    with TrajectoryReader(out / "trajectory.h5") as tr:
        spheroid = tr.load(frames=[0]).spheroid
        for frame, expected in enumerate(counts):
            pairs, rest = tr.links(frame)
            assert len(pairs) == expected and len(rest) == expected
            if expected:
                assert (spheroid[pairs[:, 0]] != spheroid[pairs[:, 1]]).all()  # only between spheroids
                assert (rest > 0).all()
