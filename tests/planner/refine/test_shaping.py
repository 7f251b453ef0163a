"""The refiner's search-only terms (:mod:`planner.refine.shaping`).

* the signed distance against the analytic distance to a rectangle (outside, inside);
* the penalty is zero beyond its margin, continuous with its slope at the margin,
  finite inside an obstacle;
* the smoothed range's middle node is the true suite, the others scale every finite
  range and nothing else;
* shaping changes the merit only: the exact cost of every plan is the same with it;
* the default shaping is inactive on the thesis preset and without obstacles (their
  numbers cannot move) and active on the obstacle scenario;
* a refinement with shaping, bounded by iterations, is never worse and valid;
* a plan that only touches obstacles is refused unless repaired; a repair pushes a
  spread-pass shape through a block's edge out to a valid plan, and a broken plan
  (straight lines through both blocks, too deep for 6 iterations) is never the result;
* bad parameters, one clear error each.
"""

import dataclasses
import time

import numpy as np
import pytest

from planner import registry
from planner.problem.derived import derive
from planner.problem.scenario import load_scenario
from planner.problem.trajectory import TrajectoryError
from planner.refine import Descent, MultiScale, RefineParams, plan_cost, plan_problems, refine_many
from planner.refine.controls import SteeringPerturbation
from planner.refine.objective import Objective
from planner.refine.optimize import DEFAULT_SHAPING, only_obstacles
from planner.refine.shaping import (
    INSIDE_OFFSET,
    INSIDE_WEIGHT,
    RANGE_NODES,
    Shaper,
    Shaping,
    _hinge,
    scaled_suite,
)
from planner.refine.starts import pass_plans

OBSTACLES = "examples/scenarios/obstacles.toml"
LIMITED = "examples/scenarios/limited_range.toml"


def rectangle_distance(x, y, x0, x1, y0, y1):
    """Signed distance to the rectangle [x0, x1] × [y0, y1] (negative inside), by hand."""
    dx = np.maximum(np.maximum(x0 - x, 0.0), x - x1)
    dy = np.maximum(np.maximum(y0 - y, 0.0), y - y1)
    outside = np.hypot(dx, dy)
    inside = -np.minimum(np.minimum(x - x0, x1 - x), np.minimum(y - y0, y1 - y))
    return np.where((dx > 0) | (dy > 0), outside, inside)


def test_signed_distance_matches_the_rectangles_by_hand():
    sc = load_scenario(OBSTACLES)  # two axis-aligned rectangles
    margin = 80.0
    shaper = Shaper(sc, Shaping(clearance=margin))
    rng = np.random.default_rng(3)
    xy = rng.uniform([1100.0, -300.0], [1700.0, 220.0], size=(500, 2))  # around obstacle 0
    got = shaper.signed_distance(xy)
    (x0, y0), (x1, y1) = np.min(sc.obstacles[0], axis=0), np.max(sc.obstacles[0], axis=0)
    want = rectangle_distance(xy[:, 0], xy[:, 1], x0, x1, y0, y1)
    near = want < margin
    assert near.sum() > 100 and (want < 0).sum() > 50
    np.testing.assert_allclose(got[near], want[near], atol=1e-9)
    assert (got[~near] >= margin - 1e-9).all()  # reported at the margin or beyond


def test_the_hinge_is_zero_beyond_the_margin_and_c1_at_it():
    m = 50.0
    d = np.array([m, m + 1.0, 1e6])
    assert (_hinge(d, m) == 0).all()
    h = 1e-6
    slope_in = (_hinge(np.array([m]), m) - _hinge(np.array([m - h]), m)) / h
    assert abs(slope_in[0]) < 1e-6  # slope 2(1 − d/m)/m → 0 at the margin
    # finite inside: (1 + 1)² + β (m + δ)/m
    want = 4.0 + INSIDE_WEIGHT * (m + INSIDE_OFFSET) / m
    assert _hinge(np.array([-m]), m)[0] == pytest.approx(want)


def test_the_penalty_counts_samples_inside_the_margin_only():
    sc = load_scenario(OBSTACLES)
    shaper = Shaper(sc, Shaping(clearance=50.0, weight=2.0))
    K = sc.horizon_steps
    far = np.zeros((1, K + 1, 2, 2))
    far[..., 0, :] = [0.0, -900.0]
    far[..., 1, :] = [4000.0, 1200.0]
    assert shaper.penalty(far, np.array([K]))[0] == 0.0
    near = far.copy()
    near[0, :, 0] = [1400.0, -225.0]  # 25 m below obstacle 0 for the whole flight
    samples = len(range(0, K + 1, shaper.stride))
    want = 2.0 * shaper.stride * sc.dt * samples * 0.25  # (1 − 25/50)² per sample
    assert shaper.penalty(near, np.array([K]))[0] == pytest.approx(want, rel=1e-12)


def test_separation_penalty_on_the_gap_beyond_min_separation():
    sc = load_scenario("thesis")
    shaper = Shaper(sc, Shaping(separation=10.0, weight=1.0))
    K = sc.horizon_steps
    p = np.zeros((1, K + 1, 2, 2))
    p[0, :, 1] = [sc.min_separation + 5.0, 0.0]  # 5 m into a 10 m margin throughout
    samples = len(range(0, K + 1, shaper.stride))
    assert shaper.penalty(p, np.array([K]))[0] == pytest.approx(
        shaper.stride * sc.dt * samples * 0.25, rel=1e-12
    )


def test_scaled_suite_scales_every_finite_range_and_nothing_else():
    sc = load_scenario("examples/scenarios/team_beacon.toml")
    suite = derive(sc).sensors
    reach = suite.row_max_range()
    out = scaled_suite(suite, 1.5)
    got = out.row_max_range()
    finite = np.isfinite(reach)
    assert finite.any()
    np.testing.assert_allclose(got[finite], 1.5 * reach[finite], rtol=1e-12)
    assert (got[~finite] == reach[~finite]).all()
    np.testing.assert_array_equal(out.variances(), suite.variances())
    assert [type(c) for c in out.components] == [type(c) for c in suite.components]


def test_the_range_quadrature_is_the_logistic_sextiles_around_the_true_range():
    # σ(ε) = 1/6, 1/2, 5/6 at the nodes: equal-weight thirds of the logistic
    sig = 1 / (1 + np.exp(-np.array(RANGE_NODES)))
    np.testing.assert_allclose(sig, [1 / 6, 1 / 2, 5 / 6], rtol=1e-12)
    sc = load_scenario(LIMITED)
    shaper = Shaper(sc, Shaping(range_width=0.2))
    ranges = sorted(float(c.sensors.max_range) for c in shaper.range_configs)
    R = sc.sensors.max_range
    np.testing.assert_allclose(ranges, [R * (1 - 0.2 * np.log(5)), R * (1 + 0.2 * np.log(5))])


def test_the_default_shaping_shapes_only_a_scenario_with_obstacles():
    assert not Shaper(load_scenario("thesis"), DEFAULT_SHAPING).active  # 1e9 m range, no obstacles
    obstacles = Shaper(load_scenario(OBSTACLES), DEFAULT_SHAPING)
    assert obstacles.obstacles and not obstacles.range_configs
    limited = Shaper(load_scenario(LIMITED), DEFAULT_SHAPING)
    assert not limited.active  # range smoothing is an option (off by default)
    assert len(Shaper(load_scenario(LIMITED), Shaping(range_width=0.5)).range_configs) == 2
    assert DEFAULT_SHAPING.at_stage(len(DEFAULT_SHAPING.anneal)).active is False


@pytest.mark.parametrize("path", [OBSTACLES, LIMITED])
def test_shaping_moves_the_merit_and_never_the_exact_cost(path):
    sc = load_scenario(path)
    plan = registry.get("straight")(load_scenario(LIMITED), seed=1, time_limit=1).trajectory
    space = SteeringPerturbation(plan, sc, 15.0)
    rng = np.random.default_rng(1)
    motion = space.motion(rng.normal(0, 30.0, size=(6, space.size)))
    plain = Objective(sc)
    shaped = Objective(sc, shaping=Shaping(clearance=200.0, weight=5.0, range_width=0.5))
    m0, exact0 = plain.merit(motion)
    m1, exact1 = shaped.merit(motion)
    np.testing.assert_array_equal(exact0, exact1)
    assert not np.allclose(m0[np.isfinite(m0)], m1[np.isfinite(m1)])


def test_a_shaped_refinement_is_never_worse_and_valid():
    sc = load_scenario(LIMITED)
    plan = registry.get("straight")(sc, seed=1, time_limit=1).trajectory
    params = RefineParams(max_iterations=4, shaping=Shaping(range_width=0.5, anneal=(1.0,)))
    out = refine_many([plan], sc, 60.0, params, kicks=False)
    assert plan_problems(out.trajectory, sc) == []
    assert out.cost == pytest.approx(plan_cost(out.trajectory, sc), rel=1e-9)  # the true cost
    assert out.cost < plan_cost(plan, sc)


@pytest.mark.parametrize(
    "kw, word",
    [
        ({"clearance": -1.0}, "clearance"),
        ({"weight": float("nan")}, "weight"),
        ({"range_width": "0.2"}, "range_width"),
        ({"anneal": "1"}, "anneal"),
        ({"anneal": (1.0, -0.5)}, "anneal"),
    ],
)
def test_bad_shaping_raises_naming_the_field(kw, word):
    with pytest.raises(ValueError, match=word):
        Shaping(**kw)


def test_refine_params_take_only_a_shaping():
    with pytest.raises(ValueError, match="shaping"):
        RefineParams(shaping={"clearance": 50.0})
    assert dataclasses.replace(RefineParams(), shaping=Shaping()).shaping == Shaping()


# ------------------------------------------------------------------ repair of broken plans


def broken_straight():
    """The obstacle scenario and straight lines through both of its blocks (only that broken)."""
    sc = load_scenario(OBSTACLES)
    same_legs = dataclasses.replace(sc, obstacles=(), obstacle_heights=())
    return sc, registry.get("straight")(same_legs, seed=1, time_limit=1).trajectory


def test_only_obstacles_tells_a_plan_that_only_touches_obstacles():
    sc, straight = broken_straight()
    assert only_obstacles(straight, sc)
    assert not only_obstacles(straight, dataclasses.replace(sc, obstacles=(), obstacle_heights=()))
    tight = dataclasses.replace(sc, min_separation=400.0)  # 300 m apart: separation broken too
    assert not only_obstacles(straight, tight)


def test_a_broken_plan_is_refused_unless_repaired_with_a_clearance_penalty():
    sc, straight = broken_straight()
    params = RefineParams()
    with pytest.raises(TrajectoryError, match="obstacle"):
        Descent(straight, sc, params, 15.0)
    with pytest.raises(TrajectoryError, match="obstacle"):
        Descent(straight, sc, params, 15.0, shaping=Shaping(), repair=True)  # nothing pushes
    d = Descent(straight, sc, params, 15.0, shaping=Shaping(clearance=50.0), repair=True)
    assert d.outside and d.cost == np.inf


def test_a_repaired_plan_is_valid_and_a_broken_one_is_never_the_result():
    sc, straight = broken_straight()
    params = RefineParams(max_iterations=6, shaping=Shaping(clearance=50.0, weight=1.0))
    (valid,), (shape,) = pass_plans(sc, 1, broken=1, shaping=params.shaping)
    assert only_obstacles(shape, sc) and shape.planner == "spread-pass-repair"
    # straight lines through the middle of both blocks do not get out in 6 iterations
    out = refine_many([valid], sc, 120.0, params, kicks=False, broken=[straight])
    assert plan_problems(out.trajectory, sc) == []
    assert out.cost <= plan_cost(valid, sc) + 1e-12
    assert out.cost == pytest.approx(plan_cost(out.trajectory, sc), rel=1e-9)
    # a pass shape through a block's edge: pushed out by the clearance term, then valid
    run = MultiScale(shape, sc, dataclasses.replace(params, max_iterations=15), repair=True)
    run.run(time.perf_counter() + 120.0)
    assert np.isfinite(run.cost)
    assert plan_problems(run.result.trajectory, sc) == []
    assert run.cost == pytest.approx(plan_cost(run.result.trajectory, sc), rel=1e-9)
