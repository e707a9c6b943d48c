"""The thread governor (spherofuse.governor): steps on the fastest thread count, costs little, changes no result."""

from pathlib import Path

import numba
import numpy as np
import pytest

from spherofuse.governor import ThreadGovernor, thread_candidates
from spherofuse.scenario import Scenario
from spherofuse.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def drive(governor, step_time, steps, rng=None, noise=0.0):
    """Run ``steps`` steps whose wall time is ``step_time(step, threads)``; return the counts used, in order."""
    used = []
    for k in range(steps):
        t = governor.threads()
        used.append(t)
        seconds = step_time(k, t)
        if rng is not None:
            seconds *= 1.0 + noise * rng.standard_normal()
        governor.record(seconds)
    return np.array(used)


def test_candidates_are_one_the_powers_of_two_and_the_most():
    assert thread_candidates(1) == [1]
    assert thread_candidates(2) == [1, 2]
    assert thread_candidates(8) == [1, 2, 4, 8]
    assert thread_candidates(12) == [1, 2, 4, 8, 12]
    with pytest.raises(ValueError):
        thread_candidates(0)


def test_moves_to_one_thread_when_two_are_slower_and_the_probes_then_cost_under_one_percent():
    gov = ThreadGovernor(2)
    slow_two = lambda k, t: 1.0 if t == 1 else 2.0  # noqa: E731 - a loaded machine: 2 threads twice as slow
    used = drive(gov, slow_two, 20)
    assert gov.current == 1      # after the first probe (4 steps on 2, one to settle, 3 timed)
    used = np.concatenate([used, drive(gov, slow_two, 19_980)])
    assert gov.current == 1
    wasted = np.sum(used == 2) * (2.0 - 1.0)                      # extra seconds against always one thread
    assert wasted / 20_000 < 0.01


def test_stays_on_two_threads_when_they_are_faster_and_probes_of_one_become_rare():
    gov = ThreadGovernor(2)
    used = drive(gov, lambda k, t: 1.0 if t == 2 else 1.7, 20_000)
    assert gov.current == 2 and gov.switches == 0
    later = used[10_000:]
    assert np.mean(later == 1) < 0.01   # probes (3 timed steps) at most every max_interval steps


def test_follows_a_change_of_load_within_a_bounded_number_of_steps():
    gov = ThreadGovernor(2, max_interval=256)

    def step_time(k, t):         # idle for 5,000 steps (two threads win), then a neighbour job starts
        if k < 5_000:
            return 1.0 if t == 2 else 1.7
        return 1.0 if t == 1 else 1.8

    used = drive(gov, step_time, 6_000)
    assert np.all(used[4_000:5_000][used[4_000:5_000] != 2] == 1)
    switch = 5_000 + int(np.argmax(used[5_000:] == 1))
    settled = used[5_000 + 2 * 256:]
    assert gov.current == 1 and switch < 5_000 + 260 and np.mean(settled == 1) > 0.98


def test_the_compiling_first_step_of_a_count_is_not_timed():
    gov = ThreadGovernor(2)
    seen = set()

    def step_time(k, t):    # one thread is faster, but its first step compiles its build: 100x slower
        first = t not in seen
        seen.add(t)
        return (100.0 if first else 1.0) * (1.0 if t == 1 else 1.5)

    drive(gov, step_time, 50)
    assert gov.current == 1 and gov.probes >= 1


def test_single_slow_steps_do_not_move_it():
    gov = ThreadGovernor(2)
    # two threads faster, but every 7th step (a neighbour-list rebuild, a frame) takes 5x
    used = drive(gov, lambda k, t: (5.0 if k % 7 == 0 else 1.0) * (1.0 if t == 2 else 1.6), 5_000)
    assert gov.current == 2 and gov.switches == 0 and np.mean(used == 2) > 0.98


def test_noisy_equal_counts_switch_rarely_and_cost_nothing_measurable():
    gov = ThreadGovernor(2)
    rng = np.random.default_rng(3)
    drive(gov, lambda k, t: 1.0, 10_000, rng=rng, noise=0.05)
    assert gov.switches < 60


class Alternating:
    """A stand-in governor that changes the thread count every step (1, 2, 1, 2, ...)."""

    def __init__(self):
        self.calls = []

    def threads(self):
        return 1 + len(self.calls) % 2

    def record(self, seconds):
        self.calls.append((numba.get_num_threads(), seconds))


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two Numba threads")
@pytest.mark.parametrize("model", ["solid", "fluid"])
def test_a_governed_run_gives_the_same_bits_as_one_thread(model):
    base = Scenario.default() if model == "solid" else Scenario.from_toml(EXAMPLES / "fig10a_fluid_complete.toml")
    runs = {}
    for threads, policy in ((1, "fixed"), (2, "adaptive")):
        sim = Simulation(base.with_overrides({"solver.threads": threads, "solver.thread_policy": policy}))
        if policy == "adaptive":
            assert isinstance(sim.governor, ThreadGovernor)
            sim.governor = Alternating()     # the count the step runs on changes every step
        sim.step(60)
        runs[policy] = (sim.x.copy(), sim.v.copy())
        if policy == "adaptive":
            assert [t for t, _ in sim.governor.calls] == [1, 2] * 30   # each step ran on the count it was given
    assert np.array_equal(runs["fixed"][0], runs["adaptive"][0])
    assert np.array_equal(runs["fixed"][1], runs["adaptive"][1])


def test_fixed_policy_and_one_thread_have_no_governor():
    assert Simulation(Scenario.default().with_overrides({"solver.threads": 1})).governor is None
    if numba.config.NUMBA_NUM_THREADS >= 2:
        fixed = Scenario.default().with_overrides({"solver.threads": 2, "solver.thread_policy": "fixed"})
        assert Simulation(fixed).governor is None


def test_on_a_tie_fewer_threads_win_and_stay():
    gov = ThreadGovernor(2)
    used = drive(gov, lambda k, t: 1.0 if t == 1 else 1.01, 5_000)    # 2 threads 1 % slower: within the noise
    assert gov.current == 1 and gov.switches == 1 and np.mean(used == 1) > 0.99
