"""OMPL's planners on a team with airplanes: VanaOwen curves, flown by our model, every limit kept.

The baselines run on the compound of each vehicle model's OMPL space; an
airplane's ``VanaOwenStateSpace`` is built with the steepest pitch our model
flies (``flyable_pitch``) and the validity checker refuses a state steeper than
that (a VanaOwen curve may loop in the vertical plane).  The plan flies each
airplane along its own space's curves at the horizontal speed and is checked
sample by sample from its states (:func:`planner.testing.check_every_sample`).
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from planner import registry
from planner.problem.scenario import load_scenario
from planner.space.setup import make_problem
from planner.space.state_space import array_to_state, flyable_pitch
from planner.testing import check_every_sample

ROOT = Path(__file__).resolve().parents[2]
AIR_PAIR = ROOT / "examples" / "scenarios" / "air_pair.toml"
AIR_GROUND = ROOT / "examples" / "scenarios" / "air_ground.toml"
BACKSTOP = 300.0  # [s] wall-clock limit that only a hung planner reaches


def test_the_flyable_pitch_keeps_the_climb_limit_at_the_horizontal_speed():
    sc = load_scenario(str(AIR_GROUND))  # air, ground, air
    pitch = flyable_pitch(sc, 0)
    limit = sc.control_limits(0, sc.speed)[2] / sc.speed  # |ż| / v allowed
    assert 0.998 * limit <= np.tan(pitch) <= limit  # a path at that pitch climbs within it
    assert pitch < sc.max_pitch and flyable_pitch(sc, 1) == 0.0  # the ground vehicle: none


@pytest.mark.ompl
def test_a_state_steeper_than_the_airplane_flies_is_invalid():
    sc = load_scenario(str(AIR_PAIR))
    problem = make_problem(sc)
    state = problem.space.allocState()
    array_to_state(sc.start_state, state, sc.team)
    assert problem.checker.isValid(state)
    state[1].setPitch(flyable_pitch(sc, 1) * 0.99)
    assert problem.checker.isValid(state)
    state[1].setPitch(np.pi / 2)  # on a vertical loop of a VanaOwen curve
    assert not problem.checker.isValid(state)
    problem.release()


@pytest.mark.ompl
@pytest.mark.parametrize("path", [AIR_PAIR, AIR_GROUND], ids=["air_pair", "air_ground"])
def test_ompl_rrtconnect_plans_an_airplane_team_within_every_limit(path):
    sc = load_scenario(str(path))
    sc = replace(sc, planners={"ompl-rrtconnect": {"max_iterations": 3000}})
    result = registry.get("ompl-rrtconnect")(sc, seed=1, time_limit=BACKSTOP)
    assert result.solved, result.info
    traj = result.trajectory
    assert traj.team == sc.team
    check_every_sample(traj, sc)
    # the airplanes fly the heights of their curves: climbs where the goals ask for them
    rise = np.abs(sc.goal_points()[:, 2] - traj.joint_positions()[0, :, 2]) - sc.goal_tolerance
    for i in np.flatnonzero(rise > 0):
        assert np.ptp(traj.positions(i)[:, 2]) >= rise[i]
