"""Trajectory construction, checks against a scenario, JSON, and the hold after arrival."""

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from estimation import models
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory, TrajectoryError, integrate

DT = 0.1


def line(start, step, n):
    """n+1 points from ``start`` in equal steps ``step`` [m]."""
    return np.asarray(start, float) + np.arange(n + 1)[:, None] * np.asarray(step, float)


def parallel(n: int = 100) -> Trajectory:
    """Both vehicles east at 30 m/s, 300 m apart: valid in the default scenario."""
    return Trajectory.from_positions(DT, (line([0, 0], [3, 0], n), line([0, 300], [3, 0], n)))


# ---------------------------------------------------------------- from_positions


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_from_positions_reproduces_points_and_euler_kinematics(seed):
    rng = np.random.default_rng(seed)
    # Smooth-ish random paths of different lengths.
    paths = []
    for n, y0 in ((250, 0.0), (180, 300.0)):
        heading = np.cumsum(rng.normal(0.0, 0.05, n))
        step = rng.uniform(2.0, 3.0, n)
        d = np.column_stack([step * np.cos(heading), step * np.sin(heading)])
        paths.append(np.vstack([[0.0, y0], [0.0, y0] + np.cumsum(d, axis=0)]))
    traj = Trajectory.from_positions(DT, tuple(paths), planner="random")

    assert traj.steps == 250 and traj.arrival_step == (250, 180)
    np.testing.assert_allclose(traj.positions(0), paths[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.positions(1)[:181], paths[1], rtol=0, atol=1e-9)
    X, U = traj.states, traj.controls
    np.testing.assert_allclose(models.team_step(X[:-1], U, DT), X[1:], rtol=0, atol=1e-9)
    # Speed is the chord over dt.
    chord = np.linalg.norm(np.diff(paths[0], axis=0), axis=1)
    np.testing.assert_allclose(U[:, 0], chord / DT, rtol=1e-12)
    assert traj.violations(replace(Scenario(), speed=40.0, max_turn_rate=10.0)) == []


@pytest.mark.parametrize("kinds", [("unicycle",) * 3, ("unicycle", "dubins-airplane")])
def test_integrate_is_team_step_bit_for_bit(kinds):
    # The re-integration every plan goes through equals team_step row by row exactly
    # (same model steps, no batching wrappers), for unicycles and a mixed team.
    team = models.Team(tuple(models.model_class(k) for k in kinds))
    rng = np.random.default_rng(3)
    U = rng.uniform(-0.2, 30.0, size=(200, team.control_dim))
    x0 = rng.normal(0.0, 100.0, size=team.state_dim)
    want = [x0]
    for u in U:
        want.append(models.team_step(want[-1], u, DT, team))
    np.testing.assert_array_equal(integrate(x0, U, DT, team), np.array(want))


def test_from_positions_on_a_circle_has_constant_turn_rate():
    # Points on a circle of radius r, δ apart: chord headings turn by δ per step.
    r, delta, n = 200.0, 0.01, 300
    a = -np.pi / 2 + delta * np.arange(n + 1)
    p1 = np.column_stack([r * np.cos(a), r + r * np.sin(a)])
    p2 = line([0, 600], [3, 0], n)
    traj = Trajectory.from_positions(DT, (p1, p2))
    U = traj.controls
    np.testing.assert_allclose(U[:-1, 1], delta / DT, rtol=1e-9)
    assert U[-1, 1] == 0.0  # the last step keeps the last chord's heading
    np.testing.assert_allclose(U[:, 0], 2 * r * np.sin(delta / 2) / DT, rtol=1e-9)
    # First heading is the first chord's direction: east, turned by δ/2.
    assert traj.states[0, 2] == pytest.approx(delta / 2)
    # Headings are unwrapped: three-quarters of a turn without a 2π jump.
    assert traj.states[-1, 2] == pytest.approx(delta / 2 + (n - 1) * delta)


def test_pause_in_a_path_adds_no_spurious_turn():
    # Heading near ±π with a repeated point: the pause keeps the heading, and the
    # only turn is the small real one (not a 2π jump through the pause).
    p1 = np.array([[0.0, 0.0], [-3.0, 0.125], [-3.0, 0.125], [-6.0, 0.0]])
    p2 = line([0, 300], [3, 0], 3)
    traj = Trajectory.from_positions(DT, (p1, p2))
    w = traj.controls[:, 1]
    turn = models.wrap_angle(np.arctan2(-0.125, -3.0) - np.arctan2(0.125, -3.0))
    np.testing.assert_allclose(w * DT, [0.0, turn, 0.0], atol=1e-12)
    assert traj.violations(replace(Scenario(), speed=31.0, max_turn_rate=1.0)) == []
    # A pause at the very start faces the first direction of travel.
    p1 = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 3.0], [0.0, 6.0]])
    traj = Trajectory.from_positions(DT, (p1, p2))
    np.testing.assert_array_equal(traj.controls[:, 1], 0.0)
    np.testing.assert_allclose(traj.states[:, 2], np.pi / 2)
    np.testing.assert_allclose(traj.positions(0), p1, atol=1e-12)


def test_a_single_point_path_is_a_vehicle_at_rest_at_its_start_heading():
    p2 = line([0, 300], [3, 0], 5)
    traj = Trajectory.from_positions(DT, (np.array([[7.0, 8.0]]), p2), headings=(1.25, 0.0))
    assert traj.arrival_step == (0, 5)
    np.testing.assert_array_equal(traj.states[:, :3], np.tile([7.0, 8.0, 1.25], (6, 1)))
    np.testing.assert_array_equal(traj.controls[:, :2], 0.0)


def test_from_positions_rejects_paths_with_no_step():
    with pytest.raises(
        TrajectoryError, match=r"one path two points or more, got paths of \[1, 1\]"
    ):
        Trajectory.from_positions(DT, (np.zeros((1, 2)), np.zeros((1, 2))))
    with pytest.raises(TrajectoryError, match="expected 2 start headings, got 1"):
        Trajectory.from_positions(
            DT, (np.zeros((1, 2)), line([0, 300], [3, 0], 5)), headings=(0.0,)
        )


# ------------------------------------------------------------------- violations


def test_valid_trajectory_has_no_violations():
    traj = parallel()
    assert traj.violations(Scenario()) == []
    traj.validate(Scenario())  # does not raise


def test_out_of_bounds():
    sc = replace(Scenario(), workspace=((-500.0, 200.0), (-1000.0, 1300.0)))
    # x = 3k first exceeds 200 at k = 67, for both vehicles.
    assert parallel().violations(sc) == [
        "vehicle 1 leaves the workspace at step 67",
        "vehicle 2 leaves the workspace at step 67",
    ]


def test_obstacle():
    square = ((100.0, -10.0), (120.0, -10.0), (120.0, 10.0), (100.0, 10.0))
    sc = replace(Scenario(), obstacles=(square,))
    # Vehicle 1 at (3k, 0) is strictly inside for 100 < 3k < 120: first k = 34.
    assert parallel().violations(sc) == ["vehicle 1 enters obstacle 0 at step 34"]


def test_separation():
    # Vehicle 2 converges diagonally; separation is smallest at the last step,
    # √(100² + 100²) ≈ 141.4 m.
    traj = Trajectory.from_positions(DT, (line([0, 0], [3, 0], 100), line([0, 300], [2, -2], 100)))
    assert traj.violations(replace(Scenario(), min_separation=140.0)) == []
    assert traj.violations(replace(Scenario(), min_separation=150.0)) == [
        "vehicles 1 and 2 come 141.4 m apart at step 100, closer than min_separation 150 m"
    ]
    # Diverging from a close start (18 m, then 21.1 m): only step 0 violates.
    diverging = Trajectory.from_positions(
        DT, (line([0, 0], [3, 0], 50), line([0, 18], [0, 2.9], 50))
    )
    assert diverging.violations(Scenario()) == [
        "vehicles 1 and 2 come 18 m apart at step 0, closer than min_separation 20 m"
    ]


def test_turn_rate():
    s = 2.0 * np.arange(101)  # chords ≤ 2.9 m: within 30 m/s
    wavy = np.column_stack([s, 50.0 * np.sin(2 * np.pi * s / 300.0)])
    traj = Trajectory.from_positions(DT, (wavy, line([0, 300], [3, 0], 100)))
    out = traj.violations(Scenario())
    assert len(out) == 1
    w_max = np.abs(traj.controls[:, 1]).max()
    assert w_max > 0.15
    assert re.fullmatch(r"vehicle 1 turn rate [0-9.]+ rad/s exceeds 0\.15 rad/s", out[0])
    assert f"{w_max:.4g}" in out[0]
    # Within a looser limit the same path is fine.
    assert traj.violations(replace(Scenario(), max_turn_rate=w_max * 1.01)) == []


def test_speed_too_high_and_negative():
    fast = Trajectory.from_positions(DT, (line([0, 0], [3, 0], 50), line([0, 300], [4, 0], 50)))
    assert fast.violations(Scenario()) == ["vehicle 2 speed outside [0, 30.0] m/s"]
    # Reversing (negative speed) is outside the limits too.
    U = np.tile([-20.0, 0.0, 20.0, 0.0], (50, 1))
    X = np.empty((51, 6))
    X[0] = [1000.0, 0.0, 0.0, 0.0, 300.0, 0.0]
    for k in range(50):
        X[k + 1] = models.team_step(X[k], U[k], DT)
    back = Trajectory(DT, X, U, (50, 50))
    assert back.violations(Scenario()) == ["vehicle 1 speed outside [0, 30.0] m/s"]


def test_kinematics_mismatch():
    good = parallel()
    X = good.states.copy()
    X[50, 1] += 1e-3
    bad = Trajectory(DT, X, good.controls, good.arrival_step, planner="tampered")
    assert bad.violations(Scenario()) == [
        "states inconsistent with the kinematics (max mismatch 0.001)"
    ]
    with pytest.raises(TrajectoryError, match=r"^tampered: states inconsistent"):
        bad.validate(Scenario())
    # Below the tolerance is round-off, not a violation.
    X[50, 1] = good.states[50, 1] + 1e-8
    assert Trajectory(DT, X, good.controls, good.arrival_step).violations(Scenario()) == []


def test_validate_lists_every_violation():
    sc = replace(Scenario(), workspace=((-500.0, 200.0), (-1000.0, 1300.0)), min_separation=400.0)
    expected = r"^p: vehicle 1 leaves .*; vehicle 2 leaves .*; vehicles 1 and 2 come 300 m apart"
    with pytest.raises(TrajectoryError, match=expected):
        replace(parallel(), planner="p").validate(sc)


@pytest.mark.parametrize(
    ("states", "controls", "arrival", "message"),
    [
        (np.zeros((5, 5)), np.zeros((4, 4)), (4, 4), r"expected states with shape \(K\+1, 3N\)"),
        (np.zeros((1, 6)), np.zeros((0, 4)), (0, 0), r"expected states with shape"),
        (np.zeros((5, 6)), np.zeros((5, 4)), (4, 4), r"expected controls with shape \(4, 4\)"),
        (np.full((5, 6), np.nan), np.zeros((4, 4)), (4, 4), "must be finite"),
        (np.zeros((5, 6)), np.zeros((4, 4)), (4, 5), r"arrival steps in \[0, 4\], got \(4, 5\)"),
        # issue 11, item 12: 1 or 3 arrival entries for two vehicles
        (np.zeros((5, 6)), np.zeros((4, 4)), (4,), r"expected 2 arrival steps, .* got 1: \(4,\)"),
        (np.zeros((5, 6)), np.zeros((4, 4)), (4, 4, 4), r"expected 2 arrival steps, .* got 3: "),
        (np.zeros((5, 9)), np.zeros((4, 6)), (4, 4), r"expected 3 arrival steps, .* got 2: "),
        (np.zeros((5, 6)), np.zeros((4, 4)), 4, r"expected arrival_step as 2 step numbers"),
        (np.zeros((5, 6)), np.zeros((4, 4)), (4, 2.5), r"expected arrival steps as integers"),
    ],
)
def test_constructor_rejects_bad_shapes(states, controls, arrival, message):
    with pytest.raises(TrajectoryError, match=message):
        Trajectory(DT, states, controls, arrival)


@pytest.mark.parametrize("dt", [float("nan"), -0.1, 0.0, float("inf"), "0.1", True])
def test_constructor_rejects_a_bad_dt(dt):
    # issue 11, item 12: NaN and negative dt were accepted (and t, arrival_time were garbage)
    good = parallel()
    with pytest.raises(
        TrajectoryError, match=r"expected dt as a positive finite number \[s\], got"
    ):
        Trajectory(dt, good.states, good.controls, good.arrival_step)


# ------------------------------------------------------------------ JSON


def test_json_round_trip(tmp_path):
    rng = np.random.default_rng(4)
    pts = np.cumsum(rng.uniform(1.0, 3.0, size=(121, 2)), axis=0)
    traj = Trajectory.from_positions(DT, (pts, pts[:90] + [0.0, 300.0]), planner="sine-diff")
    path = tmp_path / "trajectory.json"
    traj.save(path)

    data = json.loads(path.read_text())
    assert set(data) == {"planner", "dt", "t", "states", "controls", "arrival_step"}
    assert len(data["t"]) == 121 and len(data["states"]) == 121 and len(data["controls"]) == 120
    assert data["arrival_step"] == [120, 89]

    back = Trajectory.load(path)
    np.testing.assert_array_equal(back.states, traj.states)
    np.testing.assert_array_equal(back.controls, traj.controls)
    np.testing.assert_array_equal(back.t, traj.t)
    assert (back.dt, back.arrival_step, back.planner) == (DT, (120, 89), "sine-diff")
    assert Trajectory.from_dict(traj.to_dict()).to_dict() == traj.to_dict()


def test_arrays_are_read_only_copies():
    traj = parallel(10)
    X, U = np.array(traj.states), np.array(traj.controls)
    Trajectory(DT, X, U, traj.arrival_step)
    X[0, 0] = U[0, 0] = 1.0  # the caller's arrays stay writeable
    with pytest.raises(ValueError, match="read-only"):
        traj.states[0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        traj.controls[0, 0] = 1.0


# ------------------------------------------------------------------ hold


def test_hold_after_arrival():
    traj = Trajectory.from_positions(
        DT, (line([0, 0], [3, 0], 60), line([0, 300], [2.9, 0.5], 100))
    )
    assert traj.arrival_step == (60, 100) and traj.steps == 100
    np.testing.assert_allclose(traj.arrival_time, (6.0, 10.0))
    X, U = traj.states, traj.controls
    # Vehicle 1 holds: zero speed and turn rate, constant pose from step 60 on.
    np.testing.assert_array_equal(U[60:, :2], 0.0)
    np.testing.assert_array_equal(X[60:, :3], np.broadcast_to(X[60, :3], (41, 3)))
    np.testing.assert_allclose(X[60, :2], [180.0, 0.0], atol=1e-9)
    assert (U[:60, 0] > 0).all() and (U[:, 2] > 0).all()
    moving = traj.moving()
    np.testing.assert_array_equal(moving[:, 0], np.arange(100) < 60)
    assert moving[:, 1].all()
    assert traj.violations(Scenario()) == []
    # Deadline: both must arrive by the horizon (half a step of slack).
    assert traj.deadline_met(replace(Scenario(), horizon=10.0))
    assert not traj.deadline_met(replace(Scenario(), horizon=9.9))


def test_three_vehicles_use_the_same_code():
    paths = (line([0, 0], [3, 0], 40), line([0, 300], [3, 0], 30), line([0, 600], [2, 1], 50))
    traj = Trajectory.from_positions(DT, paths, planner="team")
    assert traj.n_vehicles == 3 and traj.states.shape == (51, 9) and traj.controls.shape == (50, 6)
    assert traj.arrival_step == (40, 30, 50)
    for i, p in enumerate(paths):
        np.testing.assert_allclose(traj.positions(i)[: len(p)], p, atol=1e-9)
    np.testing.assert_array_equal(traj.joint_positions()[:, 2], traj.positions(2))
    assert traj.moving().shape == (50, 3)
    assert traj.violations(Scenario()) == []
    close = replace(Scenario(), min_separation=400.0)
    assert traj.violations(close)[0].startswith("vehicles 1 and 2 come 300 m apart at step 0")
