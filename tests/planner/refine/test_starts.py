"""The spread-converge-pass starts (:mod:`planner.refine.starts`).

Built plans are valid sample by sample, rated by the refiner's exact cost (equal to
the numpy rollout of the built trajectory), best first; the pattern search never
makes the best start worse; a scenario no shape fits gives no start.
"""

import dataclasses

import numpy as np
import pytest

from planner.problem.scenario import load_scenario
from planner.refine import plan_cost, plan_problems, prepare
from planner.refine.starts import NAME, pass_motion, pass_starts, shape_grid


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    prepare()


@pytest.mark.parametrize("name", ["thesis", "examples/scenarios/obstacles.toml"])
def test_pass_starts_are_valid_and_best_first(name):
    sc = load_scenario(name)
    starts = pass_starts(sc, 3, rounds=0)
    assert starts, "some shape of the grid fits the scenario"
    costs = [plan_cost(t, sc) for t in starts]
    assert costs == sorted(costs)
    for t in starts:
        assert t.planner == NAME and plan_problems(t, sc) == []


def test_the_pattern_search_never_makes_the_best_start_worse():
    sc = load_scenario("thesis")
    grid = plan_cost(pass_starts(sc, 1, rounds=0)[0], sc)
    searched = plan_cost(pass_starts(sc, 1, rounds=2)[0], sc)
    assert searched <= grid


def test_shapes_start_at_the_scenarios_poses_and_keep_the_turn_rate_limit():
    sc = load_scenario("examples/scenarios/team_beacon.toml")
    shapes = shape_grid(sc)[:6]
    m = pass_motion(sc, shapes)
    starts = np.array([v.start for v in sc.vehicles])
    np.testing.assert_array_equal(m.positions[:, 0], np.broadcast_to(starts[:, :2], (6, 3, 2)))
    assert np.abs(m.turn_rate).max() <= sc.max_turn_rate


def test_no_start_where_every_shape_breaks_the_scenario():
    # a wall between the lanes over every pass point: every shape hits it
    sc = load_scenario("thesis")
    wall = ((200.0, 60.0), (3800.0, 60.0), (3800.0, 240.0), (200.0, 240.0))
    blocked = dataclasses.replace(sc, obstacles=(wall,))
    assert pass_starts(blocked, 1, rounds=0) == []
