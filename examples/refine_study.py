"""rrt-cost with and without refinement against a reference plan: the refinement targets.

For each seed of ``--seeds`` (default 1 … 10), plans the scenario with
``planner.pipeline.plan("rrt-cost", …, time_limit=T, refine=True)`` and, for
comparison, unrefined ``rrt-cost`` at the same ``T`` (``--time-limit``).  Every
plan is scored by

- its predicted final error J [m], :func:`planner.refine.plan_cost`: the mean over
  the vehicles of the EKF-rollout position RMSE at arrival,
  ``J = (1/N) Σ_i √var_i(arrival_i)``;
- its Monte Carlo final error: :func:`planner.evaluate` with ``--runs`` runs and
  noise seed = plan seed, the team mean over vehicles of ``final_error[i]["mean"]``
  and of ``final_error[i]["rmse"]`` [m].

The reference is trajopt's plan: ``--reference FILE`` (a ``trajectory.json``, e.g.
``python plan.py --planner trajopt --time-limit 300 --out DIR``) or
``--trajopt-time S`` to run ``trajopt`` here (seed 1, unrefined pipeline).  Its
J_ref and Monte Carlo mean (noise seed 1) are reported, and each refined plan's
gap ``100 (J − J_ref) / J_ref`` [%].  The targets: the median refined J within
5 % of J_ref, the worst within 15 % (a seed without a plan counts as infinitely
far).

Usage::

    python examples/refine_study.py [--scenario thesis] [--seeds 1 2 … 10]
        [--time-limit 5] [--runs 1000] [--reference FILE | --trajopt-time S]
        [--out out/refine_study] [--quiet]

With the defaults it takes about 2 minutes plus the trajopt run.  Writes, as one set
swapped in at the end (:class:`planner.app.output.OutputSet`: an error or Ctrl-C
leaves ``--out`` as it was), ``study.json`` (every plan's figures, the reference,
the summary), ``study.md`` (the table printed on stdout) and, with a reference,
its plan as ``trajectory.json`` (usable as the next run's ``--reference``).
Bad input is one ``error:`` line and exit status 2; trajopt without a plan is
one line and exit status 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import planner
from planner import pipeline, registry
from planner.app.output import OutputSet
from planner.app.scripts import (
    EXIT_NO_PLAN,
    EXIT_OK,
    OneLineParser,
    exit_code,
    no_plan_message,
    positive_float,
    positive_int,
)
from planner.app.studies import gap, json_safe, load_reference, write_new
from planner.problem.scenario import PRESETS, Scenario
from planner.problem.trajectory import Trajectory
from planner.refine import plan_cost, prepare
from planner.registry import PlanResult

PLANNER = "rrt-cost"
#: The issue's targets: gap of the median and of the worst refined plan to the reference [%].
MEDIAN_TARGET, WORST_TARGET = 5.0, 15.0


def build_parser() -> OneLineParser:
    """The command line (module docstring)."""
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--scenario", default="thesis", help=f"TOML file or preset ({', '.join(PRESETS)})"
    )
    p.add_argument(
        "--seeds", nargs="+", type=positive_int, default=list(range(1, 11)), metavar="SEED",
        help="planner seeds, also the Monte Carlo noise seeds (default: 1 … 10)",
    )  # fmt: skip
    p.add_argument(
        "--time-limit", type=positive_float, default=5.0, metavar="S",
        help="time limit of each rrt-cost call, refined or not [s]",
    )  # fmt: skip
    p.add_argument("--runs", type=positive_int, default=1000, help="Monte Carlo runs per plan")
    ref = p.add_mutually_exclusive_group()
    ref.add_argument(
        "--reference", type=Path, default=None, metavar="FILE",
        help="trajectory.json of the reference plan (trajopt's)",
    )  # fmt: skip
    ref.add_argument(
        "--trajopt-time", type=positive_float, default=None, metavar="S",
        help="run trajopt for S seconds as the reference (saved as trajectory.json)",
    )  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("out/refine_study"), help="output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def score(traj: Trajectory, scenario: Scenario, runs: int, seed: int) -> dict:
    """Predicted J [m] and the team means of the Monte Carlo final-error mean and RMSE [m]."""
    final = planner.evaluate(traj, scenario, runs=runs, seed=seed).metrics["final_error"]
    return {
        "predicted_m": plan_cost(traj, scenario),
        "mc_mean_m": float(np.mean([e["mean"] for e in final])),
        "mc_rmse_m": float(np.mean([e["rmse"] for e in final])),
    }


def measure(scenario: Scenario, seed: int, refine: bool, args: argparse.Namespace) -> dict:
    """One ``rrt-cost`` pipeline call and its scores (``solved`` false: no plan)."""
    t0 = time.perf_counter()
    result = pipeline.plan(PLANNER, scenario, seed=seed, time_limit=args.time_limit,
                           refine=refine)  # fmt: skip
    row = {"seed": seed, "refine": refine, "wall_s": time.perf_counter() - t0,
           "solved": bool(result.solved and result.trajectory is not None)}  # fmt: skip
    if row["solved"]:
        row |= score(result.trajectory, scenario, args.runs, seed)
    return row


def trajopt_plan(scenario: Scenario, seconds: float, quiet: bool) -> PlanResult:
    """The trajopt plan within ``seconds`` [s] (seed 1, unrefined pipeline), with a progress bar.

    Raises
    ------
    planner.registry.PlanningError
        trajopt cannot plan the scenario (e.g. a bad ``[planners.trajopt]``).
    """
    from tqdm import tqdm

    with tqdm(total=1.0, desc="reference (trajopt)", disable=quiet, file=sys.stderr,
              bar_format="{desc}: {percentage:3.0f}% [{elapsed}] {postfix}") as bar:  # fmt: skip

        def progress(fraction: float, message: str) -> None:
            bar.n = min(max(fraction, 0.0), 1.0)
            bar.set_postfix_str(message, refresh=True)

        return pipeline.plan("trajopt", scenario, seed=1, time_limit=seconds, refine=False,
                             progress=progress)  # fmt: skip


def summarise(rows: list[dict], reference: dict | None) -> dict:
    """Median and worst refined J [m] (no plan = ∞), their gaps [%], targets, MC median."""
    refined = [r for r in rows if r["refine"]]
    plain = [r for r in rows if not r["refine"]]

    def costs(mine: list[dict]) -> list[float]:
        return [r["predicted_m"] if r["solved"] else math.inf for r in mine]

    ref = None if reference is None else reference["predicted_m"]
    median, worst = float(np.median(costs(refined))), max(costs(refined))
    out = {
        "plans": len(refined),
        "solved": sum(r["solved"] for r in refined),
        "median_predicted_m": median,
        "worst_predicted_m": worst,
        "median_gap_percent": gap(median, ref),
        "worst_gap_percent": gap(worst, ref),
        "unrefined_median_predicted_m": float(np.median(costs(plain))),
        "unrefined_median_gap_percent": gap(float(np.median(costs(plain))), ref),
        "median_mc_mean_m": _median([r.get("mc_mean_m") for r in refined]),
        "unrefined_median_mc_mean_m": _median([r.get("mc_mean_m") for r in plain]),
    }
    if ref is not None:
        out["median_target_met"] = out["median_gap_percent"] <= MEDIAN_TARGET
        out["worst_target_met"] = out["worst_gap_percent"] <= WORST_TARGET
    return out


def _median(values: list[float | None]) -> float | None:
    """Median of the values that are not ``None`` (``None`` if there are none)."""
    present = [v for v in values if v is not None]
    return float(np.median(present)) if present else None


def _m(value: float | None) -> str:
    """A length [m] with two decimals, "no plan" for ∞, "–" for none."""
    if value is None:
        return "–"
    return "no plan" if math.isinf(value) else f"{value:.2f}"


def _pct(value: float | None) -> str:
    """A signed percentage with one decimal, "–" for none or ∞."""
    return "–" if value is None or math.isinf(value) else f"{value:+.1f}%"


def _met(summary: dict, key: str) -> str:
    if key not in summary:
        return "n/a (no reference)"
    return "met" if summary[key] else "NOT met"


def markdown(rows: list[dict], summary: dict, reference: dict | None, scenario: Scenario,
             args: argparse.Namespace) -> str:  # fmt: skip
    """The per-seed table and the summary (module docstring)."""
    ref = reference["predicted_m"] if reference else None
    by = {(r["seed"], r["refine"]): r for r in rows}
    lines = [
        f"## rrt-cost + refine on {scenario.name}: {args.time_limit:g} s per plan, "
        f"{args.runs} Monte Carlo runs per plan (noise seed = plan seed)",
        "",
        "Predicted: plan_cost, the mean over vehicles of the predicted RMSE at arrival [m]; "
        "MC mean / RMSE: team mean of the Monte Carlo final-error mean / RMSE [m].",
        "",
    ]
    if reference is None:
        lines.append("Reference: none (give --reference FILE or --trajopt-time S).")
    else:
        lines.append(
            f"Reference: {reference['source']}: predicted {ref:.2f} m, MC mean "
            f"{reference['mc_mean_m']:.2f} m, MC RMSE {reference['mc_rmse_m']:.2f} m "
            f"({args.runs} runs, noise seed 1)."
        )
    lines += [
        "",
        "| seed | rrt-cost predicted [m] | rrt-cost+refine predicted [m] | gap to reference | "
        "MC mean [m] | MC RMSE [m] | rrt-cost MC mean [m] | planning time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for seed in args.seeds:
        plain, refined = by[(seed, False)], by[(seed, True)]
        cost = refined.get("predicted_m", math.inf)
        lines.append(
            f"| {seed} | {_m(plain.get('predicted_m', math.inf))} | {_m(cost)} | "
            f"{_pct(gap(cost, ref))} | {_m(refined.get('mc_mean_m'))} | "
            f"{_m(refined.get('mc_rmse_m'))} | {_m(plain.get('mc_mean_m'))} | "
            f"{refined['wall_s']:.2f} |"
        )
    s = summary
    lines += [
        "",
        f"Summary over {s['plans']} seeds ({s['solved']} refined plans found):",
        "",
        f"- median predicted, rrt-cost+refine: {_m(s['median_predicted_m'])} m "
        f"(gap {_pct(s['median_gap_percent'])}; unrefined rrt-cost "
        f"{_m(s['unrefined_median_predicted_m'])} m, gap "
        f"{_pct(s['unrefined_median_gap_percent'])})",
        f"- worst predicted, rrt-cost+refine: {_m(s['worst_predicted_m'])} m "
        f"(gap {_pct(s['worst_gap_percent'])})",
        f"- target median within {MEDIAN_TARGET:g}%: {_met(s, 'median_target_met')}",
        f"- target worst within {WORST_TARGET:g}%: {_met(s, 'worst_target_met')}",
        f"- median MC mean error, rrt-cost+refine: {_m(s['median_mc_mean_m'])} m "
        f"(unrefined rrt-cost {_m(s['unrefined_median_mc_mean_m'])} m)",
    ]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """Load, check ``--out``, reference first, then every seed; write the set, print."""
    from tqdm import tqdm

    from estimation.montecarlo.engine import warm_up
    from planner.evaluation.montecarlo import check_runs

    scenario = planner.load_scenario(args.scenario)
    registry.check_tables(scenario)
    check_runs(args.runs, "--runs")
    # read before --out is touched (it may lie in --out, whose set is replaced)
    ref_traj = None if args.reference is None else load_reference(args.reference, scenario)
    seeds = list(dict.fromkeys(args.seeds))
    args.seeds = seeds
    with OutputSet.open(args.out) as out:  # checked and locked before any work
        prepare()  # the rollout and Monte Carlo kernels compile before any clock starts
        warm_up()
        if args.trajopt_time is not None:
            result = trajopt_plan(scenario, args.trajopt_time, args.quiet)
            if not result.solved or result.trajectory is None:
                message = no_plan_message("trajopt", result, args.trajopt_time)
                print(f"error: {message}", file=sys.stderr)
                return EXIT_NO_PLAN
            ref_traj = result.trajectory
        reference = None
        if ref_traj is not None:
            source = (str(args.reference) if args.reference is not None
                      else f"trajopt, {args.trajopt_time:g} s, seed 1")  # fmt: skip
            reference = {"source": source, "planner": ref_traj.planner,
                         **score(ref_traj, scenario, args.runs, 1)}  # fmt: skip
        rows = []
        with tqdm(total=2 * len(seeds), unit="plan", disable=args.quiet,
                  file=sys.stderr) as bar:  # fmt: skip
            for seed in seeds:
                for refine in (False, True):
                    bar.set_postfix_str(f"seed {seed}{' + refine' if refine else ''}")
                    rows.append(measure(scenario, seed, refine, args))
                    bar.update()
        summary = summarise(rows, reference)
        table = markdown(rows, summary, reference, scenario, args)
        record = {"scenario": scenario.name, "planner": PLANNER,
                  "time_limit_s": args.time_limit, "runs": args.runs, "seeds": seeds,
                  "reference": reference, "rows": rows, "summary": summary}  # fmt: skip
        write_new(out.staging / "study.json",
                  json.dumps(json_safe(record), indent=1, allow_nan=False))  # fmt: skip
        write_new(out.staging / "study.md", table)
        if ref_traj is not None:
            write_new(out.staging / "trajectory.json", json.dumps(ref_traj.to_dict()))
        written = out.commit()
    print(table)
    print("wrote " + ", ".join(str(args.out / p.name) for p in written))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run the study; returns the exit code (0; 1 trajopt found no plan; 2 bad input; 130)."""
    args = build_parser().parse_args(argv)
    return exit_code(lambda: run(args))


if __name__ == "__main__":
    raise SystemExit(main())
