"""The refiner keeps its time limit on a clock that counts its work, not the machine's speed.

Each plan rolled out by the refiner's objective advances a fake ``perf_counter``
by :data:`PLAN_S`; nothing else does.  On that clock a refinement may overrun
its limit only by what it cannot stop part-way (the line search's few plans),
whatever the machine: the gradient's chunks are sized to the time left, and no
descent starts whose setup cannot end in time.
"""

import dataclasses
import math
import time

import pytest

from planner import registry
from planner.problem.scenario import load_scenario
from planner.problem.trajectory import TrajectoryError
from planner.refine import RefineParams, plan_cost, prepare, refine, refine_many
from planner.refine.objective import Objective
from planner.refine.optimize import Descent

#: Seconds of the fake clock per plan rolled out (a 2-vehicle plan of 1400 steps is
#: a few milliseconds on 2 cores).
PLAN_S = 0.01
#: Knots of 0.5 s: 2 × 2 × 276 differences per gradient, 11 s on this clock.
FINE = RefineParams(knot_times=(0.5,))


def allowance(limit: float) -> float:
    """The overrun a planner is allowed: ``max(5 % of the limit, 0.1 s)``."""
    return max(0.05 * limit, 0.1)


@pytest.fixture(scope="module")
def thesis():
    """The thesis preset and its straight plan (valid)."""
    prepare()
    sc = load_scenario("thesis")
    return sc, registry.get("straight")(sc, seed=1, time_limit=math.inf).trajectory


@pytest.fixture()
def counted(fake_clock, monkeypatch):
    """Every plan the objective rolls out advances the fake clock by :data:`PLAN_S` (whole)."""
    merit = Objective.merit

    def charged(self, motion, *rest):
        # a plan rolled out from a later step (its rest only) costs its share of the steps
        share = motion.controls.shape[1] / self.horizon_steps
        fake_clock.advance(PLAN_S * len(motion.states) * min(share, 1.0))
        return merit(self, motion, *rest)

    monkeypatch.setattr(Objective, "merit", charged)
    return fake_clock


@pytest.mark.parametrize("limit", [0.1, 0.5, 2.0])
def test_refine_ends_within_its_limit_when_a_gradient_does_not_fit(thesis, counted, limit):
    sc, traj = thesis
    t0 = time.perf_counter()
    out = refine(traj, sc, limit, FINE)
    assert time.perf_counter() - t0 <= limit + allowance(limit)
    assert plan_cost(out, sc) <= plan_cost(traj, sc)  # the input or better, and valid
    assert not out.violations(sc)


def test_a_gradient_takes_only_the_chunks_that_fit_before_its_deadline(thesis, counted):
    sc, traj = thesis
    deadline = time.perf_counter() + 0.3
    d = Descent(traj, sc, FINE, 0.5, deadline=deadline)
    assert d.g is None and d.result.iterations == 0  # owed: 11 s of differences
    # the plan itself (0.01 s: measures the seconds per plan), the plan's covariance
    # history (not on this clock), then the differences that fit in the 0.29 s left
    # (chunks filling 80 % of the time left; the later ones start later, cheaper)
    assert time.perf_counter() <= deadline
    assert 1 + 1 + 20 <= d.result.rollouts <= 1 + 1 + 29
    late = Descent(traj, sc, FINE, 0.5, deadline=time.perf_counter())
    assert late.result.rollouts == 1  # a deadline already past: no difference at all


def test_no_descent_starts_when_its_setup_cannot_end_in_time(thesis, counted):
    # After one descent set up on this clock (one plan: 0.01 s), a budget shorter than
    # that returns the best input as it is, with no descent; an invalid input is still
    # refused.
    sc, traj = thesis
    Descent(traj, sc, FINE, 0.5)
    t0 = time.perf_counter()
    out = refine_many([traj], sc, 0.005, FINE)
    assert out.trajectory is traj and out.iterations == 0 and out.rollouts == 0
    assert time.perf_counter() - t0 == 0.0  # nothing rolled out by the objective
    apart = dataclasses.replace(sc, min_separation=400.0)  # the lines are 300 m apart
    with pytest.raises(TrajectoryError, match="refine needs a valid plan"):
        refine_many([traj], apart, 0.005, FINE)


def test_first_round_turns_only_for_plans_the_round_buys_a_few_iterations():
    # least = setup + TURN_ITERATIONS × iteration: 0.1 + 3 × 0.05 = 0.25 s a turn
    from types import SimpleNamespace

    from planner.refine import TURN_ITERATIONS, first_round_turns

    assert TURN_ITERATIONS == 3
    best = SimpleNamespace(descent=SimpleNamespace(setup_s=0.1, step_s=0.05))
    assert first_round_turns(best, 0.4, 3) == 1  # a short budget: the best plan only
    assert first_round_turns(best, 0.6, 3) == 2
    assert first_round_turns(best, 5.0, 3) == 3  # never more than the plans
    assert first_round_turns(best, 0.01, 3) == 1  # never fewer than one
    unmeasured = SimpleNamespace(descent=SimpleNamespace(setup_s=0.0, step_s=0.0))
    assert first_round_turns(unmeasured, 0.4, 3) == 3


@pytest.mark.parametrize("limit", [0.5, 1.0, 1.5])
def test_no_line_search_starts_that_cannot_end_by_the_deadline(
    thesis, fake_clock, monkeypatch, limit
):
    # A slow machine: 0.05 s a plan, so a line search (8 plans) is 0.4 s, four times the
    # allowance, and cannot stop part-way; a step starts one only if the last one's
    # measured time fits before the deadline.
    merit = Objective.merit

    def slow(self, motion, *rest):
        share = motion.controls.shape[1] / self.horizon_steps
        fake_clock.advance(0.05 * len(motion.states) * min(share, 1.0))
        return merit(self, motion, *rest)

    monkeypatch.setattr(Objective, "merit", slow)
    sc, traj = thesis
    t0 = time.perf_counter()
    out = refine(traj, sc, limit)
    assert time.perf_counter() - t0 <= limit + allowance(limit)
    assert plan_cost(out, sc) <= plan_cost(traj, sc)
