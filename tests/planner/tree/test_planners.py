"""Every registered planner on the thesis and obstacle scenarios, and the tree planners' machinery.

One test body runs over ``registry.names()``: a solved plan is valid sample by
sample and meets the deadline.  Then: determinism with a seed, the time limit,
OMPL's planner contract (solve–clear–solve, statuses, the problem's own checker
and goal, ``params`` not hidden, the tree as ``PlannerData``), unreachable and
invalid problems, and the cost engine (the cached node covariances equal a full
rollout from the start along the path).

Every search is bounded by iterations (``max_iterations``, or an
iteration-counting termination condition); wall-clock limits are only generous
backstops.
"""

import hashlib
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from ompl import base as ob

import planner as library
from estimation.layout import position_rmse
from estimation.rollout import covariance_rollout
from planner import registry
from planner.app import cli
from planner.costs.rollout import RolloutCost
from planner.ompl_baselines import BASELINES, termination
from planner.problem.filtering import filter_config, predicted_covariance
from planner.problem.scenario import ScenarioError, load_scenario
from planner.registry import PlanningError
from planner.space.goal import JointGoal
from planner.space.setup import make_problem
from planner.space.state_space import array_to_state, state_to_array
from planner.tree import RRT, CostRRT, IterativeRRT
from planner.tree.params import TreeParams

pytestmark = [pytest.mark.slow, pytest.mark.ompl]

OBSTACLES = "examples/scenarios/obstacles.toml"
#: trajopt refines until its time limit (minutes by design): tested in tests/test_refine.py.
PLANNERS = [n for n in registry.names() if n != "trajopt"]
TREE = {"rrt": RRT, "rrt-iterative": IterativeRRT, "rrt-cost": CostRRT}
FAMILIES = [p for p in PLANNERS if p not in TREE and p not in BASELINES]
#: Iteration caps that solve thesis and obstacles: ours with seed 1 (rrt on obstacles needs
#: 1629); OMPL's draw from OMPL's global stream (seeded once in conftest.py, so the stream a
#: test sees depends on which tests ran before it), so theirs are beyond what solved 15 of 15
#: unseeded trials (RRT*: 300).
CAPS = {"rrt": 5000, "rrt-iterative": 250, "rrt-cost": 250, "ompl-rrt": 3000,
        "ompl-rrtconnect": 3000, "ompl-rrtstar": 400}  # fmt: skip
BACKSTOP = 120.0  # [s] wall-clock limit that only a hung planner reaches


def with_params(scenario, **tables):
    return replace(scenario, planners={**scenario.planners, **tables})


def capped(scenario, **caps):
    """``scenario`` with every OMPL-planner's ``max_iterations`` set (:data:`CAPS` by default)."""
    return with_params(scenario, **{k: {"max_iterations": v} for k, v in {**CAPS, **caps}.items()})


def fingerprint(result):
    if result.trajectory is None:
        return None
    return hashlib.sha1(result.trajectory.states.tobytes()).hexdigest()


# ---------------------------------------------------------------- every planner


def test_registry_has_the_three_variants_and_the_ompl_baselines():
    assert set(TREE) | set(BASELINES) <= set(PLANNERS)
    assert registry.default_planner() == "rrt-cost"
    for name in (*TREE, *BASELINES):
        assert registry.entry(name).factory is not None


#: (planner, scenario) pairs every planner must solve: all on thesis, ours also on obstacles.
MUST_SOLVE = [(p, "thesis") for p in PLANNERS] + [(p, OBSTACLES) for p in TREE]


@pytest.mark.parametrize(("planner", "scenario_name"), MUST_SOLVE)
def test_plan_is_valid_sample_by_sample_and_meets_the_deadline(planner, scenario_name):
    sc = capped(load_scenario(scenario_name))
    result = registry.get(planner)(sc, seed=1, time_limit=BACKSTOP)
    assert result.solved, result.info.get("violations")
    traj = result.trajectory
    assert traj.violations(sc) == []
    assert traj.deadline_met(sc)
    assert traj.planner == planner
    end = traj.states[list(traj.arrival_step), :].reshape(2, 6)
    for i in range(2):
        assert np.hypot(*(end[i, 3 * i : 3 * i + 2] - sc.goals[i])) <= sc.goal_tolerance + 1e-6
    # Dubins steering keeps strictly under the turn limit (the families may touch it)
    turn = np.abs(traj.controls[:, [1, 3]]).max()
    assert planner in FAMILIES or turn < sc.max_turn_rate


@pytest.mark.parametrize("planner", FAMILIES)
def test_families_refuse_obstacles(planner):
    # Families ignore obstacles (and the longer horizon steepens the sinusoids).
    with pytest.raises(PlanningError, match="obstacle|max_turn_rate"):
        registry.get(planner)(load_scenario(OBSTACLES), seed=1, time_limit=3.0)


@pytest.mark.parametrize("planner", list(BASELINES))
def test_a_baseline_on_obstacles_is_valid_or_says_what_is_wrong(planner):
    # OMPL's planners know nothing of time: a path too long for the deadline (or whose
    # vehicles, once timed, come too close) is found and rejected with the reason.
    sc = capped(load_scenario(OBSTACLES))
    result = registry.get(planner)(sc, seed=1, time_limit=BACKSTOP)
    assert result.solved or result.trajectory is None or result.info["violations"]
    assert not result.solved or result.trajectory.violations(sc) == []


@pytest.mark.parametrize("planner", FAMILIES)
def test_same_seed_same_plan_in_process(planner):
    plan = registry.get(planner)
    a, b = (plan(load_scenario("thesis"), seed=4, time_limit=BACKSTOP) for _ in range(2))
    assert a.solved and b.solved
    assert fingerprint(a) == fingerprint(b)


@pytest.mark.parametrize("planner", list(TREE))
def test_same_seed_same_tree_another_seed_another_tree(planner):
    sc = capped(load_scenario("thesis"), **{name: 120 for name in TREE if name != "rrt"})
    plan = registry.get(planner)
    a, b, c = (plan(sc, seed=s, time_limit=BACKSTOP) for s in (4, 4, 5))
    assert a.solved and b.solved
    assert fingerprint(a) == fingerprint(b)
    np.testing.assert_array_equal(a.info["tree"], b.info["tree"])
    assert a.info["tree"].shape != c.info["tree"].shape or not np.array_equal(
        a.info["tree"], c.info["tree"]
    )


_CHILD = """
import hashlib, sys
from dataclasses import replace
from planner import registry
from planner.problem.scenario import load_scenario
sc = load_scenario("thesis")
sc = replace(sc, planners={sys.argv[1]: {"max_iterations": int(sys.argv[3])}})
r = registry.get(sys.argv[1])(sc, seed=int(sys.argv[2]), time_limit=60.0)
assert r.info["seeded"] and r.solved
print(hashlib.sha1(r.trajectory.states.tobytes()).hexdigest())
"""


@pytest.mark.parametrize("planner", list(BASELINES))
def test_ompl_baselines_are_deterministic_one_plan_per_process(planner):
    # OMPL can be seeded only before its first generator exists: one plan per process.
    def run(seed):
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, planner, str(seed), str(min(CAPS[planner], 300))],
            capture_output=True,
            text=True,
            check=True,
            timeout=BACKSTOP,
        )
        return out.stdout.strip().splitlines()[-1]

    assert run(3) == run(3)


@pytest.mark.parametrize("planner", PLANNERS)
def test_time_limit_is_respected(planner):
    # No iteration cap: the time limit alone ends the search (the anytime planners
    # would otherwise go on for ever).  The slack absorbs a busy machine only.
    sc = load_scenario("thesis")
    t0 = time.perf_counter()
    result = registry.get(planner)(sc, seed=2, time_limit=1.0)
    wall = time.perf_counter() - t0
    assert wall <= 1.0 + 3.0
    assert result.planning_time_s <= wall


# ---------------------------------------------------------------- the OMPL contract


def _make(name, problem, **params):
    """A registered OMPL planner (ours or a baseline) through the library API."""
    return library.make_planner(name, problem, seed=1, **params)


def _budget(name):
    """A planner's iteration cap as a termination condition (with a generous backstop)."""
    return termination(BACKSTOP, CAPS[name] if name in BASELINES else 0)


@pytest.mark.parametrize("planner", [*TREE, *BASELINES])
def test_solve_clear_solve(planner):
    problem = make_problem(load_scenario("thesis"))
    ss = problem.setup
    ss.setPlanner(_make(planner, problem, **({"max_iterations": 150} if planner in TREE else {})))
    for _ in range(2):
        status = ss.solve(_budget(planner))
        assert ss.haveExactSolutionPath(), status
        path = ss.getSolutionPath()
        assert problem.goal.isSatisfied(path.getState(path.getStateCount() - 1))
        ss.clear()
        assert not ss.haveExactSolutionPath()
    problem.release()


@pytest.mark.parametrize("planner", list(TREE))
def test_second_solve_continues_the_tree_and_clear_resets_it(planner):
    problem = make_problem(load_scenario("thesis"))
    p = _make(planner, problem, max_iterations=30)
    problem.setup.setPlanner(p)
    problem.setup.solve(BACKSTOP)
    n1, it1 = p.tree.n, p.iterations
    problem.setup.solve(BACKSTOP)
    assert p.tree.n > n1 and p.iterations > it1
    p.clear()
    assert p.tree.n == 0 and p.iterations == 0
    problem.setup.solve(BACKSTOP)
    assert 1 < p.tree.n
    problem.release()


def test_a_solution_is_exact_not_approximate():
    problem = make_problem(replace(load_scenario("thesis"), horizon=100.0))
    problem.setup.setPlanner(_make("rrt-cost", problem, max_iterations=40))
    problem.setup.solve(BACKSTOP)
    assert not problem.setup.haveExactSolutionPath()
    assert not problem.setup.haveSolutionPath()
    problem.release()


@pytest.mark.parametrize("planner", list(TREE))
def test_params_is_ompls_not_hidden_by_ours(planner):
    # Before: TreePlanner assigned self.params, so planner.params() raised
    # "TypeError: 'TreeParams' object is not callable".
    problem = make_problem(load_scenario("thesis"))
    p = _make(planner, problem, max_iterations=7)
    assert p.tree_params.max_iterations == 7
    assert "params" not in vars(p) and callable(p.params)
    # OMPL 2.0.1 cannot convert the ParamSet it returns (og.RRT(si).params() fails
    # the same way): the call reaches OMPL's method.
    with pytest.raises(TypeError, match="params\\(self\\) -> ompl::base::ParamSet"):
        p.params()
    del p
    problem.release()


@pytest.mark.parametrize("planner", list(TREE))
def test_planner_data_holds_the_tree(planner):
    # Before: getPlannerData gave 0 vertices for a 31-node tree.
    problem = make_problem(load_scenario("thesis"))
    p = _make(planner, problem, max_iterations=40)
    assert p.planner_data().numVertices() == 0
    problem.setup.setPlanner(p)
    problem.setup.solve(BACKSTOP)
    data = p.planner_data()
    tree = p.tree
    assert tree.n > 5
    assert data.numVertices() == tree.n
    assert data.numEdges() == tree.n - 1
    assert data.numStartVertices() == 1 and data.numGoalVertices() == len(tree.goal_nodes)
    for child in (1, tree.n // 2, tree.n - 1):
        parent = int(tree.parent[child])
        assert data.edgeExists(parent, child)
        got = state_to_array(data.getVertex(child).getState(), 2)
        np.testing.assert_array_equal(got, tree.pose[child].reshape(6))
    del p
    problem.release()


def _below(problem, y_max=150.0):
    """The issue's user checker: ours, and vehicle 1 stays below ``y_max``."""
    ours = problem.checker

    def valid(state):
        return ours.isValid(state) and state[0].getY() < y_max

    return valid


def _strip(problem):
    """A user checker that binds every planner: vehicle 1 may not fly the strip
    1500 ≤ x ≤ 2500, |y| < 100 (its straight line to the goal crosses it)."""
    ours = problem.checker

    def valid(state):
        x, y = state[0].getX(), state[0].getY()
        return ours.isValid(state) and not (1500.0 <= x <= 2500.0 and -100.0 < y < 100.0)

    return valid


def _stays_below(trajectory):
    return trajectory.states[:, 1].max() < 150.0


def _avoids_strip(trajectory):
    x, y = trajectory.states[:, 0], trajectory.states[:, 1]
    return not ((x >= 1500.0) & (x <= 2500.0) & (np.abs(y) < 100.0)).any()


@pytest.mark.parametrize(
    ("planner", "constraint", "holds", "iterations"),
    [
        ("rrt-cost", _below, _stays_below, 100),
        ("rrt", _strip, _avoids_strip, 5000),
        ("rrt-iterative", _strip, _avoids_strip, 100),
        ("rrt-cost", _strip, _avoids_strip, 100),
    ],
)
def test_tree_planners_respect_the_users_validity_checker(planner, constraint, holds, iterations):
    # Before: the tree planners used their own checker; rrt-cost flew vehicle 1 to y = 505 m
    # under "below 150 m" (462 m with seed 1), rrt flew straight through the strip.
    sc = load_scenario("thesis")
    problem = make_problem(sc)
    valid = constraint(problem)
    problem.setup.setStateValidityChecker(valid)
    p = _make(planner, problem, max_iterations=iterations)
    problem.setup.setPlanner(p)
    problem.setup.solve(BACKSTOP)
    trajectory = library.solution_trajectory(problem)
    assert trajectory is not None
    assert trajectory.violations(sc) == []
    # every sample of the whole tree, not only of the plan, passed the user's checker
    state = problem.si.allocState()
    samples = np.concatenate([s for s in p.tree.samples[: p.tree.n]])  # (S, 2, 2)
    rows = np.concatenate([samples, np.zeros(samples.shape[:2] + (1,))], axis=-1)
    assert all(valid(array_to_state(r.reshape(-1), state)) for r in rows)
    assert holds(trajectory)
    del p
    problem.release()


@pytest.mark.parametrize("planner", list(TREE))
def test_a_foreign_checker_with_our_rule_grows_the_same_tree(planner):
    # The one-sample-at-a-time path through si.isValid equals the batched numpy path.
    trees = []
    for foreign in (False, True):
        problem = make_problem(load_scenario(OBSTACLES))
        if foreign:
            ours = problem.checker
            problem.setup.setStateValidityChecker(lambda state, ours=ours: ours.isValid(state))
        p = _make(planner, problem, max_iterations=25)
        problem.setup.setPlanner(p)
        problem.setup.solve(BACKSTOP)
        trees.append(p.tree.edge_segments())
        del p
        problem.release()
    np.testing.assert_array_equal(trees[0], trees[1])


def _moved_goal(problem, shift):
    """Our goal for the same scenario with every goal moved by ``shift`` [m]."""
    sc = problem.scenario
    vehicles = tuple(
        replace(v, goal=(v.goal[0] + shift[0], v.goal[1] + shift[1])) for v in sc.vehicles
    )
    return JointGoal(problem.si, replace(sc, vehicles=vehicles), seed=1)


@pytest.mark.parametrize("planner", list(TREE))
def test_tree_planners_take_the_goal_from_the_problem_definition(planner):
    # Before: the tree planners took the goals from the scenario.
    problem = make_problem(load_scenario("thesis"))
    goal = _moved_goal(problem, (-600.0, 200.0))
    problem.setup.setGoal(goal)
    problem.setup.setPlanner(_make(planner, problem, max_iterations=150))
    problem.setup.solve(BACKSTOP)
    trajectory = library.solution_trajectory(problem)
    assert trajectory is not None
    at = trajectory.states[list(trajectory.arrival_step)].reshape(2, 2, 3)
    ends = np.array([at[i, i, :2] for i in range(2)])
    assert np.all(np.linalg.norm(ends - goal.goals, axis=-1) <= goal.tolerance + 1e-9)
    del goal
    problem.release()


class _Box(ob.GoalSampleableRegion):
    """A user's goal: every vehicle inside a square of side 160 m, any heading."""

    def __init__(self, si, centres, seed):
        super().__init__(si)
        self.centres = np.asarray(centres, dtype=float)
        self.rng = np.random.default_rng(seed)
        self.setThreshold(1e-9)  # distanceGoal is 0 inside

    def _positions(self, state):
        return np.array([[state[i].getX(), state[i].getY()] for i in range(len(self.centres))])

    def distanceGoal(self, state):  # noqa: N802 - OMPL's name
        return float(np.maximum(np.abs(self._positions(state) - self.centres) - 80.0, 0.0).max())

    def sampleGoal(self, state):  # noqa: N802 - OMPL's name
        p = self.centres + self.rng.uniform(-60.0, 60.0, self.centres.shape)
        array_to_state(np.column_stack([p, np.zeros(len(p))]).reshape(-1), state)

    def maxSampleCount(self):  # noqa: N802 - OMPL's name
        return 50


def test_tree_planner_reaches_a_users_goal_region():
    problem = make_problem(load_scenario("thesis"))
    goal = _Box(problem.si, [[3600.0, 0.0], [3600.0, 300.0]], seed=2)
    problem.setup.setGoal(goal)
    problem.setup.setPlanner(_make("rrt", problem, max_iterations=3000))
    problem.setup.solve(BACKSTOP)
    assert problem.setup.haveExactSolutionPath()
    path = problem.setup.getSolutionPath()
    assert goal.isSatisfied(path.getState(path.getStateCount() - 1))
    del goal
    problem.release()


class _Unsampleable(ob.Goal):
    def isSatisfied(self, state):  # noqa: N802 - OMPL's name
        return False


@pytest.mark.parametrize("planner", list(TREE))
def test_a_goal_the_tree_cannot_use_is_a_status_and_one_message(planner, capfd):
    problem = make_problem(load_scenario("thesis"))
    goal = _Unsampleable(problem.si)
    problem.setup.setGoal(goal)
    problem.setup.setPlanner(_make(planner, problem))
    status = problem.setup.solve(BACKSTOP)
    assert status == ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE
    ours = [line for line in capfd.readouterr().err.splitlines() if f"{planner}:" in line]
    assert ours == [
        f"Error:   {planner}: expected a goal to steer to (an ob.GoalSampleableRegion), "
        "got _Unsampleable, which cannot be sampled"
    ]
    del goal
    problem.release()


# ---------------------------------------------------------------- unreachable, invalid


def _unreachable():
    sc = replace(load_scenario("thesis"), horizon=100.0)  # 4000 m need 131.7 s
    return capped(sc, **{name: 50 for name in TREE}, **{"ompl-rrtstar": 100})


@pytest.mark.parametrize("planner", list(BASELINES))
def test_unreachable_goal_is_not_solved(planner):
    result = registry.get(planner)(_unreachable(), seed=1, time_limit=BACKSTOP)
    assert not result.solved


@pytest.mark.parametrize("planner", list(TREE))
def test_tree_planners_add_no_node_that_cannot_make_the_deadline(planner):
    result = registry.get(planner)(_unreachable(), seed=1, time_limit=BACKSTOP)
    assert not result.solved and result.trajectory is None
    assert result.info["solutions"] == 0


def _toml(tmp_path, text):
    base = Path(OBSTACLES).read_text()
    path = tmp_path / "case.toml"
    path.write_text(text(base))
    return str(path)


def test_cli_unreachable_exits_1_with_no_plan_message(tmp_path, capsys):
    # 132 s is enough for the straight line (131.7 s; a shorter horizon is refused up
    # front, exit 2), not for the way around the obstacle: found out only by searching.
    path = _toml(
        tmp_path,
        lambda s: (
            s.replace("horizon = 150.0", "horizon = 132.0")
            + "\n[planners.rrt-cost]\nmax_iterations = 30\n"
        ),
    )
    argv = ["--scenario", path, "--planner", "rrt-cost", "--time-limit", str(BACKSTOP)]
    code = cli.main([*argv, "--out", str(tmp_path / "out"), "--quiet", "--no-plots"])
    assert code == 1
    assert "rrt-cost found no path to the goals within" in capsys.readouterr().err


def test_cli_start_inside_an_obstacle_exits_2_before_planning(tmp_path, capsys):
    path = _toml(
        tmp_path, lambda s: s.replace("start = [0.0, 0.0, 0.0]", "start = [1400.0, 0.0, 0.0]")
    )
    code = cli.main(["--scenario", path, "--planner", "rrt-cost", "--quiet", "--no-plots"])
    assert code == 2
    assert "vehicles[0].start: (1400, 0) is inside obstacles[0]" in capsys.readouterr().err


def test_cli_bad_planner_parameters_exit_2(tmp_path, capsys):
    path = _toml(tmp_path, lambda s: s + '\n[planners.rrt-cost]\nspread = "wide"\n')
    code = cli.main(["--scenario", path, "--planner", "rrt-cost", "--quiet", "--no-plots"])
    assert code == 2
    assert "planners.rrt-cost.spread: expected a number" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("planner", "table", "match"),
    [
        ("rrt-cost", {"candidats": 5}, r"planners\.rrt-cost\.candidats: unknown key"),
        ("rrt-cost", {"goal_bias": 2}, r"planners\.rrt-cost: expected goal_bias in \[0, 1\]"),
        (
            "ompl-rrt",
            {"max_iterations": "abc"},
            r"^preset:thesis: planners\.ompl-rrt\.max_iterations: "
            r"expected an integer, got str 'abc'$",
        ),
        ("ompl-rrtstar", {"range": 5.0}, r"planners\.ompl-rrtstar\.range: unknown key"),
    ],
)
def test_bad_planner_parameters_are_one_planning_error_line(planner, table, match):
    # Before: max_iterations = "abc" for an OMPL baseline was a ValueError traceback.
    sc = with_params(load_scenario("thesis"), **{planner: table})
    with pytest.raises(PlanningError, match=match):
        registry.get(planner)(sc, seed=1, time_limit=0.1)


def test_bad_cost_mode_is_refused():
    with pytest.raises(ValueError, match=r"expected cost_mode in \('rollout', "):
        TreeParams(cost_mode="bogus")
    sc = with_params(load_scenario("thesis"), **{"rrt-cost": {"cost_mode": "bogus"}})
    with pytest.raises(PlanningError, match=r"planners\.rrt-cost\.cost_mode: expected one of"):
        registry.get("rrt-cost")(sc, seed=1, time_limit=0.1)


# ---------------------------------------------------------------- the cost engine


def _solved(name, scenario, seed, **params):
    problem = make_problem(scenario)
    p = TREE[name](problem, name, seed=seed, params=TREE[name].Params(**params))
    problem.setup.setPlanner(p)
    problem.setup.solve(BACKSTOP)
    return problem, p


@pytest.mark.parametrize("scenario_name", ["thesis", OBSTACLES])
def test_cached_node_covariances_equal_a_full_rollout_along_the_path(scenario_name):
    sc = load_scenario(scenario_name)
    problem, planner = _solved("rrt-cost", sc, 3, max_iterations=400)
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
    np.testing.assert_allclose(library.predicted_final_error(traj, sc), expected, rtol=1e-12)
    del planner
    problem.release()


@pytest.mark.parametrize(
    ("scenario_name", "cost"),
    [
        ("thesis", {}),
        ("thesis", {"cost_reduce": "max"}),
        (OBSTACLES, {"cost": {"mode": "gramian", "measure": "inv_cond"}}),
        ("thesis", {"cost_mode": "gramian"}),
    ],
)
def test_the_goal_score_of_the_plan_is_its_cost_evaluated_on_the_trajectory(scenario_name, cost):
    # One objective: the tree's incremental goal score equals Cost.evaluate of the flown plan.
    sc = load_scenario(scenario_name)
    problem, planner = _solved("rrt-cost", sc, 3, max_iterations=150, **cost)
    best = planner.best_goal()
    assert best is not None
    score = planner.tree.goal_scores()[planner.tree.goal_nodes.index(best)]
    whole = planner.cost.evaluate(planner.result_trajectory())
    assert whole == pytest.approx(float(score), rel=1e-9, abs=1e-12)
    del planner
    problem.release()


def test_a_cost_without_the_incremental_form_is_refused_by_the_tree_in_one_line(monkeypatch):
    from planner.costs import base

    @dataclass(frozen=True)
    class WholeParams:
        weight: float = 1.0

    class Whole:
        """A cost of whole plans only: the arrival time of the last vehicle [s]."""

        Params = WholeParams
        unit, result_key = " s", None

        def __init__(self, scenario, weight):
            self.scenario, self.weight = scenario, weight

        @classmethod
        def from_params(cls, scenario, params):
            return cls(scenario, params.weight)

        def evaluate(self, trajectory):
            return self.weight * max(trajectory.arrival_time)

    monkeypatch.setattr(base, "_COSTS", dict(base._COSTS))
    base.register_cost("whole")(Whole)
    sc = with_params(load_scenario("thesis"), **{"rrt-cost": {"cost": {"mode": "whole"}}})
    with pytest.raises(ScenarioError, match=r"^preset:thesis: planners\.rrt-cost\.cost: the "
                       r"'whole' cost has no incremental form \(with_goals, "):  # fmt: skip
        _make("rrt-cost", problem := make_problem(sc))
    problem.release()


def test_straight_continuation_on_the_fine_clock_equals_the_rollout():
    sc = replace(load_scenario("thesis"), goal_tolerance=49.0)  # 3951 m: whole 3 m steps
    start = sc.start_state.reshape(2, 3)[:, :2]
    arrived = np.zeros((1, 2), dtype=bool)
    fine = RolloutCost(sc, to_go_step=sc.dt).to_go(start[None], np.zeros((1, 6, 6)), arrived)
    n = int(round((4000.0 - sc.goal_tolerance) / (sc.speed * sc.dt)))
    X = np.zeros((n + 1, 6))
    X[:, 0] = X[:, 3] = np.arange(n + 1) * sc.speed * sc.dt
    X[:, 4] = 300.0
    U = np.tile([sc.speed, 0.0, sc.speed, 0.0], (n, 1))
    P = covariance_rollout(X, U, np.zeros((6, 6)), filter_config(sc))
    np.testing.assert_allclose(fine[0], [P[0, 0] + P[1, 1], P[3, 3] + P[4, 4]], rtol=1e-9)
    coarse = RolloutCost(sc, to_go_step=2.0).to_go(start[None], np.zeros((1, 6, 6)), arrived)
    np.testing.assert_allclose(coarse, fine, rtol=0.03)
    assert not np.allclose(coarse, fine, rtol=1e-6)


def test_rrt_cost_picks_the_least_predicted_error_among_its_candidates():
    problem, planner = _solved("rrt-cost", load_scenario("thesis"), 8, max_iterations=1)
    targets, parents = planner.propose()
    edges = planner.tree.steer(parents, targets)
    assert len(edges) > 3
    score = planner.cost.candidate_scores(edges)
    (pick,) = planner.choose(planner.score(edges), edges.goal)
    assert score[pick] == score.min() and score.max() > score.min()
    del planner
    problem.release()


def test_tree_result_info_has_the_figure_edges_and_the_predicted_cost():
    sc = with_params(load_scenario("thesis"), **{"rrt-cost": {"max_iterations": 100}})
    seen = []
    result = registry.get("rrt-cost")(
        sc, seed=1, time_limit=BACKSTOP, progress=lambda f, m: seen.append((f, m))
    )
    info = result.info
    assert info["tree"].shape == (info["nodes"] - 1, 2, 2, 2)
    assert info["predicted_cost"] == pytest.approx(np.mean(info["predicted_final_rmse"]))
    assert seen and all(0.0 <= f <= 1.0 for f, _ in seen)


def test_sampled_cost_mode_agrees_with_the_rollout_on_average():
    sc = load_scenario("thesis")
    problem, planner = _solved("rrt-cost", sc, 2, max_iterations=20, cost_mode="sampled")
    tree = planner.tree
    # A node well into the flight, so that its covariance is not small.
    open_nodes = ~tree.arrived[: tree.n].any(axis=-1) & (tree.k[: tree.n] > 300)
    edges = None
    for node in np.flatnonzero(open_nodes):
        edges = tree.steer(np.full(3, node), planner.forward_targets(int(node), 3))
        if edges is not None:
            break
    assert edges is not None
    at = np.broadcast_to(edges.steps[:, None], (len(edges), 2))
    rng = np.random.default_rng(0)
    many = replace(planner.cost, sample_runs=2000)
    sampled = many.sampled_var(tree.cov[edges.parent], edges.positions, edges.moving, at, rng)
    predicted = np.stack(
        [edges.cov[:, 0, 0] + edges.cov[:, 1, 1], edges.cov[:, 3, 3] + edges.cov[:, 4, 4]], -1
    )
    # 2000 runs: the mean of a squared error has a few percent relative spread.
    np.testing.assert_allclose(sampled, predicted, rtol=0.12)
    final = planner.cost.final_var(edges, np.random.default_rng(1))
    assert np.all(np.isfinite(final)) and np.all(final > 0)
    del planner
    problem.release()


def test_gramian_mode_caches_the_observability_gramian_along_the_branch():
    from estimation.observability import cost_from_gramian, gramian_cost, observability_gramian

    sc = load_scenario("thesis")
    R = filter_config(sc).meas_cov
    problem, planner = _solved(
        "rrt-cost", sc, 3, max_iterations=300, cost_mode="gramian", gramian_measure="inv_cond"
    )
    best = planner.best_goal()
    assert best is not None
    traj = planner.result_trajectory()
    tree = planner.tree
    nodes = tree.branch(best)
    assert len(nodes) > 3 and tree.k[best] == traj.steps
    for node in nodes:
        k = tree.k[node]
        W = sc.dt * observability_gramian(traj.states[: k + 1], "range", meas_cov=R)
        np.testing.assert_allclose(tree.cost_state[node], W, rtol=1e-7, atol=1e-9)
    # the returned plan is the goal node with the least Gramian cost, and its cost is
    # the observability module's cost of the whole trajectory
    expected = gramian_cost(traj.states, traj.controls, sc.dt, meas_cov=R, mode="inv_cond")
    info = planner.result_info()
    assert info["gramian_cost"] == pytest.approx(float(expected), rel=1e-7)
    assert info["gramian_cost"] == pytest.approx(tree.goal_scores().min())
    # a goal-reaching candidate's score is the Gramian cost of its own path: steer
    # from the best branch's last open node to goal targets again
    last = nodes[-2]
    goal_edges = tree.steer(np.full(8, last), tree.goal.sample(np.random.default_rng(0), 8))
    assert goal_edges is not None and goal_edges.goal.any()
    score = tree.scores(goal_edges)
    assert np.all(score <= 0) and np.all(score >= -1)
    done = goal_edges.goal
    np.testing.assert_allclose(
        score[done], cost_from_gramian(goal_edges.cost_state[done], "inv_cond"), rtol=1e-12
    )
    del planner
    problem.release()


def test_gramian_cost_mode_plans_through_the_cli(tmp_path):
    sc = tmp_path / "gramian.toml"
    sc.write_text('[planners.rrt-cost]\ncost_mode = "gramian"\nmax_iterations = 150\n')
    out = tmp_path / "o"
    code = cli.main(
        ["--scenario", str(sc), "--planner", "rrt-cost", "--runs", "5", "--out", str(out),
         "--no-plots", "--quiet", "--time-limit", str(BACKSTOP)]
    )  # fmt: skip
    assert code == 0
    import json

    info = json.loads((out / "metrics.json").read_text())["plan_info"]
    assert info["gramian_cost"] < 0 and info["predicted_cost"] > 0
