"""coopnav as a library: OMPL's RRT* and BIT* under a user's constraint, scored by coopnav.

A user takes coopnav's OMPL problem for a scenario (``planner.make_problem``),
adds a constraint of their own to the ``SimpleSetup``'s state validity checker
(vehicle 1 stays below y = 150 m), and plans with two of OMPL's planners and,
for comparison, with coopnav's ``rrt-cost`` (``planner.make_planner``), which
honours the same checker.  coopnav then scores each path: the EKF's predicted
final error (``planner.predicted_final_error``) and a Monte Carlo evaluation
(``planner.evaluate``) of the trajectory flown at speed
(``planner.solution_trajectory``).

Usage::

    python examples/library_use.py [--scenario thesis] [--time-limit 4] [--iterations 0]
        [--runs 500] [--seed 1]

Takes about 15 s with the defaults.  BIT* warns that the objective has no
cost-to-go heuristic: the problem's objective is the joint path length wrapped so
that OMPL's informed planners can sample it (see
:func:`planner.space.setup.path_length_objective`).
"""

from __future__ import annotations

import argparse
import gc

from ompl import geometric as og

import planner
from planner.app.scripts import OneLineParser, exit_code, positive_float, positive_int
from planner.ompl_baselines import seed_ompl, termination
from planner.registry import checked_result

#: The user's constraint: vehicle 1 stays below this y [m].
Y_MAX = 150.0


def below(problem, y_max: float):
    """The user's validity checker: coopnav's free space, and vehicle 1 below ``y_max``."""
    ours = problem.checker

    def valid(state) -> bool:
        return ours.isValid(state) and state[0].getY() < y_max

    return valid


def run(name: str, scenario, args: argparse.Namespace) -> dict:
    """Plan with ``name`` under the user's constraint and score the flown path."""
    problem = planner.make_problem(scenario, seed=args.seed)
    problem.setup.setStateValidityChecker(below(problem, Y_MAX))
    if name == "rrt-cost":
        solver = planner.make_planner(name, problem, seed=args.seed, max_iterations=100)
    else:
        solver = getattr(og, name)(problem.si)
    problem.setup.setPlanner(solver)
    problem.setup.solve(termination(args.time_limit, args.iterations))
    trajectory = planner.solution_trajectory(problem)
    row: dict = {"planner": name, "found": trajectory is not None}
    if trajectory is not None:
        row["vehicle 1 max y [m]"] = float(trajectory.states[:, 1].max())
        row["arrival [s]"] = max(trajectory.arrival_time)
        verdict = checked_result(trajectory, scenario, 0.0, {})
        row["valid and in time"] = verdict.solved
        row["problems"] = "; ".join(verdict.info.get("violations", [])) or "none"
        row["predicted [m]"] = planner.predicted_final_error(trajectory, scenario).tolist()
        metrics = planner.evaluate(trajectory, scenario, runs=args.runs, seed=args.seed).metrics
        row["Monte Carlo mean [m]"] = [e["mean"] for e in metrics["final_error"]]
    del solver
    problem.release()
    gc.collect()
    return row


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and print one row per planner."""
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="thesis")
    p.add_argument("--time-limit", type=positive_float, default=4.0, help="per planner [s]")
    p.add_argument("--iterations", type=int, default=0, help="also stop after this many (0: off)")
    p.add_argument("--runs", type=positive_int, default=500, help="Monte Carlo runs")
    p.add_argument("--seed", type=positive_int, default=1)
    args = p.parse_args(argv)
    seed_ompl(args.seed)  # before any OMPL object: OMPL's planners become reproducible
    scenario = planner.load_scenario(args.scenario)
    rows = [run(name, scenario, args) for name in ("RRTstar", "BITstar", "rrt-cost")]
    for row in rows:
        print(", ".join(f"{k}: {_fmt(v)}" for k, v in row.items()), flush=True)
    return 0


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.2f}"
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.2f}" for v in value) + "]"
    return str(value)


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
