"""Reference and behaviour tests of the refiner (:mod:`planner.refine`) and its users.

* the descent's batched central-difference gradient against an independent
  scalar finite difference with another step, and the objective's exact cost
  (compiled batch rollout) against :func:`plan_cost` (numpy rollout);
* never worse, never invalid (hypothesis, random valid plans on the thesis
  preset and the obstacle scenario), keeping arrival-and-hold semantics;
* refinement improves a plan that is not optimal; bad input, one clear error each;
* the plan-then-refine pipeline, ``plan.py``'s ``--refine`` and the ``trajopt`` planner.

Work is bounded by iterations (``RefineParams(max_iterations=...)`` with the kicks
off, :func:`refine_many` ``kicks=False``); wall-clock limits are generous backstops,
except where a call is by design spent on its whole budget (the pipeline, the CLI,
``trajopt``), whose budgets are kept to a few seconds.
"""

import dataclasses
import functools
import json
import math
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from estimation import layout
from planner import pipeline, registry
from planner.app import cli
from planner.costs import make_cost
from planner.costs.base import team_rmse
from planner.evaluation.metrics import predicted_final_rmse
from planner.problem.scenario import load_scenario
from planner.problem.trajectory import Trajectory, TrajectoryError
from planner.refine import (
    Descent,
    RefineParams,
    kicked_start,
    plan_cost,
    plan_problems,
    prepare,
    rating,
    refine,
    refine_many,
)
from planner.refine.controls import MIN_KNOT_STEPS, SteeringPerturbation
from planner.refine.objective import Objective

pytestmark = pytest.mark.slow

OBSTACLES = "examples/scenarios/obstacles.toml"
TEAM = "examples/scenarios/team_beacon.toml"
FAMILIES = ("straight", "sine-inphase", "sine-outphase", "sine-diff")
BACKSTOP = 30.0  # [s] time limit that only a hung refinement reaches (work is iteration-bound)
#: Over-run allowed on a time-limited call [s]: the refiner starts an iteration only if its
#: measured duration (~0.1 s here) fits, keeps 5 % back, then builds and checks the result;
#: 1 s also covers a loaded 2-core machine.  A backstop against a runaway, not a benchmark.
OVERRUN = 1.0


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    """Compile (or load) the batch rollout kernel before any test runs."""
    prepare()


# ------------------------------------------------------------------ shared plans


@functools.cache
def thesis() -> tuple:
    """The thesis preset and its sine-diff plan (a valid, not optimal plan)."""
    sc = load_scenario("thesis")
    return sc, registry.get("sine-diff")(sc, seed=1, time_limit=5).trajectory


@functools.cache
def obstacles() -> tuple:
    """The obstacle scenario and an iteration-capped (deterministic) rrt-cost plan of it."""
    sc = load_scenario(OBSTACLES)
    capped = dataclasses.replace(sc, planners={**sc.planners, "rrt-cost": {"max_iterations": 250}})
    result = registry.get("rrt-cost")(capped, seed=1, time_limit=120.0)
    assert result.solved
    return sc, result.trajectory


@functools.cache
def refined_thesis() -> tuple:
    """``(scenario, input, output)``: sine-diff refined by 20-iteration descents, no kicks."""
    sc, traj = thesis()
    out = refine_many([traj], sc, BACKSTOP, RefineParams(max_iterations=20), kicks=False)
    return sc, traj, out.trajectory


def check_arrival_and_hold(traj: Trajectory, sc) -> None:
    """Held still after arrival, in the goal disk at arrival, on time, within the limits."""
    U = layout.split_control(traj.controls)  # (K, N, 2)
    P = traj.joint_positions()  # (K+1, N, 2)
    X = layout.split_state(traj.states)  # (K+1, N, 3)
    for i, a in enumerate(traj.arrival_step):
        assert (U[a:, i] == 0).all(), f"vehicle {i + 1} moves after its arrival"
        assert (X[a:, i] == X[a, i]).all(), f"vehicle {i + 1} drifts after its arrival"
        gap = np.linalg.norm(P[a, i] - sc.goals[i])
        assert gap <= sc.goal_tolerance * (1 + 1e-9), f"vehicle {i + 1} {gap:.1f} m off"
        assert a * traj.dt <= sc.horizon + 0.5 * traj.dt
    assert traj.deadline_met(sc)
    assert np.abs(U[..., 1]).max() <= sc.max_turn_rate * (1 + 1e-9)
    assert U[..., 0].min() >= 0 and U[..., 0].max() <= sc.speed * (1 + 1e-9)


# ------------------------------------------------------------------ gradient and exact cost


def test_descent_gradient_matches_an_independent_scalar_finite_difference():
    sc, traj = thesis()
    descent = Descent(traj, sc, RefineParams(), knot_time=10.0)
    assert descent.space.size >= 10  # bumps of both vehicles
    c = np.random.default_rng(3).normal(0.0, 5.0, descent.space.size)  # offsets [m]
    motion = descent.space.motion(c[None])
    assert descent.objective.feasible(motion)[0]

    def merit(x: np.ndarray) -> float:
        return float(descent.objective.merit(descent.space.motion(x[None]))[0][0])

    h = 0.03  # [m], three times the descent's fd_step (0.01 m)
    fd = np.empty_like(c)
    for i in range(c.size):
        e = np.zeros_like(c)
        e[i] = h
        up, down = merit(c + e), merit(c - e)
        assert np.isfinite(up) and np.isfinite(down)  # both sides on time: central differences
        fd[i] = (up - down) / (2 * h)
    g = descent._gradient(c, merit(c))
    assert np.linalg.norm(fd) > 0
    # Both are central differences of one smooth merit, so they differ by the truncation
    # error h² f'''/6 at the two steps: measured ~3e-7 relative here.  1e-3 keeps a wide margin
    # (and far tighter than any real error: a wrong step, sign, index or scale is O(1)).
    rel = np.linalg.norm(g - fd) / np.linalg.norm(fd)
    cosine = g @ fd / (np.linalg.norm(g) * np.linalg.norm(fd))
    assert rel < 1e-3 and cosine > 0.9999, (rel, cosine)


@pytest.mark.parametrize("case", ["thesis", "obstacles"])
def test_a_gradient_rolled_out_from_each_bumps_first_step_equals_the_whole_one(case):
    # The perturbed plans rolled out only from the first step their bump changes (from
    # the iterate's covariance and, on obstacles, its clearance penalty so far) against
    # every plan rolled out whole: the same merits up to the rounding of the crossing time.
    sc, traj = thesis() if case == "thesis" else obstacles()
    shaping = RefineParams().shaping.at_stage(0)
    on = Descent(traj, sc, RefineParams(), knot_time=10.0, shaping=shaping)
    off = Descent(traj, sc, RefineParams(continued=False), knot_time=10.0, shaping=shaping)
    c = np.random.default_rng(3).normal(0.0, 5.0, on.space.size)
    f = float(on.objective.merit(on.space.motion(c[None]))[0][0])
    starts, rest = on._shared(c)
    assert rest is not None and starts.max() > on.space.horizon_steps // 2  # not vacuous
    assert (case == "obstacles") == (on.objective.shaper is not None)
    g_on, g_off = on._gradient(c, f), off._gradient(c, f)
    assert np.linalg.norm(g_off) > 0
    np.testing.assert_allclose(g_on, g_off, rtol=0, atol=1e-9 * np.abs(g_off).max())


def test_first_steps_are_where_each_bump_first_changes_the_controls():
    sc, traj = thesis()
    space = Descent(traj, sc, RefineParams(), knot_time=10.0).space
    base = space.controls(np.zeros((1, space.size)))[0]
    for i in range(0, space.size, 3):
        c = np.zeros((1, space.size))
        c[0, i] = 1e-3
        changed = np.flatnonzero((space.controls(c)[0] != base).any(axis=-1))
        assert changed[0] == space.first_steps[i]


def test_a_late_side_gives_the_one_sided_difference_from_the_merit_at_the_point():
    # A stand-in space and objective (no rollouts): M(x) = Σ x², late (inf) where x₀ < −h/2.
    # At x = (0, 1): coefficient 0's backward side is late, so its difference is the
    # forward one from M(x) itself, (M(x + h e₀) − M(x)) / h = h; coefficient 1 central, 2.
    sc, traj = thesis()
    descent = Descent(traj, sc, RefineParams(continued=False), knot_time=10.0)
    h = descent.params.fd_step

    class Space:
        horizon_steps = sc.horizon_steps

        def motion(self, c):
            return c

    class Merit:
        def merit(self, x):
            m = np.where(x[:, 0] < -h / 2, np.inf, (x**2).sum(axis=1))
            return m, m

    descent.space, descent.objective = Space(), Merit()
    x = np.array([0.0, 1.0])
    g = descent._gradient(x, float(x @ x))
    np.testing.assert_allclose(g, [h, 2.0], rtol=1e-9)


def numpy_cost(traj: Trajectory, sc, reduce: str = "mean") -> float:
    """Reference cost [m]: ``reduce`` of the numpy rollout's RMSE at each arrival (metrics.json)."""
    return float(team_rmse(np.square(predicted_final_rmse(traj, sc)), reduce))


@pytest.mark.parametrize("reduce", ["mean", "max"])
@pytest.mark.parametrize("case", ["thesis", "obstacles"])
def test_exact_cost_equals_the_numpy_rollout_of_the_built_trajectory(case, reduce):
    sc, traj = thesis() if case == "thesis" else obstacles()
    space = SteeringPerturbation(traj, sc, 20.0)
    objective = Objective(sc, reduce)
    rng = np.random.default_rng(5)
    C = np.vstack([np.zeros(space.size), rng.normal(0.0, 3.0, (3, space.size))])
    motion = space.motion(C)
    _, exact = objective.merit(motion)
    for j in range(len(C)):
        built = motion.trajectory(j, sc.dt, "x")
        # two implementations of one filter: compiled batch vs numpy rollout
        want = numpy_cost(built, sc, reduce)
        assert exact[j] == pytest.approx(want, rel=1e-9, abs=0)
        assert plan_cost(built, sc, reduce) == pytest.approx(want, rel=1e-9, abs=0)
    assert len(set(np.round(exact, 9))) == len(C)  # different plans, different costs


# ------------------------------------------------------------------ never worse, never invalid


def random_valid_plan(which: str, kind: str, seed: int, size: float, knot: float):
    """A random feasible perturbation of a planner's plan, or ``None``.

    ``kind`` "kick": :func:`kicked_start` bumps of ``size`` [m] at the coarsest knots;
    "bumps": normal coefficients of ``size`` [m] at knot spacing ``knot`` [s], halved
    until feasible (:meth:`Objective.feasible`), three tries.
    """
    sc, base = thesis() if which == "thesis" else obstacles()
    rng = np.random.default_rng(seed)
    if kind == "kick":
        space = SteeringPerturbation(base, sc, RefineParams().knot_times[0])
        c = kicked_start(base, sc, RefineParams(kick=size), rng)
        candidates = [] if c is None else [c]
    else:
        space = SteeringPerturbation(base, sc, knot)
        candidates = [rng.normal(0.0, size * 0.5**t, space.size) for t in range(3)]
    objective = Objective(sc)
    for c in candidates:
        motion = space.motion(c[None])
        if objective.feasible(motion)[0]:
            return sc, motion.trajectory(0, sc.dt, "perturbed")
    return sc, None


@pytest.mark.parametrize("which", ["thesis", "obstacles"])
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(["kick", "bumps"]),
    seed=st.integers(0, 2**32 - 1),
    size=st.floats(1.0, 40.0),
    knot=st.sampled_from([20.0, 10.0, 5.0]),
)
def test_refinement_is_never_worse_and_never_invalid(which, kind, seed, size, knot):
    sc, plan = random_valid_plan(which, kind, seed, size, knot)
    assume(plan is not None and plan_problems(plan, sc) == [])
    event(kind)
    before = plan_cost(plan, sc)
    out = refine_many([plan], sc, BACKSTOP, RefineParams(max_iterations=3), kicks=False)
    traj = out.trajectory
    assert plan_cost(traj, sc) <= before + 1e-12
    assert numpy_cost(traj, sc) <= numpy_cost(plan, sc) * (1 + 2e-9)  # by the numpy reference
    assert plan_problems(traj, sc) == []
    assert out.cost == pytest.approx(plan_cost(traj, sc), rel=1e-9)
    check_arrival_and_hold(traj, sc)


def test_refine_with_kicks_on_a_short_budget_is_never_worse_and_valid():
    # refine() itself, kicks on; max_iterations bounds the work, the budget is a backstop.
    sc, traj = obstacles()
    out = refine(traj, sc, 2.0, RefineParams(max_iterations=3))
    assert plan_cost(out, sc) <= plan_cost(traj, sc) + 1e-12
    assert plan_problems(out, sc) == []
    check_arrival_and_hold(out, sc)


def test_max_iterations_bounds_refine_independently_of_the_clock():
    # Before: the kicks ran until the time limit whatever max_iterations said.
    sc, traj = thesis()
    params = RefineParams(max_iterations=4)
    short = refine_many([traj], sc, 20.0, params)
    longer = refine_many([traj], sc, 40.0, params)
    assert short.iterations == longer.iterations <= 4
    np.testing.assert_array_equal(short.trajectory.states, longer.trajectory.states)


# ------------------------------------------------------------------ semantics and improvement


def test_refine_takes_a_registered_cost_by_name():
    sc, traj = thesis()
    params = RefineParams(max_iterations=3)
    default = refine_many([traj], sc, BACKSTOP, params, kicks=False)
    named = refine_many([traj], sc, BACKSTOP, params, kicks=False, cost="rollout")
    np.testing.assert_array_equal(named.trajectory.states, default.trajectory.states)
    gramian = make_cost("gramian", sc)
    out = refine_many([traj], sc, BACKSTOP, params, kicks=False, cost="gramian")
    assert out.initial_cost == gramian.evaluate(traj)
    assert out.cost == gramian.evaluate(out.trajectory) < out.initial_cost
    assert plan_problems(out.trajectory, sc) == []
    assert rating(gramian, sc) is gramian and rating("sampled", sc, "max").reduce == "max"
    with pytest.raises(ValueError, match=r"expected cost mode in \(.*\), got 'bogus'"):
        refine(traj, sc, 1.0, params, cost="bogus")


def test_trajopt_refines_the_cost_of_its_table():
    sc, _ = thesis()
    table = {"rrt_seeds": 0, "cost": {"mode": "gramian", "measure": "inv_cond"}}
    scenario = dataclasses.replace(sc, planners={"trajopt": table})
    result = registry.get("trajopt")(scenario, seed=1, time_limit=2.0)
    assert result.solved and result.info["cost_mode"] == "gramian"
    cost = make_cost("gramian", sc, {"measure": "inv_cond"})
    assert result.info["gramian_cost"] == pytest.approx(cost.evaluate(result.trajectory), rel=1e-9)
    assert result.info["gramian_cost"] <= result.info["best_start_cost"]


def test_refined_plan_keeps_arrival_and_hold():
    sc, _, out = refined_thesis()
    assert plan_problems(out, sc) == []
    check_arrival_and_hold(out, sc)


def test_refinement_improves_a_plan_that_is_not_optimal():
    sc, traj, out = refined_thesis()
    assert out.planner == "sine-diff+refine"
    assert plan_cost(out, sc) < plan_cost(traj, sc)


# ------------------------------------------------------------------ bad input


def test_invalid_plans_are_refused_with_the_reason():
    sc, traj = thesis()
    early = dataclasses.replace(sc, horizon=120.0)  # the plan arrives at 140 s
    with pytest.raises(TrajectoryError, match="refine needs a valid plan.*after the horizon"):
        refine(traj, early, 5.0)
    cut = Trajectory(traj.dt, traj.states[:701], traj.controls[:700], (700, 700), "cut")
    with pytest.raises(TrajectoryError, match="refine needs a valid plan.*goal_tolerance"):
        refine(cut, sc, 5.0)


def test_no_plan_is_refused_in_one_line_naming_it():
    # planner.solution_trajectory gives None without a solution (the README's
    # library example, a search that ran out of time): it was an AttributeError
    sc, traj = thesis()
    with pytest.raises(TypeError, match=r"got None \(no plan: planner.solution_trajectory"):
        refine(None, sc, 5.0)
    with pytest.raises(TypeError, match="expected Trajectory plans to refine, got ndarray$"):
        refine_many([traj, traj.states], sc, 5.0)


class _Prepared(Exception):
    pass


def test_the_scenarios_filter_is_compiled_before_the_clock(monkeypatch):
    import planner.refine as refine_module

    def stop(filter_name):
        raise _Prepared(filter_name)

    sc, traj = thesis()
    sc = dataclasses.replace(sc, filter_kind="inekf")
    monkeypatch.setattr(refine_module, "prepare", stop)
    monkeypatch.setattr(refine_module.time, "perf_counter", lambda: pytest.fail("clock first"))
    with pytest.raises(_Prepared, match="^inekf$"):
        refine(traj, sc, 5.0)
    monkeypatch.setattr(pipeline, "prepare", stop)
    with pytest.raises(_Prepared, match="^inekf$"):
        pipeline.plan("rrt-cost", sc, seed=1, time_limit=1.0)


@pytest.mark.parametrize("limit", [0.0, -1.0, math.nan, math.inf])
def test_bad_time_limit_raises(limit):
    sc, traj = thesis()
    with pytest.raises(ValueError, match="expected time_limit as a positive number"):
        refine(traj, sc, limit)


BAD_PARAMS = {
    "negative fd_step": ({"fd_step": -0.01}, "fd_step"),
    "zero first_step": ({"first_step": 0.0}, "first_step"),
    "empty knot_times": ({"knot_times": ()}, "knot_times"),
    "negative knot time": ({"knot_times": (10.0, -5.0)}, "knot_times"),
    "non-integer memory": ({"memory": 2.5}, "memory"),
    "negative max_iterations": ({"max_iterations": -1}, "max_iterations"),
    "NaN kick": ({"kick": math.nan}, "kick"),
}


@pytest.mark.parametrize("case", list(BAD_PARAMS))
def test_bad_refine_params_raise(case):
    kwargs, name = BAD_PARAMS[case]
    with pytest.raises(ValueError, match=f"expected {name}"):
        RefineParams(**kwargs)


def test_knots_finer_than_a_few_steps_are_refused_before_any_work():
    sc, traj = thesis()
    fine = MIN_KNOT_STEPS * sc.dt * 0.99
    with pytest.raises(ValueError, match=f"expected knot_times of at least {MIN_KNOT_STEPS} steps"):
        refine(traj, sc, BACKSTOP, RefineParams(knot_times=(10.0, fine)))
    with pytest.raises(ValueError, match="at least"):
        SteeringPerturbation(traj, sc, 0.01)
    SteeringPerturbation(traj, sc, MIN_KNOT_STEPS * sc.dt)  # the finest allowed


def test_a_gradient_stops_at_its_deadline_and_is_finished_by_the_next_step():
    # 5-step knots: about 2 N K / 5 = 1100 differences, many chunks.  A deadline already
    # past lets no chunk run; the owed gradient is built whole by the next step.
    sc, traj = thesis()
    params = RefineParams(knot_times=(MIN_KNOT_STEPS * sc.dt,), max_iterations=2)
    late = Descent(traj, sc, params, params.knot_times[0], deadline=time.perf_counter())
    assert late.g is None and not late.done
    assert late.result.rollouts == 1  # the plan only
    assert late.result.iterations == 0
    late.deadline = math.inf
    late.step()
    assert late.result.iterations >= 1 and late.g is not None
    whole = Descent(traj, sc, params, params.knot_times[0])
    # the plan, the iterate's covariance history, the differences
    assert whole.result.rollouts == 2 + 2 * whole.space.size
    np.testing.assert_array_equal(
        Descent(traj, sc, params, params.knot_times[0], deadline=math.inf).g, whole.g
    )


@pytest.mark.parametrize("direction", ["3 on a 2-vehicle scenario", "2 on a 3-vehicle scenario"])
def test_wrong_number_of_vehicles_raises_a_clear_error(direction):
    sc, traj = thesis()
    team = load_scenario(TEAM)
    team_plan = registry.get("straight")(team, seed=1, time_limit=5).trajectory
    plan, scenario = (team_plan, sc) if direction.startswith("3") else (traj, team)
    want = f"expected a trajectory of the scenario's {scenario.n_vehicles} vehicles"
    with pytest.raises(ValueError, match=want):
        refine(plan, scenario, 5.0)


# ------------------------------------------------------------------ pipeline, CLI, trajopt


def test_pipeline_refines_within_its_time_limit():
    # Work bounded by iterations (the search by max_iterations, the refinement by
    # RefineParams): a busy machine cannot make the 20% search share miss its plan.
    sc, _ = thesis()
    capped = dataclasses.replace(sc, planners={**sc.planners, "rrt-cost": {"max_iterations": 40}})
    T = 20.0
    result = pipeline.plan(
        "rrt-cost", capped, seed=1, time_limit=T, refine=True,
        params=RefineParams(max_iterations=8),
    )  # fmt: skip
    assert result.solved and result.trajectory.planner == "rrt-cost+refine"
    info = result.info
    assert info["predicted_cost"] <= info["refine"]["initial_cost"]
    assert info["predicted_cost"] == pytest.approx(plan_cost(result.trajectory, sc), rel=1e-9)
    assert plan_problems(result.trajectory, sc) == []
    assert result.planning_time_s <= T + OVERRUN


def test_pipeline_without_refine_is_the_planners_plain_result():
    sc, _ = thesis()
    capped = dataclasses.replace(sc, planners={**sc.planners, "rrt-cost": {"max_iterations": 60}})
    plain = pipeline.plan("rrt-cost", capped, seed=1, time_limit=120.0, refine=False)
    direct = registry.get("rrt-cost")(capped, seed=1, time_limit=120.0)
    assert plain.solved and plain.trajectory.planner == "rrt-cost"
    assert "refine" not in plain.info
    np.testing.assert_array_equal(plain.trajectory.states, direct.trajectory.states)


def _capped(scenario, iterations):
    """``scenario`` with rrt-cost capped at ``iterations`` (1: never a plan on these presets)."""
    tables = {**scenario.planners, "rrt-cost": {"max_iterations": iterations}}
    return dataclasses.replace(scenario, planners=tables)


def test_pipeline_refines_the_valid_families_when_the_search_finds_nothing():
    sc, _ = thesis()
    result = pipeline.plan(
        "rrt-cost", _capped(sc, 1), seed=1, time_limit=BACKSTOP,
        params=RefineParams(max_iterations=3),
    )  # fmt: skip
    assert pipeline.refined(result) and result.trajectory.planner == "rrt-cost+refine"
    ref = result.info["refine"]
    assert ref["search_solved"] is False and ref["start_planner"] in ("straight", "spread-pass")
    assert ref["iterations"] >= 1 and ref["cost"] <= ref["initial_cost"]
    assert plan_problems(result.trajectory, sc) == []


def test_pipeline_says_why_it_skipped_refining(fake_clock, monkeypatch):
    # no plan at all: the search fails, straight lines hit an obstacle and every
    # spread-pass shape is longer than a horizon only straight lines would make
    sc, _ = obstacles()
    blocked = dataclasses.replace(_capped(sc, 1), horizon=133.4)
    none = pipeline.plan("rrt-cost", blocked, seed=1, time_limit=BACKSTOP)
    assert not none.solved and not pipeline.refined(none)
    assert none.info["refine"]["skipped"].startswith("no valid plan to refine")
    # no time left: a search that takes the whole budget (on the fake clock, which
    # moves only by the searches' 2 s each), with a plan and without
    th, plan = thesis()

    def slow(found):
        def search(scenario, **kw):
            fake_clock.advance(2.0)
            return registry.PlanResult(plan if found else None, found, 2.0)

        return registry.Entry("slow", "test double", search)

    monkeypatch.setitem(registry._REGISTRY, "slow", slow(True))
    late = pipeline.plan("slow", th, seed=1, time_limit=0.5)
    assert late.solved and not pipeline.refined(late)
    assert late.trajectory is plan
    assert late.info["refine"]["skipped"].startswith("no time left after the search")
    # no time and no searched plan: the valid start comes back, under its own name
    monkeypatch.setitem(registry._REGISTRY, "slow", slow(False))
    start = pipeline.plan("slow", th, seed=1, time_limit=0.5)
    assert start.solved and not pipeline.refined(start)
    assert start.trajectory.planner == "straight" and "skipped" in start.info["refine"]


def test_a_tree_search_goes_on_until_its_first_plan_with_until_first():
    sc, _ = thesis()
    plan = registry.get("rrt-cost")
    assert not plan(sc, seed=1, time_limit=1e-5).solved  # ~15 iterations are needed
    on = plan(sc, seed=1, time_limit=1e-5, until_first=BACKSTOP)
    assert on.solved and on.info["time_to_first_solution_s"] <= on.planning_time_s
    assert on.planning_time_s < BACKSTOP / 2  # it stopped at its first plan, not the cap


def _cli(tmp_path, name, *extra, limit="2"):
    out = tmp_path / name
    code = cli.main(
        ["--runs", "20", "--time-limit", limit, "--no-plots", "--quiet", "--out", str(out), *extra]
    )
    assert code == 0
    return json.loads((out / "metrics.json").read_text())


def test_cli_default_refines_the_default_planner_within_its_time_limit(tmp_path):
    # The default pipeline on the thesis defaults; rrt-cost capped at 40 iterations (it
    # solves in 15 or so) so that its plan is found well inside the 1 s search share on a
    # busy machine, and the refinement gets the rest of the 5 s.
    scenario = tmp_path / "capped.toml"
    scenario.write_text("[planners.rrt-cost]\nmax_iterations = 40\n")
    m = _cli(tmp_path, "default", "--scenario", str(scenario), limit="5")
    assert m["planner"] == "rrt-cost+refine"
    assert "refine" in m["plan_info"]
    assert m["planning_time_s"] <= 5.0 + OVERRUN


def test_cli_refines_a_named_planner_only_with_refine(tmp_path):
    plain = _cli(tmp_path, "plain", "--planner", "sine-diff")
    assert plain["planner"] == "sine-diff" and "refine" not in plain["plan_info"]
    refined = _cli(tmp_path, "refined", "--planner", "sine-diff", "--refine")
    assert refined["planner"] == "sine-diff+refine" and "refine" in refined["plan_info"]
    assert refined["planning_time_s"] <= 2.0 + OVERRUN


def test_cli_labels_an_unrefined_plan_by_its_planner(tmp_path, fake_clock, monkeypatch):
    # a search that takes the whole budget on the fake clock (sine-diff's plan, 2 s)
    _, plan = thesis()

    def search(scenario, **kw):
        fake_clock.advance(2.0)
        return registry.PlanResult(plan, True, 2.0)

    monkeypatch.setitem(registry._REGISTRY, "slow", registry.Entry("slow", "test double", search))
    m = _cli(tmp_path, "late", "--planner", "slow", "--refine", limit="0.5")
    assert m["planner"] == "sine-diff"
    assert m["plan_info"]["refine"]["skipped"].startswith("no time left")


def test_trajopt_beats_every_family():
    sc, _ = thesis()
    tables = {**sc.planners, "trajopt": {"rrt_seeds": 1, "rrt_time": 0.5}}
    scenario = dataclasses.replace(sc, planners=tables)
    T = 4.0
    result = registry.get("trajopt")(scenario, seed=1, time_limit=T)
    assert result.solved and result.trajectory.planner == "trajopt"
    assert plan_problems(result.trajectory, sc) == []
    best = min(
        plan_cost(registry.get(f)(sc, seed=1, time_limit=5).trajectory, sc) for f in FAMILIES
    )
    assert plan_cost(result.trajectory, sc) <= best + 1e-12
    assert result.planning_time_s <= T + OVERRUN
