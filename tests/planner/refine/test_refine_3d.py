"""The refiner on teams with airplanes: lateral and vertical bumps, every limit at every sample.

Refinements are bounded by gradient evaluations (``max_iterations``); the
wall-clock limit is only a backstop.  Every refined plan is checked from its
states and controls by :func:`planner.testing.check_every_sample` (turn rate,
climb rate, 3-D separation, altitude band, obstacles with prisms, goal spheres).
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from planner.families import make_family
from planner.pipeline import plan
from planner.problem.scenario import load_scenario
from planner.refine import RefineParams, plan_cost, refine_many
from planner.refine.controls import SteeringPerturbation, bump_curvature, bump_slope
from planner.refine.objective import Objective
from planner.testing import check_every_sample

ROOT = Path(__file__).resolve().parents[3]
AIR_PAIR = ROOT / "examples" / "scenarios" / "air_pair.toml"
AIR_GROUND = ROOT / "examples" / "scenarios" / "air_ground.toml"
BACKSTOP = 300.0  # [s] wall-clock limit that only a hung refinement reaches
#: A prism under vehicle 2's last kilometres (air_pair: it descends from 300 m to 200 m).
PRISM = """
[[obstacles]]
polygon = [[2500.0, 200.0], [3800.0, 200.0], [3800.0, 400.0], [2500.0, 400.0]]
z = [0.0, 185.0]
"""


def air_pair_with_prism(tmp_path):
    path = tmp_path / "air_prism.toml"
    path.write_text(AIR_PAIR.read_text() + PRISM)
    return load_scenario(str(path))


def climb_columns(team):
    return [c + 2 for i, c in enumerate(team.control_offsets) if team.has_altitude(i)]


def test_bump_slope_is_the_derivative_of_the_spline_and_integrates_to_it():
    u = np.linspace(-0.5, 4.5, 5001)
    h = u[1] - u[0]
    slope = bump_slope(u)
    # its derivative is the curvature (central differences, away from the kinks)
    fd = np.gradient(slope, h)
    smooth = np.min(np.abs(u[:, None] - np.arange(5)[None]), axis=1) > 2 * h
    np.testing.assert_allclose(fd[smooth], bump_curvature(u)[smooth], atol=1e-6)
    # ∫₀² B₃' = B₃(2) = 2/3 (the peak), ∫₀⁴ B₃' = 0 (the bump ends where it began)
    inner = (u >= 0) & (u <= 2)
    assert np.trapezoid(slope[inner], u[inner]) == pytest.approx(2 / 3, abs=1e-6)
    assert np.trapezoid(slope, u) == pytest.approx(0.0, abs=1e-9)


def test_the_airplanes_channels_and_limits_come_from_the_model():
    sc = load_scenario(str(AIR_GROUND))  # air, ground, air
    traj, _ = make_family("straight", sc)
    space = SteeringPerturbation(traj, sc, 15.0)
    # (vehicle, joint control column, kind): the ground vehicle has no climb channel
    assert space.channels == (
        (0, 1, "lateral"), (0, 2, "vertical"), (1, 4, "lateral"), (2, 6, "lateral"),
        (2, 7, "vertical"),
    )  # fmt: skip
    # the climb limit at the scenario speed: 30 m/s × sin 0.35 rad
    assert space.limit[0, 1] == pytest.approx(30.0 * 0.34289780745545134, rel=1e-12)
    assert np.all(space.limit[:, [0, 2, 3]] == sc.max_turn_rate)


def test_a_vertical_bump_moves_only_its_climb_rate_and_keeps_the_height_after_it():
    sc = load_scenario(str(AIR_PAIR))
    traj, _ = make_family("straight", sc)
    T = 15.0
    space = SteeringPerturbation(traj, sc, T)
    J = space.shape[1]
    c = np.zeros((1,) + space.shape)
    c[0, 1, 2] = 25.0  # vehicle 1's third vertical bump, 25 m up at its peak
    u0, u1 = space.controls(np.zeros((1, space.size)))[0], space.controls(c.reshape(1, -1))[0]
    changed = np.argwhere(u1 != u0)
    assert set(changed[:, 1]) == {2}  # vehicle 1's climb rate only
    k = np.arange(len(u0)) * sc.dt
    assert k[changed[:, 0]].min() >= 2 * T and k[changed[:, 0]].max() <= 6 * T
    m0, m1 = space.motion(np.zeros((1, space.size))), space.motion(c.reshape(1, -1))
    z0, z1 = m0.states[0, :, 2], m1.states[0, :, 2]
    mid, after = round(4 * T / sc.dt), round(6 * T / sc.dt) + 1
    assert z1[mid] - z0[mid] == pytest.approx(25.0 * 1.5 * 2 / 3, rel=1e-2)  # the peak
    np.testing.assert_allclose(z1[after:], z0[after:], atol=1e-9)  # back on the plan
    np.testing.assert_array_equal(m1.states[0, :, [0, 1, 3]], m0.states[0, :, [0, 1, 3]])
    assert J > 3
    # a huge bump is clipped to the climb limit, never beyond it
    c[0, 1, 2] = 1e6
    climb = np.abs(space.controls(c.reshape(1, -1))[0, :, 2])
    assert np.all(climb <= space.limit[:, 1]) and np.any(climb == space.limit[:, 1])


def test_a_climb_into_a_prism_is_infeasible(tmp_path):
    sc = air_pair_with_prism(tmp_path)
    traj, _ = make_family("straight", sc)
    space = SteeringPerturbation(traj, sc, 15.0)
    objective = Objective(sc)
    c = np.zeros((2,) + space.shape)
    c[1, 3, -1] = -80.0  # vehicle 2's last vertical bump (60-120 s), down into the prism
    motion = space.motion(c.reshape(2, -1))
    p = motion.positions[1, :, 1]  # (K+1, 3)
    over = (p[:, 0] >= 2500.0) & (p[:, 0] <= 3800.0) & (p[:, 2] < 185.0)
    assert over.any() and p[:, 2].min() > sc.altitude_range[0]  # in the prism, not the ground
    assert list(objective.feasible(motion)) == [True, False]
    assert list(Objective(load_scenario(str(AIR_PAIR))).feasible(motion)) == [True, True]


@pytest.mark.parametrize("case", ["air_pair_prism", "air_ground"])
def test_a_refined_airplane_plan_keeps_every_limit_at_every_sample(tmp_path, case):
    sc = air_pair_with_prism(tmp_path) if case == "air_pair_prism" else load_scenario(
        str(AIR_GROUND)
    )  # fmt: skip
    start, _ = make_family("straight", sc)
    ref = refine_many([start], sc, BACKSTOP, RefineParams(max_iterations=6), kicks=False)
    traj = ref.trajectory
    assert traj.planner.endswith("+refine") and traj.team == sc.team
    check_every_sample(traj, sc)
    assert traj.violations(sc) == [] and traj.goal_misses(sc) == []
    assert ref.cost == pytest.approx(plan_cost(traj, sc), rel=1e-9)
    assert ref.cost < 0.99 * ref.initial_cost  # the bumps pay
    # the vertical channel moved: the airplanes' climb rates are no longer the straight's
    cols = climb_columns(sc.team)
    n = min(start.steps, traj.steps)
    assert np.abs(traj.controls[:n, cols] - start.controls[:n, cols]).max() > 1e-3


def test_the_default_pipeline_refines_rrt_cost_on_a_mixed_team():
    sc = load_scenario(str(AIR_GROUND))
    sc = replace(sc, planners={"rrt-cost": {"max_iterations": 60}})
    result = plan(
        "rrt-cost", sc, seed=1, time_limit=BACKSTOP, params=RefineParams(max_iterations=3)
    )
    assert result.solved and result.trajectory.planner == "rrt-cost+refine"
    info = result.info["refine"]
    assert "skipped" not in info and info["cost"] <= info["initial_cost"]
    check_every_sample(result.trajectory, sc)
