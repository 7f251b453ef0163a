"""Planners against the hand-designed families: time, predicted error, Monte Carlo error.

For each scenario (default: the ``thesis`` preset and
``examples/scenarios/obstacles.toml``) and each planner, plans with ``--seeds``
seeds (the deterministic families once), then evaluates every plan with
``--runs`` Monte Carlo runs (noise seed = plan seed).  Reports per planner:

- plans solved (valid and arriving by the horizon) out of the seeds;
- median planning time (the anytime planners use the whole limit) and median
  time to the first feasible plan;
- median predicted final error (mean over vehicles of the EKF-rollout RMSE at
  arrival) and the median over plans of the Monte Carlo final-error mean and
  variance (averaged over the two vehicles), plus the best plan's;
- median arrival time of the later vehicle.

Usage::

    python examples/benchmark_planners.py [--seeds 10] [--time-limit 5] [--runs 1000]
        [--scenarios thesis examples/scenarios/obstacles.toml] [--planners ...] [--out DIR]

Writes ``DIR/benchmark_planners.json`` (every plan's metrics.json mapping,
:func:`planner.evaluation.metrics.plan_metrics`) and ``DIR/benchmark_planners.md``.
With ``--ompl-benchmark`` it also runs the OMPL-planner objects through
``ompl.tools.Benchmark`` (:func:`planner.app.benchmark.run_benchmark`, ``--seeds``
runs each) and writes OMPL's log ``DIR/ompl_<scenario>.log`` with the predicted
final error, arrival time and deadline of every run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from planner import registry
from planner.app.benchmark import benchmarkable, run_benchmark
from planner.evaluation.metrics import plan_metrics
from planner.evaluation.montecarlo import evaluate
from planner.problem.scenario import load_scenario
from planner.registry import PlanningError


def measure(scenario, planner: str, seed: int, time_limit: float, runs: int) -> dict:
    """Plan once and evaluate the plan: its metrics.json mapping, plus the first-plan time."""
    try:
        result = registry.get(planner)(scenario, seed=seed, time_limit=time_limit)
    except PlanningError as exc:
        return {"planner": planner, "scenario": scenario.name, "seed": seed, "solved": False,
                "error": str(exc)}  # fmt: skip
    evaluation = (
        evaluate(result.trajectory, scenario, runs=runs, seed=seed) if result.solved else None
    )
    row = plan_metrics(planner, scenario, seed, result, evaluation)
    row["first_solution_s"] = result.info.get("time_to_first_solution_s", result.planning_time_s)
    return row


def summarise(rows: list[dict]) -> dict:
    """Medians over one planner's plans on one scenario."""
    solved = [r for r in rows if r["solved"]]
    out: dict = {"solved": len(solved), "plans": len(rows)}
    times = [r["planning_time_s"] for r in rows if "planning_time_s" in r]
    if times:
        out["planning_time_s"] = float(np.median(times))
    if not solved:
        return out
    first = [r["first_solution_s"] for r in solved if r["first_solution_s"] is not None]
    pred = [float(np.mean(r["predicted_final_rmse"])) for r in solved]
    mean = [float(np.mean([f["mean"] for f in r["final_error"]])) for r in solved]
    var = [float(np.mean([f["var"] for f in r["final_error"]])) for r in solved]
    best = int(np.argmin(mean))
    out.update(
        first_solution_s=float(np.median(first)) if first else None,
        predicted=float(np.median(pred)),
        mc_mean=float(np.median(mean)),
        mc_var=float(np.median(var)),
        best_mc_mean=mean[best],
        best_mc_var=var[best],
        arrival_s=float(np.median([max(r["arrival_time_s"]) for r in solved])),
    )
    return out


def table(name: str, summary: dict[str, dict]) -> str:
    head = (
        f"### {name}\n\n| planner | solved | planning time [s] | first plan [s] | "
        "predicted [m] | MC mean ± var [m, m²] | best plan MC mean ± var | arrival [s] |\n"
        "|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for planner, s in summary.items():
        if not s["solved"]:
            t = s.get("planning_time_s")
            took = "cannot plan" if t is None else f"{t:.2f}"
            lines.append(f"| {planner} | 0/{s['plans']} | {took} | – | – | – | – | – |")
            continue
        first = "–" if s["first_solution_s"] is None else f"{s['first_solution_s']:.2f}"
        lines.append(
            f"| {planner} | {s['solved']}/{s['plans']} | {s['planning_time_s']:.2f} | {first} | "
            f"{s['predicted']:.2f} | {s['mc_mean']:.2f} ± {s['mc_var']:.1f} | "
            f"{s['best_mc_mean']:.2f} ± {s['best_mc_var']:.1f} | {s['arrival_s']:.1f} |"
        )
    return head + "\n".join(lines) + "\n"


def ompl_table(scenario, args, planners: list[str]) -> str:
    """Run ``ompl.tools.Benchmark`` and summarise its runs (medians over runs)."""
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / f"ompl_{scenario.name}.log"
    runs = run_benchmark(scenario, planners, time_limit=args.time_limit, runs=args.seeds, log=log)
    lines = [
        f"#### ompl.tools.Benchmark on {scenario.name} ({args.seeds} runs, log `{log.name}`)\n",
        "| planner | solved | deadline met | time [s] | predicted [m] | arrival [s] |",
        "|---|---|---|---|---|---|",
    ]
    for name, rows in runs.items():
        ok = [r for r in rows if r["deadline met BOOLEAN"]]
        pred = np.median([r["predicted final error REAL"] for r in ok]) if ok else np.nan
        arr = np.median([r["arrival time REAL"] for r in ok]) if ok else np.nan
        lines.append(
            f"| {name} | {sum(r['solved BOOLEAN'] for r in rows)}/{len(rows)} | "
            f"{len(ok)}/{len(rows)} | {np.median([r['time REAL'] for r in rows]):.2f} | "
            f"{pred:.2f} | {arr:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--time-limit", type=float, default=5.0)
    p.add_argument("--runs", type=int, default=1000)
    p.add_argument(
        "--scenarios", nargs="+", default=["thesis", "examples/scenarios/obstacles.toml"]
    )
    p.add_argument("--planners", nargs="+", default=None, help="default: every registered one")
    p.add_argument("--out", type=Path, default=Path("examples/output"))
    p.add_argument("--ompl-benchmark", action="store_true", help="also run ompl.tools.Benchmark")
    args = p.parse_args(argv)
    planners = args.planners or registry.names()
    rows: list[dict] = []
    report = [
        f"Planners vs families: {args.seeds} seeds, {args.time_limit:g} s limit, "
        f"{args.runs} Monte Carlo runs per plan.\n"
    ]
    for spec in args.scenarios:
        scenario = load_scenario(spec)
        registry.check_tables(scenario)
        summary = {}
        for planner in planners:
            # The families (no OMPL factory) are deterministic: one plan.
            seeds = [1] if registry.entry(planner).factory is None else range(1, args.seeds + 1)
            mine = [measure(scenario, planner, s, args.time_limit, args.runs) for s in seeds]
            rows += mine
            summary[planner] = summarise(mine)
            print(f"{scenario.name} {planner}: {summary[planner]}", file=sys.stderr, flush=True)
        report.append(table(scenario.name, summary))
        if args.ompl_benchmark:
            ompl = [p for p in planners if p in benchmarkable()]
            report.append(ompl_table(scenario, args, ompl))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "benchmark_planners.json").write_text(json.dumps(rows, indent=1))
    (args.out / "benchmark_planners.md").write_text("\n".join(report))
    print("\n".join(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
