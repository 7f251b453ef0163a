"""Teams of N vehicles in the OMPL layer and the tree planners; the planners' issue-11 defects.

The team scenarios are the thesis preset with its vehicles replaced (``dataclasses.replace``):
a parallel formation, 300 m apart, flying along x.  Every search is bounded by
iterations; wall-clock limits are only generous backstops, except in the tests of
the time limit itself.
"""

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from planner import registry
from planner.app import cli
from planner.costs.base import COST_REDUCTIONS, team_rmse
from planner.costs.rollout import RolloutCost
from planner.ompl_baselines import BASELINES
from planner.problem.scenario import Vehicle, load_scenario
from planner.registry import PlanningError
from planner.space.setup import check_problem, make_problem
from planner.space.state_space import array_to_state, steering_radius, vehicle_count
from planner.tree import RRT, CostRRT, IterativeRRT
from planner.tree import base as tree_base
from planner.tree.params import CostRRTParams

pytestmark = [pytest.mark.slow, pytest.mark.ompl]

TREE = {"rrt": RRT, "rrt-iterative": IterativeRRT, "rrt-cost": CostRRT}
#: Iteration caps that solve the three-vehicle formation with seed 1 (rrt stops at its
#: first goal node; the anytime planners use every iteration).
CAPS = {"rrt": 3000, "rrt-iterative": 300, "rrt-cost": 150}
#: OMPL's planners draw from OMPL's global stream: caps beyond what solved every trial.
OMPL_CAPS = {"ompl-rrt": 5000, "ompl-rrtconnect": 5000, "ompl-rrtstar": 400}
BACKSTOP = 120.0  # [s] wall-clock limit that only a hung planner reaches


def formation(n: int, gap: float = 300.0, **changes) -> object:
    """The thesis preset with ``n`` vehicles side by side, ``gap`` metres apart, flying along x."""
    sc = load_scenario("thesis")
    vehicles = tuple(Vehicle((0.0, gap * i, 0.0), (4000.0, gap * i)) for i in range(n))
    return replace(sc, vehicles=vehicles, **changes)


def with_params(scenario, **tables):
    return replace(scenario, planners={**scenario.planners, **tables})


def plan(name, scenario, seed=1, time_limit=BACKSTOP, **params):
    """``name``'s plan for ``scenario`` with ``params`` over the iteration cap of :data:`CAPS`."""
    table = {"max_iterations": CAPS.get(name, 0), **params}
    return registry.get(name)(
        with_params(scenario, **{name: table}), seed=seed, time_limit=time_limit
    )


# ---------------------------------------------------------------- the OMPL problem for N


def test_space_goal_and_validity_for_three_vehicles():
    sc = formation(3)
    check_problem(sc)
    problem = make_problem(sc)
    assert vehicle_count(problem.space) == 3
    state = problem.space.allocState()
    goals = sc.goals
    # every vehicle in its disk (any heading): satisfied; one vehicle out: not
    inside = np.column_stack([goals + [10.0, -10.0], [0.3, 2.0, -1.0]]).ravel()
    assert problem.goal.isSatisfied(array_to_state(inside, state))
    for i in range(3):
        out = inside.copy()
        out[3 * i] -= 100.0
        assert not problem.goal.isSatisfied(array_to_state(out, state))
        outside = np.hypot(out[3 * i] - goals[i, 0], out[3 * i + 1] - goals[i, 1]) - 50.0
        assert problem.goal.distanceGoal(state) == pytest.approx(outside, abs=1e-9)
    # sampled goal states hold
    for _ in range(20):
        problem.goal.sampleGoal(state)
        assert problem.goal.isSatisfied(state)
    # separation is checked for every pair, the pair (1, 3) included
    assert problem.checker.isValid(array_to_state(sc.start_state, state))
    for i, j in ((0, 1), (1, 2), (0, 2)):
        close = sc.start_state.copy()
        close[3 * j : 3 * j + 2] = close[3 * i : 3 * i + 2] + [5.0, 5.0]  # 7 m from i only
        assert not problem.checker.isValid(array_to_state(close, state))
    problem.release()


def test_check_problem_names_the_third_vehicle():
    sc = formation(3)
    bad = replace(
        sc, vehicles=(*sc.vehicles[:2], Vehicle((0.0, float("nan"), 0.0), (4000.0, 600.0)))
    )
    with pytest.raises(Exception, match=r"vehicles\[2\]\.start: expected finite numbers"):
        check_problem(bad)
    with pytest.raises(PlanningError, match=r"vehicles\[2\]\.start"):
        make_problem(bad)


@pytest.mark.parametrize("name", list(BASELINES))
def test_ompl_baselines_run_unchanged_for_three_vehicles(name):
    # OMPL's planners know nothing of time: once flown at speed, a joint path may bring
    # two vehicles too close; it is then rejected with the reason (as for two vehicles).
    sc = formation(3)
    result = plan(name, sc, max_iterations=OMPL_CAPS[name])
    traj = result.trajectory
    assert traj is not None
    assert traj.states.shape[1] == 9 and traj.controls.shape[1] == 6
    assert len(traj.arrival_step) == 3
    assert result.solved or result.info["violations"]
    assert not result.solved or traj.violations(sc) == []


# ---------------------------------------------------------------- tree planners for N


@pytest.mark.parametrize("name", list(TREE))
def test_every_sample_of_a_three_vehicle_plan_is_valid_and_synchronised(name):
    sc = formation(3)
    result = plan(name, sc)
    assert result.solved, result.info.get("violations")
    traj = result.trajectory
    assert traj.states.shape == (traj.steps + 1, 9) and len(traj.arrival_step) == 3
    assert traj.violations(sc) == [] and traj.deadline_met(sc)
    # one clock: every vehicle flies s = speed × dt of its curve per step until its own
    # arrival, then holds; a step's chord lies between that of an arc of the turning
    # radius r, 2 r sin(s / 2r), and s itself (a straight step)
    chord = np.linalg.norm(np.diff(traj.joint_positions(), axis=0), axis=-1)  # (K, 3)
    moving = traj.moving()
    step, r = sc.speed * sc.dt, steering_radius(sc)
    assert np.all(chord[moving] <= step + 1e-9)
    assert np.all(chord[moving] >= 2 * r * np.sin(step / (2 * r)) - 1e-9)
    np.testing.assert_array_equal(chord[~moving], 0.0)
    # each vehicle ends inside its goal disk
    final = traj.joint_positions()[list(traj.arrival_step), range(3)]
    assert np.all(np.linalg.norm(final - sc.goals, axis=-1) <= sc.goal_tolerance)
    assert len(result.info["predicted_final_rmse"]) == 3


def test_two_vehicles_through_the_team_path_plan_as_the_preset():
    # The preset and a formation of two built like the N-vehicle ones are one scenario:
    # the same seed and iteration cap give the same trajectory, bit for bit.
    a = plan("rrt-cost", load_scenario("thesis"), max_iterations=60)
    b = plan("rrt-cost", formation(2), max_iterations=60)
    assert a.solved and b.solved
    np.testing.assert_array_equal(a.trajectory.states, b.trajectory.states)


@pytest.mark.parametrize("name", ["rrt-cost", "rrt-iterative"])
def test_candidates_in_batches_grow_the_same_tree_as_one_batch(name, monkeypatch):
    # A small batch makes every iteration's 10 candidates go in 4 batches: the random
    # draws and the choices are those of one batch, so the plan is identical.
    sc = load_scenario("thesis")
    one = plan(name, sc, seed=4, max_iterations=40)
    monkeypatch.setattr(tree_base, "BATCH_FLOATS", 3 * 201 * 36)
    problem = make_problem(sc)
    planner = TREE[name](problem, name, 4, TREE[name].Params(max_iterations=40))
    assert planner.candidate_batch() == 3
    del planner
    problem.release()
    batched = plan(name, sc, seed=4, max_iterations=40)
    assert one.info["nodes"] == batched.info["nodes"] > 30
    np.testing.assert_array_equal(one.info["tree"], batched.info["tree"])


# ---------------------------------------------------------------- cost_reduce


def test_team_rmse_is_the_mean_or_the_max_of_the_vehicles_rmse():
    var = np.array([[4.0, 9.0, 16.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose(team_rmse(var), [3.0, 1.0])
    np.testing.assert_allclose(team_rmse(var, "max"), [4.0, 1.0])
    assert COST_REDUCTIONS == ("mean", "max")
    sc = formation(3)
    for reduce in COST_REDUCTIONS:
        cost = RolloutCost(sc, reduce=reduce)
        np.testing.assert_array_equal(cost.goal_scores(var, None), team_rmse(var, reduce))
    with pytest.raises(ValueError, match=r"expected cost_reduce in \('mean', 'max'\), got 'sum'"):
        RolloutCost(sc, reduce="sum")
    with pytest.raises(ValueError, match=r"expected cost_reduce in \('mean', 'max'\), got 'sum'"):
        team_rmse(var, "sum")


def test_cost_reduce_max_scores_plans_by_the_worst_vehicle():
    sc = formation(3)
    mean = plan("rrt-cost", sc, max_iterations=80)
    worst = plan("rrt-cost", sc, max_iterations=80, cost_reduce="max")
    assert mean.solved and worst.solved
    assert mean.info["predicted_cost"] == pytest.approx(np.mean(mean.info["predicted_final_rmse"]))
    assert worst.info["predicted_cost"] == pytest.approx(np.max(worst.info["predicted_final_rmse"]))
    # the default is the mean: naming it changes nothing
    named = plan("rrt-cost", sc, max_iterations=80, cost_reduce="mean")
    np.testing.assert_array_equal(named.trajectory.states, mean.trajectory.states)


def test_bad_cost_reduce_is_one_planning_error_line():
    sc = with_params(formation(3), **{"rrt-cost": {"cost_reduce": "median"}})
    with pytest.raises(
        PlanningError,
        match=r"^preset:thesis: planners\.rrt-cost\.cost_reduce: expected one of 'mean', 'max', "
        r"got 'median'$",
    ):
        registry.get("rrt-cost")(sc, seed=1, time_limit=1.0)


# ---------------------------------------------------------------- issue 11, item 3


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ('cost_mode = "foo"', r"planners\.rrt-cost\.cost_mode: expected one of .*got 'foo'"),
        ("sample_runs = 0", r"planners\.rrt-cost: expected sample_runs ≥ 2, got 0"),
        ("edge_time = inf", r"planners\.rrt-cost\.edge_time: expected a finite number, got inf"),
        ('cost_reduce = "sum"', r"planners\.rrt-cost\.cost_reduce: expected one of"),
    ],
)
def test_bad_tree_parameters_are_one_line_and_exit_2(tmp_path, capsys, line, match):
    # Before: sample_runs = 0 was accepted outside "sampled" mode and planned on.
    path = tmp_path / "bad.toml"
    path.write_text(f"[planners.rrt-cost]\n{line}\nmax_iterations = 5\n")
    out = tmp_path / "o"
    code = cli.main(["--scenario", str(path), "--planner", "rrt-cost", "--quiet", "--no-plots",
                     "--runs", "2", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(match, err), err
    assert not (out / "metrics.json").exists()


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"edge_time": float("inf")}, r"expected a finite edge_time, got inf"),
        ({"spread": float("nan")}, r"expected a finite spread, got nan"),
        ({"sample_runs": 0}, r"expected sample_runs ≥ 2, got 0"),
        ({"cost_reduce": "sum"}, r"expected cost_reduce in \('mean', 'max'\), got 'sum'"),
    ],
)
def test_tree_params_refuse_what_the_reader_refuses(params, match):
    # Before: TreeParams(edge_time=inf) was accepted and the tree raised OverflowError.
    with pytest.raises(ValueError, match=match):
        CostRRTParams(**params)


# ---------------------------------------------------------------- issue 11, item 5


def in_goal(first_start=(0.0, 0.0, 0.7), first_goal=(20.0, 0.0)):
    sc = formation(3)
    return replace(sc, vehicles=(Vehicle(first_start, first_goal), *sc.vehicles[1:]))


@pytest.mark.parametrize("name", list(TREE))
def test_a_vehicle_that_starts_in_its_disk_arrives_at_step_0_and_holds(name):
    # Before: "each vehicle path needs at least two points" for every tree planner.
    sc = in_goal()
    result = plan(name, sc)
    assert result.solved, result.info.get("violations")
    traj = result.trajectory
    assert traj.arrival_step[0] == 0 and min(traj.arrival_step[1:]) > 0
    # it holds still at its start pose, heading included (before: heading 0)
    np.testing.assert_array_equal(
        traj.states[:, :3], np.tile(sc.vehicles[0].start, (traj.steps + 1, 1))
    )
    np.testing.assert_array_equal(traj.controls[:, :2], 0.0)
    assert traj.violations(sc) == [] and traj.deadline_met(sc)
    # its predicted error is its initial one (the start is known exactly: 0 m)
    assert result.info["predicted_final_rmse"][0] == 0.0


@pytest.mark.parametrize("name", list(TREE))
def test_every_vehicle_in_its_disk_is_planned_at_once(name):
    sc = formation(2)
    sc = replace(
        sc, vehicles=tuple(Vehicle(v.start, (v.start[0] + 10.0, v.start[1])) for v in sc.vehicles)
    )
    result = plan(name, sc)
    assert result.solved
    assert result.trajectory.arrival_step == (0, 0) and result.info["iterations"] == 0


# ---------------------------------------------------------------- issue 11, item 7


def test_one_iteration_of_many_candidates_stops_when_the_condition_says_so():
    # Before: candidates = 100000 at a 1 s limit took 133 s: the one iteration scored
    # every candidate before the condition was asked again.  The condition here is
    # true from its third check on (termination counts the checks), whatever the
    # machine's speed: the while-check, then one check between batches, then stop.
    import planner
    from planner.ompl_baselines import termination

    problem = make_problem(load_scenario("thesis"))
    p = planner.make_planner("rrt-cost", problem, seed=1, candidates=100_000)
    scored = []
    score = p.score
    p.score = lambda edges: scored.append(len(edges)) or score(edges)
    problem.setup.setPlanner(p)
    problem.setup.solve(termination(BACKSTOP, max_iterations=2))
    assert p.iterations == 1
    # two batches scored (steering may drop a few candidates of each), of ~180
    assert len(scored) == 2 and max(scored) <= p.candidate_batch() < 100_000 // 100
    problem.release()


def test_sampled_cost_reuses_the_one_compiled_kernel():
    # The session fixture compiled (or loaded) the kernel; the sampled cost must not
    # make numba compile a second specialisation (issue 11: 33 s at its first use).
    from estimation import compiled

    before = len(compiled.kernels().mc_run.signatures)
    result = plan("rrt-cost", formation(3), max_iterations=3, cost_mode="sampled", sample_runs=4)
    assert result.info["iterations"] == 3
    assert len(compiled.kernels().mc_run.signatures) == before == 1


def test_metrics_of_a_team_plan_through_the_cli(tmp_path):
    path = tmp_path / "team.toml"
    v = "".join(f"[[vehicles]]\nstart = [0.0, {300.0 * i}, 0.0]\ngoal = [4000.0, {300.0 * i}]\n"
                for i in range(3))  # fmt: skip
    path.write_text(v + "[planners.rrt-cost]\nmax_iterations = 60\n")
    out = tmp_path / "o"
    code = cli.main(["--scenario", str(path), "--planner", "rrt-cost", "--quiet", "--no-plots",
                     "--runs", "5", "--out", str(out), "--time-limit", str(BACKSTOP)])  # fmt: skip
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    t = json.loads((out / "trajectory.json").read_text())
    assert len(m["predicted_final_rmse"]) == 3 and len(t["arrival_step"]) == 3
    assert len(t["states"][0]) == 9 and len(t["controls"][0]) == 6
