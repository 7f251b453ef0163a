"""Tree-planner parameters against the scenario: defaults fitted, given values checked."""

import pytest

from planner import registry
from planner.problem.scenario import ScenarioError, scenario_from_dict
from planner.tree.params import CostRRTParams, TreeParams


def _short(planners=None):
    """A 400 m leg in a 15 s horizon: shorter than the 20 s default edge."""
    data = {
        "horizon": 15.0,
        "vehicles": [
            {"start": [0.0, 0.0, 0.0], "goal": [400.0, 0.0]},
            {"start": [0.0, 300.0, 0.0], "goal": [400.0, 300.0]},
        ],
    }
    if planners:
        data["planners"] = planners
    return scenario_from_dict(data, "short.toml")


def test_a_short_horizon_cuts_the_default_edge_time():
    # before: every tree planner (and the default pipeline) refused the scenario with
    # "planners.rrt-cost.edge_time: ... got 20.0", a key the file does not hold
    sc = _short()
    for name in ("rrt", "rrt-iterative", "rrt-cost"):
        registry.check_tables(sc, name)  # the command's check passes
    params = CostRRTParams.from_scenario(sc, "rrt-cost")
    assert params.edge_time == 15.0 and params.min_edge_time == 2.0
    assert TreeParams.from_scenario(sc, "rrt").edge_time == 15.0


def test_an_edge_time_the_file_gives_is_checked_not_cut():
    sc = _short({"rrt-cost": {"edge_time": 20.0}})
    with pytest.raises(ScenarioError, match=r"planners\.rrt-cost\.edge_time: expected a duration"):
        CostRRTParams.from_scenario(sc, "rrt-cost")
    sc = _short({"rrt-cost": {"edge_time": 10.0}})
    assert CostRRTParams.from_scenario(sc, "rrt-cost").edge_time == 10.0


def test_the_thesis_keeps_the_default():
    thesis = scenario_from_dict({}, "thesis.toml")
    assert CostRRTParams.from_scenario(thesis, "rrt-cost").edge_time == 20.0
