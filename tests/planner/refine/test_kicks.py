"""The kicks of :func:`planner.refine.refine_many` (basin hopping) respect the clock."""

import time

import numpy as np

from planner import registry
from planner.problem.scenario import load_scenario
from planner.refine import RefineParams, kicked_start


def test_a_kick_draws_nothing_after_its_deadline():
    sc = load_scenario("thesis")
    plan = registry.get("sine-diff")(sc, seed=1, time_limit=1).trajectory
    params = RefineParams()
    past = time.perf_counter() - 1.0
    assert kicked_start(plan, sc, params, np.random.default_rng(1), deadline=past) is None
    c = kicked_start(plan, sc, params, np.random.default_rng(1))  # no deadline: a feasible kick
    assert c is not None and np.isfinite(c).all() and np.abs(c).max() > 0
