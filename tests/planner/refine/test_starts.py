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
from planner.refine.starts import (
    NAME,
    PURSUIT_TIME,
    PassShape,
    pass_motion,
    pass_plans,
    pass_starts,
    pursuit,
    shape_grid,
    shape_waypoints,
    waypoint_motion,
)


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


def test_the_vehicle_search_never_makes_the_best_start_worse():
    # three vehicles: the moved plan comes first, valid, no worse than the shapes' best
    sc = load_scenario("examples/scenarios/team_beacon.toml")
    shapes = pass_plans(sc, 2, rounds=0)[0]
    moved = pass_plans(sc, 2, rounds=0, vehicle_rounds=2)[0]
    costs = [plan_cost(t, sc) for t in moved]
    assert costs == sorted(costs) and costs[0] <= plan_cost(shapes[0], sc)
    assert plan_cost(moved[1], sc) == plan_cost(shapes[0], sc)  # then the shapes, best first
    for t in moved:
        assert t.planner == NAME and plan_problems(t, sc) == []


def test_a_vehicle_round_moves_one_coordinate_of_one_vehicle_by_one_step():
    from planner.refine.starts import _vehicle_round

    q = np.array([[0.3, -100.0, 0.8, -25.0], [0.06, 500.0, 0.9, 25.0]])
    step = np.array([0.05, 100.0, 0.05, 100.0])
    trials = _vehicle_round(q, step)
    moved = trials != q
    assert (moved.sum(axis=(1, 2)) == 1).all()
    np.testing.assert_allclose(np.abs(trials - q).sum(axis=(1, 2)), step[np.nonzero(moved)[2]])
    # 2 × 4N = 16 neighbours, less the two that break 0.05 ≤ apex and pass ≤ 0.97
    # (vehicle 2's apex 0.06 - 0.05, its pass 0.9 + 0.05 is kept)
    assert len(trials) == 15
    assert (trials[..., 0] >= 0.05).all() and (trials[..., 0] + 0.1 <= trials[..., 2]).all()
    assert (trials[..., 2] <= 0.97).all()


def test_a_shapes_waypoints_are_the_geometry_of_the_module_docstring():
    # team_chain: lanes y = 0, 300, 600, 900 about the centre line y = 450 (axis +x, leg
    # 4000 m): l = -450, -150, 150, 450, σ = -1, -1, 1, 1, ρ = -1.5, -0.5, 0.5, 1.5.
    # Apex lateral l + σ spread (1 + skew [ρ > 0]), pass lateral mean l ± gap ρ.
    sc = load_scenario("examples/scenarios/team_chain.toml")
    shape = PassShape(spread=400.0, apex=0.3, pass_at=0.8, gap=50.0, swap=False, skew=0.5)
    crossed = dataclasses.replace(shape, swap=True)
    q = shape_waypoints(sc, (shape, crossed))
    np.testing.assert_allclose(q[0, :, 0], 0.3)
    np.testing.assert_allclose(q[0, :, 1], [-850.0, -550.0, 750.0, 1050.0])
    np.testing.assert_allclose(q[0, :, 2], 0.8)
    np.testing.assert_allclose(q[0, :, 3], [-75.0, -25.0, 25.0, 75.0])
    np.testing.assert_allclose(q[1, :, 3], [75.0, 25.0, -25.0, -75.0])
    # flown, each vehicle crosses the apex's and the pass's along-track x (1200 m,
    # 3200 m) within 5 m of their lateral offsets from y = 450 m
    p = waypoint_motion(sc, q[:1]).positions[0]  # (K+1, N, 2)
    for x, lateral in ((1200.0, q[0, :, 1]), (3200.0, q[0, :, 3])):
        k = np.argmax(p[:, :, 0] >= x, axis=0)  # first sample past x, per vehicle
        np.testing.assert_allclose(p[k, range(4), 1], 450.0 + lateral, atol=5.0)


def test_shapes_start_at_the_scenarios_poses_and_keep_the_turn_rate_limit():
    sc = load_scenario("examples/scenarios/team_beacon.toml")
    shapes = shape_grid(sc)[:6]
    m = pass_motion(sc, shapes)
    starts = np.array([v.start for v in sc.vehicles])
    np.testing.assert_array_equal(m.positions[:, 0], np.broadcast_to(starts[:, :2], (6, 3, 2)))
    assert np.abs(m.turn_rate).max() <= sc.max_turn_rate


def test_no_start_where_every_shape_breaks_the_scenario():
    # a horizon shorter than the flight to the goal disks' edges (3950 m, 131.7 s)
    sc = load_scenario("thesis")
    blocked = dataclasses.replace(sc, horizon=131.0)
    assert pass_starts(blocked, 1, rounds=0) == []


def test_legs_through_an_obstacle_go_round_it():
    # obstacles.toml: a block in each lane.  Every leg of every grid shape's route
    # (start, the inserted corners, apex, pass, goal) keeps half the detour margin
    # from every obstacle, and most shapes are then valid plans.
    import shapely

    from planner.refine.starts import DETOUR_MARGIN, _detours

    sc = load_scenario("examples/scenarios/obstacles.toml")
    shapes = shape_grid(sc)
    starts = np.array([v.start[:2] for v in sc.vehicles], dtype=float)
    goals = np.asarray(sc.goals, dtype=float)
    centre = starts.mean(axis=0)
    e = (goals - starts).mean(axis=0)
    e /= np.linalg.norm(e)
    # vehicle 1's first leg crosses the first block, vehicle 2's second leg the second
    apex = np.broadcast_to([[2000.0, -100.0], [1200.0, 700.0]], (len(shapes), 2, 2))
    meet = np.broadcast_to([[3300.0, 175.0], [3300.0, 125.0]], (len(shapes), 2, 2))
    targets = np.stack([apex, meet, np.broadcast_to(goals, apex.shape)], axis=2)
    routes, along = _detours(sc, starts, targets, centre, e)
    waypoints = (~np.isclose(routes[0], goals[:, None]).all(-1)).sum(-1)
    assert (waypoints > 2).all()  # apex and pass, and a corner at least for each
    keep = [shapely.Polygon(p).buffer(DETOUR_MARGIN / 2 - 1e-6) for p in sc.obstacles]
    for i in range(2):
        legs = shapely.LineString(np.vstack([starts[i], routes[0, i]]))
        assert not any(legs.intersects(k) for k in keep)
    assert np.isinf(along[..., -1]).all()  # the goal: never switched past
    m = pass_motion(sc, shapes)
    valid = [j for j in range(len(shapes)) if not plan_problems(m.trajectory(j, sc.dt, NAME), sc)]
    assert len(valid) > len(shapes) // 2


def test_pursuit_equals_a_scalar_loop_of_the_steering_law():
    # The batched steering (complex positions, switches by along-track coordinate)
    # against one vehicle at a time in plain floats: ω = clip(wrap(ψ − θ)/τ, ±ω_max), the
    # Euler step, the next waypoint once the along-track coordinate reaches the current one.
    import math

    sc = dataclasses.replace(load_scenario("examples/scenarios/team_beacon.toml"), horizon=40.0)
    starts = np.array([v.start for v in sc.vehicles], dtype=float)
    rng = np.random.default_rng(5)
    centre, e = np.array([10.0, -20.0]), np.array([0.8, 0.6])
    targets = rng.uniform(-300.0, 900.0, size=(2, 3, 3, 2))  # (b, N, W, 2)
    along = np.sort(rng.uniform(0.0, 700.0, size=(2, 3, 3)), axis=-1)
    along[..., -1] = np.inf
    w = pursuit(starts, targets, along, centre, e, sc)
    v, dt, limit = sc.speed, sc.dt, sc.max_turn_rate
    ref = np.empty_like(w)
    for j in range(2):
        for i in range(3):
            x, y, th, leg = *starts[i], 0
            for k in range(sc.horizon_steps):
                if (x - centre[0]) * e[0] + (y - centre[1]) * e[1] >= along[j, i, leg]:
                    leg = min(leg + 1, 2)
                tx, ty = targets[j, i, leg]
                err = math.atan2(ty - y, tx - x) - th
                err = math.atan2(math.sin(err), math.cos(err))
                ref[j, k, i] = min(max(err / PURSUIT_TIME, -limit), limit)
                x, y = x + v * dt * math.cos(th), y + v * dt * math.sin(th)
                th += ref[j, k, i] * dt
    assert np.abs(ref).max() == pytest.approx(limit)  # the limit binds somewhere
    np.testing.assert_allclose(w, ref, rtol=0, atol=1e-9)
