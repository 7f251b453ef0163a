"""The tree planners on teams with airplanes: air_pair (two airplanes) and air_ground (mixed).

Every flown plan is checked sample by sample from its states, independently of
``Trajectory.violations``: turn rate, climb rate ``|ż| ≤ v sin γ_max``, 3-D
separation, the altitude band and the goal spheres.  Searches are bounded by
iterations; the wall-clock limit is only a backstop.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estimation import layout
from estimation.models import Team, team_step
from estimation.models.airplane import DubinsAirplane
from estimation.models.unicycle import Unicycle
from planner import registry
from planner.costs.chord import chord_states
from planner.problem.geometry import FreeSpace
from planner.problem.scenario import ScenarioError, load_scenario
from planner.space.setup import make_problem
from planner.space.state_space import (
    array_to_state,
    joint_row,
    pose_positions,
    state_to_array,
    tree_poses,
)
from planner.testing import check_every_sample
from planner.tree import CostRRT

ROOT = Path(__file__).resolve().parents[3]
AIR_PAIR = ROOT / "examples" / "scenarios" / "air_pair.toml"
AIR_GROUND = ROOT / "examples" / "scenarios" / "air_ground.toml"
#: Iteration caps that solve both scenarios with the seeds below (rrt stops at its
#: first goal node; rrt-cost uses every iteration).
CAPS = {"rrt": 400, "rrt-cost": 60}
BACKSTOP = 300.0  # [s] wall-clock limit that only a hung planner reaches
MIXED = Team((DubinsAirplane, Unicycle, DubinsAirplane), altitudes=(0.0, 20.0, 0.0))


def plan(name, path, seed=1):
    sc = load_scenario(str(path))
    sc = replace(sc, planners={name: {"max_iterations": CAPS[name]}})
    return sc, registry.get(name)(sc, seed=seed, time_limit=BACKSTOP)


@pytest.mark.slow
@pytest.mark.ompl
@pytest.mark.parametrize("name", ["rrt", "rrt-cost"])
@pytest.mark.parametrize("path", [AIR_PAIR, AIR_GROUND], ids=["air_pair", "air_ground"])
def test_a_tree_plan_of_an_airplane_team_keeps_every_limit_and_repeats_with_its_seed(name, path):
    sc, result = plan(name, path)
    traj = result.trajectory
    assert traj is not None and traj.team == sc.team
    check_every_sample(traj, sc)
    assert traj.violations(sc) == [] and traj.goal_misses(sc) == []
    # the airplanes climb or descend on the way to their goals' heights
    rise = np.abs(sc.goal_points()[:, 2] - traj.joint_positions()[0, :, 2]) - sc.goal_tolerance
    assert (rise.max() > 0.0) == (path == AIR_PAIR)  # air_ground flies level
    for i in np.flatnonzero(rise > 0):
        assert np.ptp(traj.positions(i)[:, 2]) >= rise[i]
    again = plan(name, path)[1].trajectory
    np.testing.assert_array_equal(again.states, traj.states)
    np.testing.assert_array_equal(again.controls, traj.controls)


def test_tree_poses_and_joint_rows_are_inverse_on_a_mixed_team():
    rng = np.random.default_rng(3)
    row = rng.normal(size=(5, MIXED.state_dim))
    poses = tree_poses(row, MIXED)
    assert poses.shape == (5, 3, 4)
    np.testing.assert_array_equal(poses[:, 1, 3], 20.0)  # the ground vehicle's known altitude
    np.testing.assert_array_equal(poses[:, 0], row[:, [0, 1, 3, 2]])
    np.testing.assert_array_equal(joint_row(poses, MIXED), row)
    np.testing.assert_array_equal(pose_positions(poses)[:, 2], row[:, [7, 8, 9]])


@pytest.mark.ompl
def test_the_compound_space_holds_each_models_state():
    sc = load_scenario(str(AIR_GROUND))
    problem = make_problem(sc)
    state = problem.space.allocState()
    row = np.array(sc.start_state)
    row[2] += 7.0  # a height the start does not have
    np.testing.assert_array_equal(state_to_array(array_to_state(row, state, sc.team), sc.team), row)
    assert problem.checker.isValid(array_to_state(sc.start_state, state, sc.team))
    low = row.copy()
    low[2] = sc.altitude_range[0] - 1.0  # below the altitude band
    assert not problem.checker.isValid(array_to_state(low, state, sc.team))
    problem.release()


def test_free_space_valid_keeps_the_altitude_band_as_violations_do():
    sc = load_scenario(str(AIR_PAIR))
    free = FreeSpace(sc)
    zmin, zmax = sc.altitude_range
    p = np.array([[[0.0, 0.0, z], [0.0, 300.0, 300.0]] for z in (zmin - 1, zmin, zmax, zmax + 1)])
    np.testing.assert_array_equal(free.valid(p), [False, True, True, False])
    for path, ok in zip(p, free.valid(p), strict=True):
        assert (free.violations(np.stack([path, path])) == []) == ok


def test_3d_chord_states_follow_the_team_kinematics():
    rng = np.random.default_rng(5)
    steps = np.cumsum(rng.uniform(1.0, 3.0, size=(2, 8, 3, 3)), axis=1)
    pos = steps.copy()
    pos[..., 1, 2] = 20.0  # the ground vehicle at its known altitude
    moving = np.ones((2, 7, 3), dtype=bool)
    X, U = chord_states(pos, moving, 0.1, MIXED)
    assert X.shape == (2, 8, MIXED.state_dim) and U.shape == (2, 7, MIXED.control_dim)
    np.testing.assert_allclose(team_step(X[:, :-1], U, 0.1, MIXED), X[:, 1:], atol=1e-9)
    np.testing.assert_allclose(U[..., 2], np.diff(pos[..., 0, 2], axis=-1) / 0.1)
    with pytest.raises(ValueError, match="team"):
        chord_states(pos, moving, 0.1)


def test_team_position_var_is_the_trace_of_each_position_block():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(4, 9, 9))
    P = A @ np.swapaxes(A, -1, -2)
    np.testing.assert_array_equal(Team.uniform(3).position_var(P), layout.position_var(P))
    B = rng.normal(size=(MIXED.state_dim, MIXED.state_dim))
    Q = B @ B.T
    d = np.diag(Q)
    np.testing.assert_allclose(MIXED.position_var(Q), [d[:3].sum(), d[4:6].sum(), d[7:10].sum()])


@pytest.mark.ompl
def test_a_cost_without_3d_form_is_refused_in_one_line():
    sc = load_scenario(str(AIR_PAIR))
    sc = replace(sc, planners={"rrt-cost": {"cost": {"mode": "gramian"}}})
    problem = make_problem(sc)
    with pytest.raises(ScenarioError, match=r"planners\.rrt-cost\.cost: .*'rollout' cost only"):
        CostRRT(problem, "rrt-cost", 1)
    problem.release()
