"""The public library API (``planner.*``) and OMPL's own planners on our problem.

Every search is bounded by iterations (an iteration-counting termination
condition); the wall-clock limits are generous backstops.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ompl import base as ob
from ompl import geometric as og

import planner
from planner import registry
from planner.ompl_baselines import termination
from planner.problem.scenario import ScenarioError, load_scenario

pytestmark = [pytest.mark.slow, pytest.mark.ompl]

ROOT = Path(__file__).resolve().parents[2]
BACKSTOP = 120.0  # [s]
OMPL_PLANNERS = [n for n in registry.names() if registry.entry(n).factory is not None]


def _below(problem, y_max):
    ours = problem.checker

    def valid(state):
        return ours.isValid(state) and state[0].getY() < y_max

    return valid


def test_importing_planner_loads_neither_ompl_nor_the_filter():
    heavy = "('ompl', 'numba', 'estimation')"
    code = f"import sys, planner; print(sorted(m for m in {heavy} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    assert set(planner.__all__) == {
        "load_scenario", "make_problem", "make_planner", "solution_trajectory",
        "predicted_final_error", "evaluate",
    }  # fmt: skip


@pytest.mark.parametrize("name", OMPL_PLANNERS)
def test_make_planner_gives_an_ompl_planner_for_every_registered_one(name):
    problem = planner.make_problem(load_scenario("thesis"))
    p = planner.make_planner(name, problem, seed=2)
    assert isinstance(p, ob.Planner) and p.getName() == name
    del p
    problem.release()


def test_make_planner_refuses_bad_names_and_parameters():
    problem = planner.make_problem(load_scenario("thesis"))
    with pytest.raises(KeyError, match=r"unknown planner 'rrt-cots' \(known: .*rrt-cost"):
        planner.make_planner("rrt-cots", problem)
    with pytest.raises(ValueError, match=r"sine-diff designs a trajectory, it is not an OMPL"):
        planner.make_planner("sine-diff", problem)
    with pytest.raises(ScenarioError, match=r"^make_planner: rrt-cost\.candidats: unknown key"):
        planner.make_planner("rrt-cost", problem, candidats=3)
    with pytest.raises(ScenarioError, match=r"rrt-cost\.candidates: expected an integer"):
        planner.make_planner("rrt-cost", problem, candidates="many")
    with pytest.raises(ScenarioError, match=r"expected max_iterations ≥ 0"):
        planner.make_planner("ompl-rrt", problem, max_iterations=-1)
    with pytest.raises(ScenarioError, match=r"^make_planner: rrt-cost\.cost\.measure: unknown key"):
        planner.make_planner("rrt-cost", problem, cost={"mode": "sampled", "measure": "x"})
    with pytest.raises(ScenarioError, match=r"^make_planner: rrt\.candidates: unknown key"):
        planner.make_planner("rrt", problem, candidates=3)  # rrt draws no candidates
    problem.release()


def test_make_planner_takes_the_cost_table():
    problem = planner.make_problem(load_scenario("thesis"))
    p = planner.make_planner("rrt-cost", problem, cost={"mode": "gramian", "measure": "inv_cond"})
    assert p.cost.name == "gramian" and p.cost.gramian_measure == "inv_cond"
    del p
    problem.release()


def test_solution_trajectory_is_none_before_a_solution():
    problem = planner.make_problem(load_scenario("thesis"))
    assert planner.solution_trajectory(problem) is None
    problem.release()


@pytest.mark.parametrize(("name", "iterations"), [("RRTstar", 1000), ("BITstar", 300)])
def test_ompl_planners_under_a_users_constraint_scored_by_coopnav(name, iterations):
    sc = load_scenario("thesis")
    problem = planner.make_problem(sc)
    problem.setup.setStateValidityChecker(_below(problem, 150.0))
    p = getattr(og, name)(problem.si)
    problem.setup.setPlanner(p)
    problem.setup.solve(termination(BACKSTOP, iterations))
    assert problem.setup.haveExactSolutionPath()
    states = problem.path_array(problem.setup.getSolutionPath())
    assert states[:, 1].max() < 150.0
    trajectory = planner.solution_trajectory(problem)
    assert trajectory.planner == p.getName()
    np.testing.assert_allclose(trajectory.states[0, [0, 1, 3, 4]], sc.start_state[[0, 1, 3, 4]])
    predicted = planner.predicted_final_error(trajectory, sc)
    assert predicted.shape == (2,) and np.all(predicted > 0)
    metrics = planner.evaluate(trajectory, sc, runs=20, seed=1).metrics
    np.testing.assert_allclose(metrics["predicted_final_rmse"], predicted, rtol=1e-12)
    assert len(metrics["final_error"]) == 2
    del p
    problem.release()


_OMPL_CHILD = """
import sys, time
from ompl import geometric as og
import planner
from planner.problem.scenario import load_scenario
problem = planner.make_problem(load_scenario("thesis"))
p = getattr(og, sys.argv[1])(problem.si)
problem.setup.setPlanner(p)
limit = float(sys.argv[2])
t0 = time.perf_counter()
problem.setup.solve(limit)
if sys.argv[3] == "until-solved":
    # Optimizing planners report their path only when solve returns, so an
    # exact-solution condition cannot stop them: solve again (each call continues
    # the search) until a solution, with the whole run bounded by a backstop.
    while not problem.setup.haveExactSolutionPath() and time.perf_counter() - t0 < 60.0:
        problem.setup.solve(limit)
print(time.perf_counter() - t0, problem.setup.haveExactSolutionPath())
del p
problem.release()
"""


@pytest.mark.parametrize("name", ["BITstar", "AORRTC", "RRTstar", "InformedRRTstar", "RRTConnect"])
def test_ompl_planners_run_on_our_problem_within_their_time_limit(name):
    # Before: maxSampleCount() was 2**31 - 1, and BIT* drew goal samples for ever
    # (10 min on a 1 s limit, 14 GB); with OMPL's path-length objective it (and
    # AORRTC) could not sample our compound space at all.  A subprocess, so that a
    # hang is a timeout, not a stuck suite.
    def child(limit: float, mode: str) -> tuple[float, str]:
        out = subprocess.run(
            [sys.executable, "-c", _OMPL_CHILD, name, str(limit), mode],
            capture_output=True,
            text=True,
            check=True,
            timeout=BACKSTOP,
        )
        elapsed, solved = out.stdout.split()
        return float(elapsed), solved

    # It stops at its limit (whether it has solved by then depends on the machine) ...
    elapsed, _ = child(1.0, "timed")
    assert elapsed < 1.0 + 3.0  # the limit, with slack for a busy machine
    # ... and it can sample our space and goal: it solves, given time (a backstop only).
    _, solved = child(1.0, "until-solved")
    assert solved == "True"


def test_our_planner_through_the_api_respects_the_users_constraint():
    sc = load_scenario("thesis")
    problem = planner.make_problem(sc)
    problem.setup.setStateValidityChecker(_below(problem, 150.0))
    p = planner.make_planner("rrt", problem, seed=1, max_iterations=5000)
    problem.setup.setPlanner(p)
    problem.setup.solve(BACKSTOP)
    trajectory = planner.solution_trajectory(problem)
    assert trajectory.planner == "rrt"
    assert trajectory.states[:, 1].max() < 150.0
    np.testing.assert_array_equal(trajectory.states, p.result_trajectory().states)
    del p
    problem.release()


def test_the_library_example_runs_on_a_small_budget():
    example = ROOT / "examples" / "library_use.py"
    args = ["--time-limit", str(BACKSTOP), "--iterations", "150", "--runs", "20"]
    out = subprocess.run(
        [sys.executable, str(example), *args],
        capture_output=True,
        text=True,
        check=True,
        timeout=3 * BACKSTOP,
    )
    rows = [line for line in out.stdout.splitlines() if line.startswith("planner: ")]
    assert [r.split(",")[0] for r in rows] == [
        "planner: RRTstar", "planner: BITstar", "planner: rrt-cost"
    ]  # fmt: skip
    for row in rows:
        assert "found: True" in row
        y = float(row.split("vehicle 1 max y [m]: ")[1].split(",")[0])
        assert y < 150.0 + 1.0  # flown between OMPL's checked states: within a metre
