"""FreeSpace: one boundary rule for the scenario check, the trajectory check and the planners."""

from dataclasses import replace

import numpy as np
import pytest

from planner.problem.geometry import FreeSpace, Violation
from planner.problem.scenario import Scenario, ScenarioError, Vehicle, check_geometry
from planner.problem.trajectory import Trajectory

SQUARE = ((100.0, -10.0), (120.0, -10.0), (120.0, 10.0), (100.0, 10.0))
TRIANGLE = ((2000.0, 500.0), (2300.0, 520.0), (2100.0, 900.0))
SCENARIO = replace(Scenario(), obstacles=(SQUARE, TRIANGLE), source="geometry")
(XMIN, XMAX), (YMIN, YMAX) = SCENARIO.workspace

# Points exactly on a boundary, and their neighbours; True means free.
POINTS = {
    "square left edge": ((100.0, 0.0), False),
    "square top edge": ((110.0, 10.0), False),
    "square corner": ((120.0, -10.0), False),
    "square inside": ((110.0, 0.0), False),
    "just left of the square": ((np.nextafter(100.0, 0.0), 0.0), True),
    "just above the square": ((110.0, np.nextafter(10.0, 11.0)), True),
    "triangle vertex": ((2100.0, 900.0), False),
    "triangle vertex 2": ((2300.0, 520.0), False),
    "workspace corner": ((XMIN, YMIN), True),
    "workspace right bound": ((XMAX, 0.0), True),
    "just outside the workspace": ((np.nextafter(XMAX, np.inf), 0.0), False),
    "open space": ((1000.0, 0.0), True),
}


def _scenario_with_goal(xy):
    far = Vehicle((0.0, 300.0, 0.0), (4000.0, 300.0))
    return replace(SCENARIO, vehicles=(Vehicle((0.0, -300.0, 0.0), tuple(xy)), far))


def _holding_at(xy):
    """Vehicle 1 holds still at ``xy`` (zero controls: the Euler step is exact)."""
    X = np.tile([xy[0], xy[1], 0.0, 0.0, 300.0, 0.0], (3, 1))
    return Trajectory(0.1, X, np.zeros((2, 4)), (0, 0))


def _check_geometry_says_free(scenario):
    try:
        check_geometry(scenario)
    except ScenarioError:
        return False
    return True


def _trajectory_says_free(traj, scenario):
    return not any(
        "vehicle 1 enters" in v or "vehicle 1 leaves" in v for v in traj.violations(scenario)
    )


@pytest.mark.parametrize("case", sorted(POINTS))
def test_the_three_uses_agree_on_boundary_points(case):
    xy, free = POINTS[case]
    checker = FreeSpace(SCENARIO)
    assert bool(checker.in_free_space(np.array(xy))) is free
    assert _check_geometry_says_free(_scenario_with_goal(xy)) is free
    assert _trajectory_says_free(_holding_at(xy), SCENARIO) is free


def test_batched_queries_match_point_by_point():
    checker = FreeSpace(SCENARIO)
    rng = np.random.default_rng(3)
    xy = np.column_stack([rng.uniform(XMIN - 100, XMAX + 100, 400), rng.uniform(-50, 950, 400)])
    xy[:50] = rng.uniform([90.0, -20.0], [130.0, 20.0], (50, 2))  # around the square
    batched = checker.in_free_space(xy.reshape(20, 20, 2))
    looped = [bool(checker.in_free_space(p)) for p in xy]
    assert batched.shape == (20, 20)
    assert batched.ravel().tolist() == looped
    assert 0 < sum(looped) < len(looped)
    contacts = checker.obstacle_contacts(xy)
    assert contacts.shape == (400, 2)
    np.testing.assert_array_equal(
        checker.in_free_space(xy), checker.in_workspace(xy) & ~contacts.any(axis=-1)
    )


def test_valid_checks_every_pair_for_any_team_size():
    checker = FreeSpace(replace(SCENARIO, min_separation=20.0))
    three = np.array([[0.0, 0.0], [0.0, 20.0], [500.0, 0.0]])
    assert checker.pairs(3) == ((0, 1), (0, 2), (1, 2))
    np.testing.assert_allclose(checker.separations(three), [20.0, 500.0, np.hypot(500.0, 20.0)])
    assert bool(checker.valid(three))  # exactly min_separation apart is allowed
    close = three.copy()
    close[2] = [10.0, 30.0]  # 14.1 m from vehicle 2
    assert not bool(checker.valid(close))
    in_square = three.copy()
    in_square[2] = [110.0, 0.0]
    assert not bool(checker.valid(in_square))
    batch = np.stack([three, close, in_square])
    assert checker.valid(batch).tolist() == [True, False, False]
    assert bool(checker.valid(three[:1]))  # one vehicle: no pair to check


def test_violations_name_vehicle_obstacle_pair_and_step():
    checker = FreeSpace(replace(SCENARIO, min_separation=20.0))
    k = np.arange(60, dtype=float)
    v1 = np.column_stack([3.0 * k, np.zeros_like(k)])  # reaches x = 100 at k = 33.3
    v2 = np.column_stack([3.0 * k, 40.0 - 0.5 * k])  # 20 m from v1 after k = 40
    v2[55:, 1] = YMAX + 1.0  # jumps out of the workspace at step 55
    got = checker.violations(np.stack([v1, v2], axis=1))
    assert got == [
        Violation("obstacle", (0,), 34, obstacle=0),
        Violation("workspace", (1,), 55),
        Violation("separation", (0, 1), 54, distance=13.0, limit=20.0),
    ]
    assert [str(v) for v in got] == [
        "vehicle 1 enters obstacle 0 at step 34",
        "vehicle 2 leaves the workspace at step 55",
        "vehicles 1 and 2 come 13 m apart at step 54, closer than min_separation 20 m",
    ]


def test_no_obstacles_and_a_free_path_give_no_violations():
    checker = FreeSpace(Scenario())
    assert checker.n_obstacles == 0
    path = np.stack([[[0.0, 0.0], [0.0, 300.0]], [[10.0, 0.0], [10.0, 300.0]]])
    assert checker.violations(path) == []
    assert checker.obstacle_contacts(path).shape == (2, 2, 0)


def test_a_chord_through_a_wall_thinner_than_a_step_is_a_collision():
    # before: only the samples were checked, and plans labelled solved flew through a
    # 0.5 m wall between two samples 3 m apart (each planner but one did)
    wall = ((2000.0, -400.0), (2000.5, -400.0), (2000.5, 150.0), (2000.0, 150.0))
    checker = FreeSpace(replace(Scenario(), obstacles=(wall,)))
    x = 1998.0 + 3.0 * np.arange(4)  # 1998, 2001, ...: no sample in the wall
    v1 = np.column_stack([x, np.zeros(4)])
    v2 = np.column_stack([x, np.full(4, 300.0)])  # above the wall's top
    path = np.stack([v1, v2], axis=1)
    assert not checker.obstacle_contacts(path).any()
    assert checker.violations(path) == [Violation("obstacle", (0,), 0, obstacle=0, crossing=True)]
    assert str(checker.violations(path)[0]) == "vehicle 1 crosses obstacle 0 between steps 0 and 1"
    assert checker.chord_contacts(v1)[:, 0].tolist() == [True, False, False]
    # the refiner's feasibility applies the same rule to a whole path, chords included
    assert checker.valid(path).all() and not checker.path_valid(path)
    assert FreeSpace(Scenario()).path_valid(path)  # no wall: valid
    v1[1, 0] = 2000.25  # now a sample is in it: it enters at that step
    assert checker.violations(np.stack([v1, v2], axis=1)) == [
        Violation("obstacle", (0,), 1, obstacle=0)
    ]


def test_a_chord_over_a_prism_is_free_and_one_into_it_is_not():
    box = ((100.0, -10.0), (120.0, -10.0), (120.0, 10.0), (100.0, 10.0))
    air = replace(Scenario(), obstacles=(box,), obstacle_heights=((0.0, 50.0),))
    checker = FreeSpace(air, team=Scenario().team)
    over = np.array([[98.0, 0.0, 60.0], [122.0, 0.0, 51.0]])  # above the top all the way
    into = np.array([[98.0, 0.0, 60.0], [122.0, 0.0, 40.0]])  # z 50 is reached over the box
    assert checker.chord_contacts(over).tolist() == [[False]]
    assert checker.chord_contacts(into).tolist() == [[True]]
