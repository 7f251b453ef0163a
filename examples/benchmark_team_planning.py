"""rrt-cost for teams of N vehicles: time to a first plan and the plan's predicted final error.

A parallel formation of N vehicles, ``--gap`` metres apart, flies 4 km along x
(the thesis preset with its vehicles replaced; every pair measures range).  For
each N and seed, ``rrt-cost`` searches until its first goal-reaching plan, then
continues the same tree for ``--iterations`` more iterations.  Reported: the
wall-clock time and the iterations to the first plan, and the predicted final
error (the EKF's position RMSE at each vehicle's arrival, mean over the vehicles,
the cost the planner minimises) of the first plan and of the best plan at the end.

    python examples/benchmark_team_planning.py --sizes 2 3 4 --seeds 1 2 3
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

import numpy as np
from ompl import base as ob

import planner
from planner.app.scripts import OneLineParser, exit_code, positive_float, positive_int
from planner.problem.scenario import Vehicle


def formation(n: int, gap: float):
    """The thesis preset with ``n`` vehicles side by side, ``gap`` metres apart."""
    vehicles = tuple(Vehicle((0.0, gap * i, 0.0), (4000.0, gap * i)) for i in range(n))
    return replace(planner.load_scenario("thesis"), vehicles=vehicles)


def run(n: int, seed: int, gap: float, iterations: int, time_limit: float) -> dict:
    """First plan and best plan of ``rrt-cost`` for ``n`` vehicles with ``seed``."""
    sc = formation(n, gap)
    problem = planner.make_problem(sc, seed=seed)
    p = planner.make_planner("rrt-cost", problem, seed=seed, max_iterations=iterations)
    problem.setup.setPlanner(p)
    tree = p.tree
    has_plan = ob.PlannerTerminationCondition(lambda: bool(tree.n and tree.goal_nodes))
    t0 = time.perf_counter()
    problem.setup.solve(
        ob.plannerOrTerminationCondition(ob.timedPlannerTerminationCondition(time_limit), has_plan)
    )
    first_s = time.perf_counter() - t0
    row = {"n": n, "seed": seed, "first_plan": bool(tree.goal_nodes)}
    if row["first_plan"]:
        info = p.result_info()
        row |= {
            "first_s": first_s,
            "first_iterations": info["iterations"],
            "first_error_m": float(np.mean(info["predicted_final_rmse"])),
        }
        problem.setup.solve(time_limit)  # continues the tree: max_iterations more
        info = p.result_info()
        row |= {
            "total_s": time.perf_counter() - t0,
            "iterations": info["iterations"],
            "best_error_m": float(np.mean(info["predicted_final_rmse"])),
            "best_per_vehicle_m": info["predicted_final_rmse"],
        }
    del p
    problem.release()
    return row


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print one line per run and a summary per team size."""
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=positive_int, nargs="+", default=[2, 3, 4])
    ap.add_argument("--seeds", type=positive_int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--gap", type=positive_float, default=300.0, help="formation spacing [m]")
    ap.add_argument("--iterations", type=positive_int, default=300, help="after the first plan")
    ap.add_argument("--time-limit", type=positive_float, default=60.0, help="per solve [s]")
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args(argv)
    from estimation import montecarlo

    montecarlo.warm_up()  # not timed: the kernel compiles once per installation
    rows = []
    for n in args.sizes:
        for seed in args.seeds:
            row = run(n, seed, args.gap, args.iterations, args.time_limit)
            rows.append(row)
            print(json.dumps(row), flush=True)
    print(
        f"\n{'N':>2} {'first plan [s]':>15} {'iterations':>10} {'first error [m]':>16} "
        f"{'best error [m]':>15} {'total [s]':>9}"
    )
    for n in args.sizes:
        ok = [r for r in rows if r["n"] == n and r["first_plan"]]
        if not ok:
            print(f"{n:>2}  no first plan within {args.time_limit:g} s")
            continue

        def mean(key, runs=ok):
            return float(np.mean([r[key] for r in runs]))

        print(
            f"{n:>2} {mean('first_s'):>15.2f} {mean('first_iterations'):>10.0f} "
            f"{mean('first_error_m'):>16.2f} {mean('best_error_m'):>15.2f} {mean('total_s'):>9.2f}"
            f"   ({len(ok)}/{len(args.seeds)} seeds)"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
