"""Joint Dubins space: numpy Dubins vs OMPL, conversions, validity, goal, bad problems."""

from dataclasses import replace

import numpy as np
import pytest
from ompl import base as ob

from planner.problem.scenario import Vehicle, load_scenario
from planner.registry import PlanningError
from planner.space import dubins
from planner.space.goal import GOAL_SAMPLE_SHARE, goal_distance, sample_goal_poses
from planner.space.setup import make_problem
from planner.space.state_space import array_to_state, state_to_array, steering_radius
from planner.space.validity import FreeSpaceChecker, sample_checker

pytestmark = pytest.mark.ompl

OBSTACLES = "examples/scenarios/obstacles.toml"
RADIUS = 200.0


def random_poses(rng, n, spread=1000.0):
    return np.column_stack([rng.uniform(-spread, spread, (n, 2)), rng.uniform(-np.pi, np.pi, n)])


def ompl_dubins(radius):
    space = ob.DubinsStateSpace(radius)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(-1e5)
    bounds.setHigh(1e5)
    space.setBounds(bounds)
    return space


def set_pose(state, pose):
    state.setXY(float(pose[0]), float(pose[1]))
    state.setYaw(float(pose[2]))


# ---------------------------------------------------------------- Dubins


@pytest.mark.parametrize("near", [False, True])
def test_dubins_length_equals_ompl_and_path_ends_at_goal(near):
    rng = np.random.default_rng(3 + near)
    a = random_poses(rng, 400)
    b = random_poses(rng, 400)
    if near:  # within a turning diameter: the CCC words and short paths
        b[:, :2] = a[:, :2] + rng.uniform(-2 * RADIUS, 2 * RADIUS, (400, 2))
    word, seg = dubins.shortest_paths(a, b, RADIUS)
    space = ompl_dubins(RADIUS)
    s1, s2 = space.allocState(), space.allocState()
    expected = []
    for p, q in zip(a, b, strict=True):
        set_pose(s1, p)
        set_pose(s2, q)
        expected.append(space.distance(s1, s2))
    np.testing.assert_allclose(seg.sum(axis=-1), expected, rtol=1e-9, atol=1e-7)
    end = dubins.end_pose(a, word, seg, RADIUS)
    np.testing.assert_allclose(end[:, :2], b[:, :2], atol=1e-7)
    np.testing.assert_allclose(np.cos(end[:, 2] - b[:, 2]), 1.0, atol=1e-12)
    assert not near or {4, 5} & set(word.tolist()), "no CCC word exercised"


def test_dubins_sample_matches_ompl_interpolate_and_goes_straight_past_the_end():
    rng = np.random.default_rng(7)
    a, b = random_poses(rng, 30), random_poses(rng, 30)
    word, seg = dubins.shortest_paths(a, b, RADIUS)
    length = seg.sum(axis=-1)
    space = ompl_dubins(RADIUS)
    s1, s2, out = space.allocState(), space.allocState(), space.allocState()
    fractions = np.array([0.0, 0.13, 0.5, 0.77, 1.0])
    got = dubins.sample(a, word, seg, RADIUS, fractions[None] * length[:, None])
    for i in range(len(a)):
        set_pose(s1, a[i])
        set_pose(s2, b[i])
        for j, f in enumerate(fractions):
            space.interpolate(s1, s2, float(f), out)
            np.testing.assert_allclose(got[i, j, :2], [out.getX(), out.getY()], atol=1e-6)
    past = dubins.sample(a, word, seg, RADIUS, (length + 100.0)[:, None])[:, 0]
    end = dubins.end_pose(a, word, seg, RADIUS)
    step = 100.0 * np.column_stack([np.cos(end[:, 2]), np.sin(end[:, 2])])
    np.testing.assert_allclose(past[:, :2], end[:, :2] + step, atol=1e-6)


def test_dubins_samples_are_unit_speed_and_curvature_bounded():
    rng = np.random.default_rng(11)
    a, b = random_poses(rng, 50), random_poses(rng, 50)
    word, seg = dubins.shortest_paths(a, b, RADIUS)
    s = np.linspace(0.0, 1.0, 2001)[None] * seg.sum(axis=-1, keepdims=True)
    p = dubins.sample(a, word, seg, RADIUS, s)
    ds = np.diff(s, axis=-1)
    chord = np.hypot(*np.diff(p[..., :2], axis=1).transpose(2, 0, 1))
    assert np.all(chord <= ds + 1e-9)
    np.testing.assert_allclose(chord, ds, rtol=1e-4)
    assert np.all(np.abs(np.diff(p[..., 2], axis=1)) <= ds / RADIUS + 1e-12)


# ---------------------------------------------------------------- space


def test_state_array_round_trip_and_space_shape():
    problem = make_problem(load_scenario("thesis"))
    assert problem.space.getDimension() == 6 and problem.n_vehicles == 2
    row = np.array([10.0, -20.0, 0.5, 300.0, 400.0, -1.0])
    state = problem.space.allocState()
    np.testing.assert_array_equal(state_to_array(array_to_state(row, state), 2), row)
    np.testing.assert_array_equal(problem.to_array(state), row)
    radius = steering_radius(problem.scenario)
    assert radius > problem.scenario.turning_radius
    for i in range(2):
        sub = problem.space.getSubspace(i)
        assert isinstance(sub, ob.DubinsStateSpace)
        a, b = sub.allocState(), sub.allocState()
        a.setXY(0.0, 0.0)
        a.setYaw(0.0)
        b.setXY(0.0, 0.0)
        b.setYaw(np.pi)  # turning by π takes at least π r of arc at the steering radius r
        assert sub.distance(a, b) >= np.pi * radius - 1e-9
    problem.release()


def test_ompl_sanity_checks_pass_but_for_the_asymmetry_dubins_has_by_design():
    problem = make_problem(load_scenario("thesis"))
    # StateSpace::SanityChecks bits; Dubins distance and interpolation are
    # asymmetric, so the symmetry, interpolation and distance-bound checks fail.
    symmetric, interpolation, bounded = 1 << 2, 1 << 3, 1 << 5
    masked = 0x1FE & ~(symmetric | interpolation | bounded)
    # OMPL draws random states here; Dubins lengths of km-long paths agree to ~1e-4 m
    # through a midpoint (measured: 2.5% of checks fail at 1e-4 m, none of 400 at
    # 1e-3 m), so the triangle-inequality tolerance is 1 cm, 1e-6 of the workspace.
    for space in (problem.space, problem.space.getSubspace(0)):
        space.sanityChecks(1e-6, 1e-2, masked)
        with pytest.raises(Exception, match="symmetric"):
            space.sanityChecks(1e-6, 1e-4, symmetric)
    problem.release()


def test_problem_checker_is_free_space_one_state_at_a_time():
    sc = load_scenario(OBSTACLES)
    problem = make_problem(sc)
    assert isinstance(problem.si.getStateValidityChecker(), FreeSpaceChecker)
    state = problem.si.allocState()
    ok = [[0.0, 0.0], [0.0, 300.0]]
    cases = {
        "valid": (ok, True),
        "outside x": ([[-600.0, 0.0], [0.0, 300.0]], False),
        "outside y": ([[0.0, 0.0], [0.0, 1400.0]], False),
        "in obstacle 1": ([[1400.0, 0.0], [0.0, 300.0]], False),
        "in obstacle 2": ([[0.0, 0.0], [2800.0, 300.0]], False),
        "too close": ([[0.0, 0.0], [0.0, 19.0]], False),
        "just far enough": ([[0.0, 0.0], [0.0, 20.0]], True),
    }
    got = {}
    for name, (positions, _) in cases.items():
        row = np.column_stack([positions, np.zeros(2)]).reshape(-1)
        got[name] = problem.si.isValid(array_to_state(row, state))
    assert got == {k: v[1] for k, v in cases.items()}
    problem.release()


def _random_rows(rng):
    rows = np.column_stack(
        [
            rng.uniform(-600, 4600, 300),
            rng.uniform(-1100, 1400, 300),
            rng.uniform(-3, 3, 300),
            rng.uniform(-600, 4600, 300),
            rng.uniform(-1100, 1400, 300),
            rng.uniform(-3, 3, 300),
        ]
    )
    rows[:100, 3:5] = rows[:100, 0:2] + rng.uniform(-30, 30, (100, 2))  # separation cases
    return rows


def test_ompl_validity_checker_returns_bool_and_agrees_with_the_batched_checker():
    sc = load_scenario(OBSTACLES)
    problem = make_problem(sc)
    si = problem.si
    rows = _random_rows(np.random.default_rng(5))
    state = si.allocState()
    ompl = [si.isValid(array_to_state(r, state)) for r in rows]
    poses = rows.reshape(1, -1, 2, 3)
    batched = ~sample_checker(si)(poses, np.ones(poses.shape[:2], dtype=bool))[0]
    assert all(type(v) is bool for v in ompl)
    assert ompl == batched.tolist()
    assert 0 < sum(ompl) < len(ompl)
    problem.release()


def test_a_foreign_checker_is_asked_sample_by_sample_up_to_the_first_invalid():
    sc = load_scenario(OBSTACLES)
    problem = make_problem(sc)
    rows = _random_rows(np.random.default_rng(6)).reshape(30, 10, 2, 3)  # 30 edges of 10
    mask = np.ones(rows.shape[:2], dtype=bool)
    mask[:, 0] = False  # an edge's first sample is its parent: not checked
    ours = sample_checker(problem.si)(rows, mask)
    asked = []
    checker = problem.checker

    def foreign(state):
        asked.append(problem.to_array(state))
        return checker.isValid(state)

    problem.setup.setStateValidityChecker(foreign)
    theirs = sample_checker(problem.si)(rows, mask)
    first = [np.flatnonzero(r)[:1].tolist() for r in ours]
    assert [np.flatnonzero(r).tolist() for r in theirs] == first
    expected = [rows[c, 1 : (f[0] if f else 9) + 1] for c, f in enumerate(first)]
    np.testing.assert_array_equal(asked, np.concatenate(expected).reshape(-1, 6))
    assert 0 < sum(map(len, first)) < len(first)
    problem.release()


def test_goal_holds_within_tolerance_at_any_heading_and_samples_satisfy_it():
    sc = load_scenario("thesis")
    problem = make_problem(sc)
    goal = problem.goal
    state = problem.si.allocState()
    inside = np.array([4049.0, 0.0, 2.0, 4000.0, 251.0, -3.0])
    outside = np.array([4051.0, 0.0, 0.0, 4000.0, 300.0, 0.0])
    assert goal.isSatisfied(array_to_state(inside, state))
    assert goal.distanceGoal(state) == 0.0
    assert not goal.isSatisfied(array_to_state(outside, state))
    assert goal.distanceGoal(state) == pytest.approx(1.0)
    for _ in range(50):
        goal.sampleGoal(state)
        assert goal.isSatisfied(state)
    # finite: BIT* draws goal samples while there are more (2**31 - 1 made it run for ever)
    assert 0 < goal.maxSampleCount() <= 1000
    d = goal_distance(np.array([[[4000.0, 100.0], [4000.0, 300.0]]]), sc.goals, 50.0)
    assert d.tolist() == [50.0]
    problem.release()


def test_goal_sampling_is_seeded_and_is_the_one_goal_sampler():
    sc = load_scenario("thesis")
    draws = []
    for _ in range(2):
        problem = make_problem(sc, seed=9)
        state = problem.si.allocState()
        rows = []
        for _ in range(20):
            problem.goal.sampleGoal(state)
            rows.append(problem.to_array(state))
        draws.append(np.array(rows))
        headings = problem.goal.headings
        problem.release()
    np.testing.assert_array_equal(draws[0], draws[1])
    # OMPL's sampleGoal and the tree's goal targets are one function's draws
    rng = np.random.default_rng(9)
    expected = np.concatenate([sample_goal_poses(rng, 1, sc.goals, headings, 50.0) for _ in rows])
    np.testing.assert_array_equal(draws[0], expected.reshape(20, 6))
    d = np.linalg.norm(draws[0].reshape(20, 2, 3)[..., :2] - sc.goals, axis=-1)
    assert d.max() <= GOAL_SAMPLE_SHARE * sc.goal_tolerance
    np.testing.assert_allclose(
        draws[0].reshape(20, 2, 3)[..., 2], np.broadcast_to(headings, (20, 2))
    )


@pytest.mark.parametrize(
    ("vehicles", "message"),
    [
        (
            (
                Vehicle((np.nan, 0.0, 0.0), (4000.0, 0.0)),
                Vehicle((0.0, 300.0, 0.0), (4000.0, 300.0)),
            ),
            r"vehicles\[0\]\.start: expected finite numbers",
        ),
        (
            (Vehicle((0.0, 0.0, 0.0), (4000.0, 0.0)), Vehicle((0.0, 300.0, 0.0), (4000.0, np.inf))),
            r"vehicles\[1\]\.goal: expected finite numbers",
        ),
        (
            (
                Vehicle((1400.0, 0.0, 0.0), (4000.0, 0.0)),
                Vehicle((0.0, 300.0, 0.0), (4000.0, 300.0)),
            ),
            r"vehicles\[0\]\.start: \(1400, 0\) is inside obstacles\[0\]",
        ),
        (
            (Vehicle((0.0, 0.0, 0.0), (4000.0, 0.0)), Vehicle((0.0, 300.0, 0.0), (5000.0, 300.0))),
            r"vehicles\[1\]\.goal: \(5000, 300\) is outside the workspace",
        ),
    ],
)
def test_invalid_problems_are_refused_before_ompl_sees_them(vehicles, message):
    sc = replace(load_scenario(OBSTACLES), vehicles=vehicles)
    with pytest.raises(PlanningError, match=message):
        make_problem(sc)
