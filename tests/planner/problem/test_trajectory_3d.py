"""Trajectories of airplanes and mixed teams: every sample keeps its limits, or is named."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from planner.problem.scenario import load_scenario
from planner.problem.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[3]
AIR_GROUND = load_scenario(ROOT / "examples" / "scenarios" / "air_ground.toml")
AIR_PAIR = load_scenario(ROOT / "examples" / "scenarios" / "air_pair.toml")


def straight(scenario, climb=None, steps=1340):
    """Every vehicle straight to its goal at the scenario speed (airplanes climb evenly)."""
    paths = []
    for v in scenario.vehicles:
        start = np.asarray(v.start[: len(v.goal)], dtype=float)
        goal = np.asarray(v.goal, dtype=float)
        a = np.linspace(0.0, 1.0, steps + 1)[:, None]
        path = start + a * (goal - start)
        if climb is not None and len(v.goal) == 3:
            path[:, 2] = start[2] + climb(a[:, 0]) + a[:, 0] * (goal[2] - start[2])
        paths.append(path)
    return Trajectory.from_positions(scenario.dt, tuple(paths), "test", team=scenario.team)


def test_a_straight_mixed_team_plan_is_valid_and_ends_in_its_goal_spheres():
    traj = straight(AIR_GROUND)
    assert traj.states.shape == (1341, 11) and traj.controls.shape == (1340, 8)
    assert traj.violations(AIR_GROUND) == [] and traj.goal_misses(AIR_GROUND) == []
    p = traj.joint_positions()
    assert p.shape == (1341, 3, 3) and (p[:, 1, 2] == 0.0).all()  # the ground robot's altitude
    back = Trajectory.from_dict(traj.to_dict())
    assert back.team == traj.team
    np.testing.assert_array_equal(back.states, traj.states)


def test_the_climb_rate_is_held_to_speed_times_sin_max_pitch_at_every_sample():
    # vehicle 1's goal is 200 m up: a straight climb needs 200/4000 of the speed, fine
    assert straight(AIR_PAIR).violations(AIR_PAIR) == []
    # a hump of 600 m in the first tenth of the leg climbs at ~45 m/s: too steep
    hump = straight(AIR_PAIR, climb=lambda a: 600.0 * np.sin(np.pi * np.clip(a * 10, 0, 1)))
    problems = hump.violations(AIR_PAIR)
    assert any("vehicle 1 climb rate" in p and "exceeds speed × sin(max_pitch)" in p
               for p in problems)  # fmt: skip
    gentle = straight(AIR_PAIR, climb=lambda a: 60.0 * np.sin(2 * np.pi * a))
    assert gentle.violations(AIR_PAIR) == []
    assert np.abs(gentle.controls[:, 2]).max() > 1.0  # it does climb and dive


def test_separation_is_3d_distance():
    s = dataclasses.replace(AIR_PAIR, min_separation=20.0)
    v1, v2 = s.vehicles
    above = dataclasses.replace(v2, start=(0.0, 0.0, 330.0, 0.0), goal=(4000.0, 0.0, 330.0))
    close = dataclasses.replace(v2, start=(0.0, 0.0, 310.0, 0.0), goal=(4000.0, 0.0, 310.0))
    level = dataclasses.replace(v1, goal=(4000.0, 0.0, 300.0))
    ok = dataclasses.replace(s, vehicles=(level, above))
    assert straight(ok).violations(ok) == []  # 30 m straight above: apart in 3-D
    bad = dataclasses.replace(s, vehicles=(level, close))
    assert any("come 10 m apart" in p for p in straight(bad).violations(bad))


def test_prisms_are_obstacles_only_within_their_heights():
    square = ((1800.0, -400.0), (2200.0, -400.0), (2200.0, 400.0), (1800.0, 400.0))
    low = dataclasses.replace(AIR_GROUND, obstacles=(square,), obstacle_heights=((0.0, 300.0),))
    problems = straight(low).violations(low)
    # the airplane at 200 m and the ground robot at 0 m hit it; the one at 400 m flies over
    assert any("vehicle 1 enters obstacle 0" in p for p in problems)
    assert any("vehicle 2 enters obstacle 0" in p for p in problems)
    assert not any("vehicle 3 enters" in p for p in problems)
    wall = dataclasses.replace(AIR_GROUND, obstacles=(square,), obstacle_heights=())
    assert any("vehicle 3 enters obstacle 0" in p for p in straight(wall).violations(wall))


def test_an_airplane_leaving_the_altitude_band_is_named():
    dive = straight(AIR_PAIR, climb=lambda a: -280.0 * np.sin(np.pi * a))
    assert any("vehicle 2 leaves the workspace" in p for p in dive.violations(AIR_PAIR))


def test_a_sharp_turn_is_named():
    traj = straight(AIR_PAIR)
    xs = traj.positions(0).copy()
    xs[700:, 1] += np.minimum(np.arange(641) * 3.0, 300.0)  # a kink of 6° per step
    kinked = Trajectory.from_positions(
        AIR_PAIR.dt, (xs, traj.positions(1)), "test", team=AIR_PAIR.team
    )
    assert any("vehicle 1 turn rate" in p for p in kinked.violations(AIR_PAIR))


@pytest.mark.parametrize("bad", ["team", "columns"])
def test_bad_trajectories_are_refused(bad):
    from planner.problem.trajectory import TrajectoryError

    traj = straight(AIR_PAIR)
    if bad == "team":
        with pytest.raises(TrajectoryError, match=r"expected states with shape \(K\+1, 8\)"):
            Trajectory(traj.dt, traj.states[:, :6], traj.controls, traj.arrival_step,
                       team=AIR_PAIR.team)  # fmt: skip
    else:
        with pytest.raises(TrajectoryError, match="expected vehicle 1's path with 3 columns"):
            Trajectory.from_positions(
                0.1, (traj.positions(0)[:, :2], traj.positions(1)), team=AIR_PAIR.team
            )
