"""Every registered planner on the thesis and obstacle scenarios, and the RRT machinery.

One test body runs over ``registry.names()``: a solved plan is valid sample by
sample and meets the deadline.  Then: determinism with a seed, the time limit,
solve–clear–solve, unreachable and invalid problems, and the cost engine (the
cached node covariances equal a full rollout from the start along the path).
"""

import hashlib
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from estimation.rollout import covariance_rollout, position_rmse
from planner import registry
from planner.app import cli
from planner.costs.model import CostModel
from planner.ompl_baselines import BASELINES
from planner.problem.filtering import filter_config, predicted_covariance
from planner.problem.scenario import ScenarioError, load_scenario
from planner.registry import PlanningError
from planner.space.joint import make_setup
from planner.tree.params import TreeParams
from planner.tree.variants import RRT, CostRRT, IterativeRRT

OBSTACLES = "examples/scenarios/obstacles.toml"
PLANNERS = registry.names()
TREE = {"rrt": RRT, "rrt-iterative": IterativeRRT, "rrt-cost": CostRRT}
FAMILIES = [p for p in PLANNERS if p not in TREE and p not in BASELINES]


def with_params(scenario, **tables):
    return replace(scenario, planners={**scenario.planners, **tables})


def fingerprint(result):
    if result.trajectory is None:
        return None
    return hashlib.sha1(result.trajectory.states.tobytes()).hexdigest()


# ---------------------------------------------------------------- every planner


def test_registry_has_the_three_variants_and_the_ompl_baselines():
    for name in (*TREE, *BASELINES):
        assert name in PLANNERS
    assert registry.default_planner() == "rrt-cost"


@pytest.mark.parametrize("scenario_name", ["thesis", OBSTACLES])
@pytest.mark.parametrize("planner", PLANNERS)
def test_plan_is_valid_sample_by_sample_and_meets_the_deadline(planner, scenario_name):
    sc = load_scenario(scenario_name)
    # Anytime planners stop at the iteration cap; rrt stops at its first solution.
    sc = with_params(
        sc, **{name: {"max_iterations": 250} for name in ("rrt-cost", "rrt-iterative")}
    )
    plan = registry.get(planner)
    if planner in FAMILIES and sc.obstacles:
        # Families ignore obstacles (and the longer horizon steepens the sinusoids).
        with pytest.raises(PlanningError, match="obstacle|max_turn_rate"):
            plan(sc, seed=1, time_limit=3.0)
        return
    result = plan(sc, seed=1, time_limit=1.5 if planner in BASELINES else 3.0)
    must_solve = planner not in BASELINES or not sc.obstacles
    assert result.solved or not must_solve, result.info.get("violations")
    if result.solved:
        traj = result.trajectory
        assert traj.violations(sc) == []
        assert traj.deadline_met(sc)
        if planner not in FAMILIES:  # Dubins steering keeps strictly under the turn limit
            assert np.abs(traj.controls[:, [1, 3]]).max() < sc.max_turn_rate
        assert traj.planner == planner
        end = traj.states[list(traj.arrival_step), :].reshape(2, 6)
        for i in range(2):
            dist = np.hypot(*(end[i, 3 * i : 3 * i + 2] - sc.goals[i]))
            assert dist <= sc.goal_tolerance + 1e-6
    else:  # a baseline's plan that is too long or too close says so
        assert result.info["violations"]


@pytest.mark.parametrize("planner", [*TREE, *FAMILIES])
def test_same_seed_same_plan_in_process(planner):
    sc = with_params(load_scenario("thesis"), **{name: {"max_iterations": 120} for name in TREE})
    plan = registry.get(planner)
    a, b = (plan(sc, seed=4, time_limit=10.0) for _ in range(2))
    assert a.solved and b.solved
    assert fingerprint(a) == fingerprint(b)
    if planner in TREE:
        np.testing.assert_array_equal(a.info["tree"], b.info["tree"])
        c = plan(sc, seed=5, time_limit=10.0)
        assert not np.array_equal(a.info["tree"], c.info["tree"])


_CHILD = """
import hashlib, sys
from dataclasses import replace
from planner import registry
from planner.problem.scenario import load_scenario
sc = load_scenario("thesis")
sc = replace(sc, planners={"ompl-rrtstar": {"max_iterations": 300}})
r = registry.get(sys.argv[1])(sc, seed=int(sys.argv[2]), time_limit=20.0)
assert r.info["seeded"] and r.solved
print(hashlib.sha1(r.trajectory.states.tobytes()).hexdigest())
"""


@pytest.mark.parametrize("planner", list(BASELINES))
def test_ompl_baselines_are_deterministic_one_plan_per_process(planner):
    # OMPL can be seeded only before its first generator exists: one plan per process.
    def run(seed):
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, planner, str(seed)],
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        )
        return out.stdout.strip().splitlines()[-1]

    assert run(3) == run(3)


@pytest.mark.parametrize("planner", PLANNERS)
def test_half_second_limit_returns_within_three_quarters(planner):
    sc = load_scenario("thesis")
    t0 = time.perf_counter()
    result = registry.get(planner)(sc, seed=2, time_limit=0.5)
    wall = time.perf_counter() - t0
    assert wall <= 0.75
    assert result.planning_time_s <= wall


# ---------------------------------------------------------------- the OMPL contract


def _make(name, problem, **params):
    """A tree planner with ``params``, or an OMPL baseline (which ignores them)."""
    if name in TREE:
        return TREE[name](problem, name, seed=1, params=TreeParams(**params))
    return BASELINES[name][0](problem.si)


@pytest.mark.parametrize("planner", [*TREE, *BASELINES])
def test_solve_clear_solve(planner):
    problem = make_setup(load_scenario("thesis"))
    ss = problem.setup
    ss.setPlanner(_make(planner, problem, max_iterations=150))
    for _ in range(2):
        status = ss.solve(1.0)
        assert ss.haveExactSolutionPath(), status
        path = ss.getSolutionPath()
        assert problem.goal.isSatisfied(path.getState(path.getStateCount() - 1))
        ss.clear()
        assert not ss.haveExactSolutionPath()
    problem.release()


@pytest.mark.parametrize("planner", list(TREE))
def test_second_solve_continues_the_tree_and_clear_resets_it(planner):
    problem = make_setup(load_scenario("thesis"))
    p = _make(planner, problem, max_iterations=30)
    problem.setup.setPlanner(p)
    problem.setup.solve(5.0)
    n1, it1 = p.tree.n, p.iterations
    problem.setup.solve(5.0)
    assert p.tree.n > n1 and p.iterations > it1
    p.clear()
    assert p.tree.n == 0 and p.iterations == 0
    problem.setup.solve(5.0)
    assert 1 < p.tree.n
    problem.release()


def test_a_solution_is_exact_not_approximate():
    problem = make_setup(replace(load_scenario("thesis"), horizon=100.0))
    problem.setup.setPlanner(_make("rrt-cost", problem))
    problem.setup.solve(0.3)
    assert not problem.setup.haveExactSolutionPath()
    assert not problem.setup.haveSolutionPath()
    problem.release()


# ---------------------------------------------------------------- unreachable, invalid


@pytest.mark.parametrize("planner", [*TREE, *BASELINES])
def test_unreachable_goal_is_not_solved(planner):
    sc = replace(load_scenario("thesis"), horizon=100.0)  # 4000 m need 131.7 s
    result = registry.get(planner)(sc, seed=1, time_limit=0.3)
    assert not result.solved
    if planner in TREE:
        assert result.trajectory is None
        assert result.info["solutions"] == 0


def _toml(tmp_path, text):
    base = Path(OBSTACLES).read_text()
    path = tmp_path / "case.toml"
    path.write_text(text(base))
    return str(path)


def test_cli_unreachable_exits_1_with_no_plan_message(tmp_path, capsys):
    path = _toml(tmp_path, lambda s: s.replace("horizon = 150.0", "horizon = 100.0"))
    argv = ["--scenario", path, "--planner", "rrt-cost", "--time-limit", "0.4"]
    code = cli.main([*argv, "--out", str(tmp_path / "out"), "--quiet", "--no-plots"])
    assert code == 1
    assert "no plan found within 0.4 s" in capsys.readouterr().err


def test_cli_start_inside_an_obstacle_exits_2_before_planning(tmp_path, capsys):
    path = _toml(
        tmp_path, lambda s: s.replace("start = [0.0, 0.0, 0.0]", "start = [1400.0, 0.0, 0.0]")
    )
    t0 = time.perf_counter()
    code = cli.main(["--scenario", path, "--planner", "rrt-cost", "--quiet", "--no-plots"])
    assert code == 2
    assert time.perf_counter() - t0 < 1.0
    assert "vehicles[0].start: (1400, 0) is inside obstacles[0]" in capsys.readouterr().err


def test_cli_bad_planner_parameters_exit_2(tmp_path, capsys):
    path = _toml(tmp_path, lambda s: s + '\n[planners.rrt-cost]\nspread = "wide"\n')
    code = cli.main(["--scenario", path, "--planner", "rrt-cost", "--quiet", "--no-plots"])
    assert code == 2
    assert "planners.rrt-cost.spread: expected a number" in capsys.readouterr().err


def test_bad_planner_parameters_name_the_table_and_key():
    sc = with_params(load_scenario("thesis"), **{"rrt-cost": {"candidats": 5}})
    with pytest.raises(PlanningError, match=r"planners\.rrt-cost\.candidats: unknown key"):
        registry.get("rrt-cost")(sc, seed=1, time_limit=0.1)
    sc = with_params(load_scenario("thesis"), **{"rrt-cost": {"goal_bias": 2}})
    with pytest.raises(PlanningError, match=r"planners\.rrt-cost: expected goal_bias in \[0, 1\]"):
        registry.get("rrt-cost")(sc, seed=1, time_limit=0.1)


# ---------------------------------------------------------------- the cost engine


@pytest.mark.parametrize("scenario_name", ["thesis", OBSTACLES])
def test_cached_node_covariances_equal_a_full_rollout_along_the_path(scenario_name):
    sc = load_scenario(scenario_name)
    problem = make_setup(sc)
    planner = CostRRT(problem, "rrt-cost", seed=3, params=TreeParams(max_iterations=400))
    problem.setup.setPlanner(planner)
    problem.setup.solve(20.0)
    best = planner.best_goal()
    assert best is not None
    traj = planner.result_trajectory()
    full = predicted_covariance(traj, sc)  # the evaluator's rollout from the start
    tree = planner.tree
    nodes = tree.branch(best)
    assert len(nodes) > 5
    for node in nodes:
        k = min(tree.k[node], traj.steps)
        np.testing.assert_allclose(tree.cov[node], full[k], rtol=1e-9, atol=1e-9)
    arrival = traj.arrival_step
    expected = [position_rmse(full[arrival[i]])[i] for i in range(2)]
    np.testing.assert_allclose(planner.result_info()["predicted_final_rmse"], expected, rtol=1e-9)
    problem.release()


def test_straight_continuation_on_the_fine_clock_equals_the_rollout():
    sc = replace(load_scenario("thesis"), goal_tolerance=49.0)  # 3951 m: whole 3 m steps
    start = sc.start_state.reshape(2, 3)[:, :2]
    arrived = np.zeros((1, 2), dtype=bool)
    fine = CostModel(sc, to_go_step=sc.dt).to_go(start[None], np.zeros((1, 6, 6)), arrived)
    n = int(round((4000.0 - sc.goal_tolerance) / (sc.speed * sc.dt)))
    X = np.zeros((n + 1, 6))
    X[:, 0] = X[:, 3] = np.arange(n + 1) * sc.speed * sc.dt
    X[:, 4] = 300.0
    U = np.tile([sc.speed, 0.0, sc.speed, 0.0], (n, 1))
    P = covariance_rollout(X, U, np.zeros((6, 6)), filter_config(sc))
    np.testing.assert_allclose(fine[0], [P[0, 0] + P[1, 1], P[3, 3] + P[4, 4]], rtol=1e-9)
    coarse = CostModel(sc, to_go_step=2.0).to_go(start[None], np.zeros((1, 6, 6)), arrived)
    np.testing.assert_allclose(coarse, fine, rtol=0.03)
    assert not np.allclose(coarse, fine, rtol=1e-6)


def test_rrt_cost_picks_the_least_predicted_error_among_its_candidates():
    sc = load_scenario("thesis")
    problem = make_setup(sc)
    planner = CostRRT(problem, "rrt-cost", seed=8, params=TreeParams(max_iterations=1))
    problem.setup.setPlanner(planner)
    problem.setup.solve(5.0)  # grows the root and one node
    targets, parents = planner.propose()
    edges = planner.tree.steer(parents, targets)
    assert len(edges) > 3
    score = planner.cost.score(planner.tree.predicted_final_var(edges))
    (pick,) = planner.choose(edges)
    assert score[pick] == score.min() and score.max() > score.min()
    problem.release()


def test_tree_result_info_has_the_figure_edges_and_the_predicted_cost():
    sc = with_params(load_scenario("thesis"), **{"rrt-cost": {"max_iterations": 100}})
    seen = []
    result = registry.get("rrt-cost")(
        sc, seed=1, time_limit=10.0, progress=lambda f, m: seen.append((f, m))
    )
    info = result.info
    assert info["tree"].shape == (info["nodes"] - 1, 2, 2, 2)
    assert info["predicted_cost"] == pytest.approx(np.mean(info["predicted_final_rmse"]))
    assert seen and all(0.0 <= f <= 1.0 for f, _ in seen)


# ---------------------------------------------------------------- OMPL Benchmark


def test_ompl_benchmark_runs_our_planners_and_records_the_extra_properties(tmp_path):
    from planner.app.benchmark import run_benchmark

    log = tmp_path / "bench.log"
    sc = load_scenario("thesis")
    out = run_benchmark(sc, ["rrt", "ompl-rrtconnect"], time_limit=0.5, runs=2, log=log)
    assert list(out) == ["rrt", "ompl-rrtconnect"]
    assert all(len(rows) == 2 for rows in out.values())
    for row in out["rrt"]:
        assert row["solved BOOLEAN"] == 1 and row["deadline met BOOLEAN"] == 1
        assert 5.0 < row["predicted final error REAL"] < 30.0
        assert row["arrival time REAL"] <= sc.horizon
    text = log.read_text()
    for key in ("predicted final error REAL", "arrival time REAL", "deadline met BOOLEAN"):
        assert key in text
    value = f"{out['rrt'][0]['predicted final error REAL']!r}"
    assert value in text  # the value set after benchmark() reached the log
    with pytest.raises(ValueError, match="cannot benchmark"):
        run_benchmark(sc, ["straight"], runs=1)


def test_sampled_cost_mode_agrees_with_the_rollout_on_average():
    sc = load_scenario("thesis")
    problem = make_setup(sc)
    params = TreeParams(max_iterations=20, cost_mode="sampled")
    planner = CostRRT(problem, "rrt-cost", seed=2, params=params)
    problem.setup.setPlanner(planner)
    problem.setup.solve(30.0)
    tree = planner.tree
    # A node well into the flight, so that its covariance is not small.
    open_nodes = ~tree.arrived[: tree.n].any(axis=-1) & (tree.k[: tree.n] > 300)
    for node in np.flatnonzero(open_nodes):
        edges = tree.steer(np.full(3, node), planner.forward_targets(int(node), 3))
        if edges is not None:
            break
    at = np.broadcast_to(edges.steps[:, None], (len(edges), 2))
    rng = np.random.default_rng(0)
    many = replace(planner.cost, sample_runs=2000)
    sampled = many.sampled_var(tree.cov[edges.parent], edges.positions, edges.moving, at, rng)
    predicted = np.stack(
        [edges.cov[:, 0, 0] + edges.cov[:, 1, 1], edges.cov[:, 3, 3] + edges.cov[:, 4, 4]], -1
    )
    # 2000 runs: the mean of a squared error has a few percent relative spread.
    np.testing.assert_allclose(sampled, predicted, rtol=0.12)
    final = tree.predicted_final_var(edges, np.random.default_rng(1))
    assert np.all(np.isfinite(final)) and np.all(final > 0)
    problem.release()
    with pytest.raises(ScenarioError, match=r"planners\.rrt-cost: expected cost mode"):
        CostRRT(make_setup(sc), "rrt-cost", seed=1, params=TreeParams(cost_mode="bogus"))


def test_gramian_mode_caches_the_observability_gramian_along_the_branch():
    from estimation.observability import cost_from_gramian, gramian_cost, observability_gramian

    sc = load_scenario("thesis")
    R = filter_config(sc).meas_cov
    problem = make_setup(sc)
    params = TreeParams(max_iterations=300, cost_mode="gramian", gramian_measure="inv_cond")
    planner = CostRRT(problem, "rrt-cost", seed=3, params=params)
    problem.setup.setPlanner(planner)
    problem.setup.solve(20.0)
    best = planner.best_goal()
    assert best is not None
    traj = planner.result_trajectory()
    tree = planner.tree
    nodes = tree.branch(best)
    assert len(nodes) > 3 and tree.k[best] == traj.steps
    for node in nodes:
        k = tree.k[node]
        W = sc.dt * observability_gramian(traj.states[: k + 1], "range", meas_cov=R)
        np.testing.assert_allclose(tree.gram[node], W, rtol=1e-7, atol=1e-9)
    # the returned plan is the goal node with the least Gramian cost, and its cost is
    # the observability module's cost of the whole trajectory
    expected = gramian_cost(traj.states, traj.controls, sc.dt, meas_cov=R, mode="inv_cond")
    info = planner.result_info()
    assert info["gramian_cost"] == pytest.approx(float(expected), rel=1e-7)
    assert info["gramian_cost"] == pytest.approx(tree.goal_scores().min())
    # a candidate's score is the Gramian cost of its path, flown straight on to the goals
    targets, parents = planner.propose()
    edges = tree.steer(parents, targets)
    if edges is not None:
        score = tree.scores(edges)
        assert np.all(score <= 0) and np.all(score >= -1)
        done = edges.arrived.all(axis=-1)
        if done.any():
            np.testing.assert_allclose(
                score[done], cost_from_gramian(edges.gram[done], "inv_cond"), rtol=1e-12
            )
    problem.release()


def test_gramian_cost_mode_plans_through_the_cli(tmp_path):
    sc = tmp_path / "gramian.toml"
    sc.write_text('[planners.rrt-cost]\ncost_mode = "gramian"\nmax_iterations = 150\n')
    out = tmp_path / "o"
    code = cli.main(
        ["--scenario", str(sc), "--planner", "rrt-cost", "--runs", "5", "--out", str(out),
         "--no-plots", "--quiet", "--time-limit", "30"]
    )  # fmt: skip
    assert code == 0
    import json

    info = json.loads((out / "metrics.json").read_text())["plan_info"]
    assert info["gramian_cost"] < 0 and info["predicted_cost"] > 0
