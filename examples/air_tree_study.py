"""rrt-cost (and rrt-cost + refine) on the airplane pair against the families, by Monte Carlo.

On ``examples/scenarios/air_pair.toml`` (range only, starts known), ``rrt-cost``
plans with each seed ``1..--seeds``, bounded by ``--iterations`` (so a plan does
not depend on the machine's speed).  ``rrt-cost + refine`` is the default
pipeline of ``plan.py`` (:func:`planner.pipeline.plan`: the same search, then the
refiner on its plan, its next-best branches and the straight lines), its
refinement bounded by ``--refine-iterations`` gradient evaluations (and a
backstop clock only a hung search reaches), so it too is reproducible.
Each plan is checked sample by sample (turn rate, climb rate, 3-D separation,
altitude band, goal spheres) and scored by the Monte Carlo evaluator of
``plan.py`` (``--runs`` runs, seed 1).  The families (straight, sine-outphase,
sine-diff; level, and with vertical sinusoids of ``--amp`` m) are scored the same
way.  The team's score is the mean over the vehicles of their mean final 3-D
error.  The time to the first plan is the search's own
``time_to_first_solution_s`` (from the start of the search), per seed; its median
is reported.  Timings depend on the machine and its load.

Usage::

    python examples/air_tree_study.py [--runs 1000] [--seeds 5] [--iterations 300]
        [--refine-iterations 60] [--amp 40] [--out DIR] [--docs]

Writes ``DIR/air_tree_study.json`` and ``DIR/air_tree_study.md``; with ``--docs``
also ``docs/results/air_tree.md``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np

from planner import registry
from planner.app.scripts import OneLineParser, exit_code, positive_int
from planner.evaluation.montecarlo import evaluate
from planner.families import VerticalParams, make_family
from planner.pipeline import plan as pipeline_plan
from planner.problem.scenario import load_scenario
from planner.refine import RefineParams

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "scenarios" / "air_pair.toml"
FAMILIES = ("straight", "sine-outphase", "sine-diff")
BACKSTOP = 600.0  # [s] wall-clock limit that only a hung search reaches


def checked(traj, scenario, label: str):
    problems = traj.violations(scenario) + traj.goal_misses(scenario)
    if problems:
        raise SystemExit(f"error: {label}: {'; '.join(problems)}")
    return traj


def score(traj, scenario, runs: int) -> dict:
    ev = evaluate(traj, scenario, runs=runs, seed=1)
    per = [e["mean"] for e in ev.metrics["final_error"]]
    return {"final_error_mean_m": per, "team_mean_m": float(np.mean(per)),
            "predicted_rmse_m": ev.metrics["predicted_final_rmse"]}  # fmt: skip


def family_rows(sc, runs: int, amp: float) -> list[dict]:
    rows = []
    for family in FAMILIES:
        for vertical in (0.0, amp):
            vp = VerticalParams((vertical,) * sc.n_vehicles) if vertical else None
            traj, _ = make_family(family, sc, vertical=vp)
            label = family + (f" + vertical sine {vertical:g} m" if vertical else " (level)")
            rows.append({"plan": label, **score(checked(traj, sc, label), sc, runs)})
            print(f"{label:38s} {rows[-1]['team_mean_m']:.3f} m", flush=True)
    return rows


def tree_rows(sc, runs: int, seeds: int, iterations: int) -> list[dict]:
    sc = dataclasses.replace(sc, planners={"rrt-cost": {"max_iterations": iterations}})
    plan = registry.get("rrt-cost")
    rows = []
    for seed in range(1, seeds + 1):
        t0 = time.perf_counter()
        result = plan(sc, seed=seed, time_limit=BACKSTOP)
        wall = time.perf_counter() - t0
        if result.trajectory is None:
            rows.append({"plan": f"rrt-cost seed {seed}", "solved": False, "planning_s": wall})
            continue
        traj = checked(result.trajectory, sc, f"rrt-cost seed {seed}")
        rows.append({"plan": f"rrt-cost seed {seed}", "solved": True, "planning_s": wall,
                     "first_plan_s": result.info["time_to_first_solution_s"],
                     "iterations": result.info["iterations"], **score(traj, sc, runs)})  # fmt: skip
        print(f"rrt-cost seed {seed:<3d} {rows[-1]['team_mean_m']:.3f} m, first plan "
              f"{rows[-1]['first_plan_s']:.3f} s, {wall:.1f} s", flush=True)  # fmt: skip
    return rows


def refine_rows(sc, runs: int, seeds: int, iterations: int, refine_iterations: int) -> list[dict]:
    """``rrt-cost + refine`` (the default pipeline), per seed, bounded by iterations."""
    sc = dataclasses.replace(sc, planners={"rrt-cost": {"max_iterations": iterations}})
    params = RefineParams(max_iterations=refine_iterations)
    rows = []
    for seed in range(1, seeds + 1):
        t0 = time.perf_counter()
        result = pipeline_plan("rrt-cost", sc, seed=seed, time_limit=BACKSTOP, params=params)
        wall = time.perf_counter() - t0
        label = f"rrt-cost + refine seed {seed}"
        if not result.solved or result.trajectory is None:
            rows.append({"plan": label, "solved": False, "planning_s": wall})
            continue
        traj = checked(result.trajectory, sc, label)
        info = result.info["refine"]
        rows.append({"plan": label, "solved": True, "planning_s": wall,
                     "refined": "skipped" not in info,
                     "start_planner": info.get("start_planner"),
                     "refine_iterations": info.get("iterations"),
                     "predicted_before_m": info.get("initial_cost"),
                     "predicted_after_m": info.get("cost"), **score(traj, sc, runs)})  # fmt: skip
        print(f"{label:26s} {rows[-1]['team_mean_m']:.3f} m (from {info.get('start_planner')}, "
              f"{wall:.1f} s)", flush=True)  # fmt: skip
    return rows


def markdown(data: dict) -> str:
    a = data["args"]
    fam, tree = data["families"], [r for r in data["rrt_cost"] if r["solved"]]
    refined = [r for r in data["rrt_cost_refine"] if r["solved"]]
    best = min(fam, key=lambda r: r["team_mean_m"])
    first = [r["first_plan_s"] for r in tree]
    lines = [
        "# rrt-cost on the airplane pair",
        "",
        "Written by `python examples/air_tree_study.py "
        f"--runs {a['runs']} --seeds {a['seeds']} --iterations {a['iterations']} "
        f"--refine-iterations {a['refine_iterations']} "
        f"--amp {a['amp']:g} --docs` on `examples/scenarios/air_pair.toml` (range only, "
        "starts known). Mean final 3-D error of each vehicle over the Monte Carlo runs "
        "(seed 1), and the team's mean over the vehicles. `rrt-cost` is bounded by "
        "iterations; `rrt-cost + refine` is the default pipeline of `plan.py` (the same "
        "search, then the refiner, lateral and vertical bumps, on its plans and the "
        f"straight lines), its refinement bounded by {a['refine_iterations']} gradient "
        "evaluations. Every plan is checked sample by sample (turn rate, climb rate, 3-D "
        "separation, altitude band, goal spheres) before it is scored.",
        "",
        "| plan | vehicle 1 [m] | vehicle 2 [m] | team [m] |",
        "|---|---|---|---|",
    ]
    for r in fam + tree + refined:
        e = r["final_error_mean_m"]
        lines.append(f"| {r['plan']} | {e[0]:.3f} | {e[1]:.3f} | {r['team_mean_m']:.3f} |")
    tm = [r["team_mean_m"] for r in tree]
    lines += [
        "",
        f"Best family: {best['plan']}, {best['team_mean_m']:.3f} m. rrt-cost: "
        f"{len(tree)} of {len(data['rrt_cost'])} seeds solved, team mean "
        f"{np.mean(tm):.3f} m (range {min(tm):.3f}–{max(tm):.3f} m); "
        f"{sum(t < best['team_mean_m'] for t in tm)} of {len(tm)} seeds beat the best family.",
        "",
    ]
    if refined:
        rm = [r["team_mean_m"] for r in refined]
        starts = sorted({str(r["start_planner"]) for r in refined})
        lines += [
            f"rrt-cost + refine: {len(refined)} of {len(data['rrt_cost_refine'])} seeds solved, "
            f"team mean {np.mean(rm):.3f} m (range {min(rm):.3f}–{max(rm):.3f} m); "
            f"{sum(t < best['team_mean_m'] for t in rm)} of {len(rm)} seeds beat the best "
            f"family, by {100 * (1 - np.mean(rm) / best['team_mean_m']):.1f} % on the mean. "
            f"The best refinement started from: {', '.join(starts)}.",
            "",
        ]
    lines += [
        f"Time to the first plan (the search's own clock): median {np.median(first):.3f} s, "
        f"range {min(first):.3f}–{max(first):.3f} s over {len(first)} seeds, on "
        f"{data['cpus']} cores shared with other jobs (load average {data['load']:.1f} "
        "at the start): the machine's speed and load set these times.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    def body() -> int:
        parser = OneLineParser(description=__doc__.split("\n")[0])
        parser.add_argument("--runs", type=positive_int, default=1000)
        parser.add_argument("--seeds", type=positive_int, default=5)
        parser.add_argument("--iterations", type=positive_int, default=300)
        parser.add_argument("--refine-iterations", type=positive_int, default=60)
        parser.add_argument("--amp", type=float, default=40.0, help="vertical A_z [m]")
        parser.add_argument("--out", type=Path, default=Path("air_tree_study"))
        parser.add_argument("--docs", action="store_true", help="also write the docs page")
        args = parser.parse_args(argv)
        sc = load_scenario(str(SCENARIO))
        data = {
            "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
            "cpus": os.cpu_count(),
            "load": os.getloadavg()[0],
            "families": family_rows(sc, args.runs, args.amp),
            "rrt_cost": tree_rows(sc, args.runs, args.seeds, args.iterations),
            "rrt_cost_refine": refine_rows(
                sc, args.runs, args.seeds, args.iterations, args.refine_iterations
            ),
        }
        text = markdown(data)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "air_tree_study.json").write_text(json.dumps(data, indent=1))
        (args.out / "air_tree_study.md").write_text(text)
        if args.docs:
            (ROOT / "docs" / "results" / "air_tree.md").write_text(text)
        print(text)
        return 0

    return exit_code(body)


if __name__ == "__main__":
    raise SystemExit(main())
