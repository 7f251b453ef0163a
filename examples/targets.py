"""The near-optimal-plan targets: the default pipeline per scenario and budget, 10 seeds.

For each row of :data:`ROWS` (scenario, budget), plans the scenario with the
default pipeline, ``planner.pipeline.plan("rrt-cost", …, time_limit=budget,
refine=True)`` (what ``python plan.py --scenario S --time-limit T`` runs), for
each seed of ``--seeds`` (default 1 … 10), and scores every plan by

- its predicted final error J [m], :func:`planner.refine.plan_cost`: the mean over
  the vehicles of the EKF-rollout position RMSE at arrival,
  ``J = (1/N) Σ_i √var_i(arrival_i)``;
- its Monte Carlo final error: :func:`planner.evaluate` with ``--runs`` runs and
  noise seed = plan seed, the team mean of ``final_error[i]["mean"]`` [m].

Each row's reference is the best plan known: for the thesis, obstacle and
limited-range scenarios the predicted errors of plans found by an exact-derivative
optimiser (IPOPT on the covariance rollout's exact derivatives, from many
starts; 9.23, 8.70 and 9.28 m, valid by coopnav's own checks and rated by its
``plan_cost``; the plans themselves are not in this repository); for a team
scenario its ``trajopt`` plan, a ``trajectory.json`` (``--team-reference``,
``--chain-reference``; default :data:`TEAM_REFERENCES`; without one the row has
no reference).  The targets: the median J within ``median`` × the reference,
the worst within ``worst`` ×.

**Held-out check.**  The pipeline's constants were tuned on seeds 1–10;
``--seed-offset K`` runs seeds K+1 … K+10 instead (seeds never used while
tuning, e.g. ``--seed-offset 100``), against the same references.

Usage::

    python examples/targets.py [--seeds 1 … 10 | --seed-offset K] [--runs 1000]
        [--team-reference FILE] [--chain-reference FILE]
        [--rows thesis-2 thesis-5 obstacles-10 limited_range-10 team_beacon-10 team_chain-10]
        [--out out/targets] [--results PAGE] [--quiet]

About 10 minutes with the defaults (every call uses its whole budget).  Writes
``targets.json`` and ``targets.md`` to ``--out`` as one set
(:class:`planner.app.output.OutputSet`) and the table to ``--results`` (the docs
page: ``docs/results/targets.md``, or ``targets_heldout.md`` with ``--seed-offset``).
Bad input is one ``error:`` line and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import planner
from planner import pipeline
from planner.app.output import OutputSet
from planner.app.scripts import EXIT_OK, OneLineParser, exit_code, positive_int
from planner.app.studies import json_safe, load_reference, write_new
from planner.refine import plan_cost


@dataclass(frozen=True)
class Row:
    """One target: scenario, budget [s], reference J [m] (None: from a file), bounds."""

    key: str
    scenario: str
    budget: float
    reference: float | None
    median: float
    worst: float


#: The targets (reference: predicted final error of the best plan known [m]).
ROWS = (
    Row("thesis-2", "thesis", 2.0, 9.23, 1.05, 1.10),
    Row("thesis-5", "thesis", 5.0, 9.23, 1.03, 1.06),
    Row("obstacles-10", "examples/scenarios/obstacles.toml", 10.0, 8.70, 1.05, 1.15),
    Row("limited_range-10", "examples/scenarios/limited_range.toml", 10.0, 9.28, 1.05, 1.15),
    Row("team_beacon-10", "examples/scenarios/team_beacon.toml", 10.0, None, 1.05, 1.15),
    Row("team_chain-10", "examples/scenarios/team_chain.toml", 10.0, None, 1.05, 1.15),
)
#: Where each team row's trajopt reference is read from by default: the ``trajectory.json``
#: of ``python plan.py --scenario S --planner trajopt --time-limit 300 --out DIR``, kept
#: beside this script (``examples/references/``) so that the team rows can be rerun.
TEAM_REFERENCES = {
    "team_beacon-10": Path(__file__).parent / "references" / "trajopt_team_beacon.json",
    "team_chain-10": Path(__file__).parent / "references" / "trajopt_team_chain.json",
}


def build_parser() -> OneLineParser:
    """The command line (module docstring)."""
    p = OneLineParser(description=__doc__.splitlines()[0])
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", nargs="+", type=positive_int, default=None)
    seeds.add_argument("--seed-offset", type=positive_int, default=None, metavar="K",
                       help="held-out seeds K+1 … K+10 (default seeds 1 … 10)")  # fmt: skip
    p.add_argument("--runs", type=positive_int, default=1000, help="Monte Carlo runs per plan")
    p.add_argument("--rows", nargs="+", choices=[r.key for r in ROWS],
                   default=[r.key for r in ROWS])  # fmt: skip
    for key, flag in (
        ("team_beacon-10", "--team-reference"),
        ("team_chain-10", "--chain-reference"),
    ):
        p.add_argument(flag, type=Path, default=TEAM_REFERENCES[key], metavar="FILE",
                       help=f"trajectory.json of {key}'s trajopt plan; without the "
                            "file the row has no reference")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("out/targets"))
    p.add_argument("--results", type=Path, default=None,
                   help="the docs page (default: docs/results/targets.md, "
                        "targets_heldout.md with --seed-offset)")  # fmt: skip
    p.add_argument("--quiet", action="store_true")
    return p


def mc_mean(traj, scenario, runs: int, seed: int) -> float:
    """Team mean of the Monte Carlo final-error mean [m]."""
    final = planner.evaluate(traj, scenario, runs=runs, seed=seed).metrics["final_error"]
    return float(np.mean([e["mean"] for e in final]))


def measure(row: Row, args: argparse.Namespace) -> dict:
    """Every seed's plan of ``row`` and the row's summary."""
    scenario = planner.load_scenario(row.scenario)
    reference = row.reference
    source = (
        "best plan known: exact-derivative optimiser, many starts (plan not shipped)"
        if reference is not None
        else "none given"
    )
    ref_mc = None
    file = {"team_beacon-10": args.team_reference, "team_chain-10": args.chain_reference}.get(
        row.key
    )
    if reference is None and file is not None and file.exists():
        traj = load_reference(file, scenario)
        reference, source = (
            plan_cost(traj, scenario),
            f"trajopt plan {file.parent.name}/{file.name}",
        )
        ref_mc = mc_mean(traj, scenario, args.runs, 1)
    plans = []
    for seed in args.seeds:
        t0 = time.perf_counter()
        result = pipeline.plan("rrt-cost", scenario, seed=seed, time_limit=row.budget)
        wall = time.perf_counter() - t0
        p = {"seed": seed, "wall_s": wall, "solved": bool(result.solved)}
        if result.solved:
            p["predicted_m"] = plan_cost(result.trajectory, scenario)
            p["mc_mean_m"] = mc_mean(result.trajectory, scenario, args.runs, seed)
            p["start_planner"] = result.info["refine"].get("start_planner")
        plans.append(p)
        if not args.quiet:
            print(f"{row.key} seed {seed}: {p.get('predicted_m', math.inf):.3f} m "
                  f"({wall:.2f} s)", file=sys.stderr, flush=True)  # fmt: skip
    costs = [p.get("predicted_m", math.inf) for p in plans]
    median, worst = float(np.median(costs)), max(costs)
    out = {
        "row": row.key, "scenario": scenario.name, "budget_s": row.budget,
        "reference_m": reference, "reference_source": source, "reference_mc_mean_m": ref_mc,
        "median_predicted_m": median, "worst_predicted_m": worst,
        "median_mc_mean_m": float(np.median([p.get("mc_mean_m", math.inf) for p in plans])),
        "max_wall_s": max(p["wall_s"] for p in plans), "plans": plans,
        "median_bound": row.median, "worst_bound": row.worst,
    }  # fmt: skip
    if reference is not None:
        out["median_ratio"], out["worst_ratio"] = median / reference, worst / reference
        out["median_met"] = out["median_ratio"] <= row.median
        out["worst_met"] = out["worst_ratio"] <= row.worst
    return out


def markdown(results: list[dict], args: argparse.Namespace) -> str:
    """The targets table."""
    lines = [
        "# Near-optimal plans: the targets",
        "",
        "Written by `python examples/targets.py"
        + ("" if args.seed_offset is None else f" --seed-offset {args.seed_offset}")
        + f"` (seeds {args.seeds[0]}–{args.seeds[-1]}"
        + ("" if args.seed_offset is None else ", held out: never used while tuning")
        + f", {args.runs} Monte Carlo runs per plan, "
        "noise seed = plan seed).  Each plan is the default pipeline, "
        "`python plan.py --scenario S --time-limit T` (rrt-cost, spread-pass and straight "
        "starts, refined); predicted: `plan_cost` [m], the mean over vehicles of the "
        "predicted RMSE at arrival; MC: team mean of the Monte Carlo final-error mean [m].  "
        f"One-minute load average during the run: {args.load[0]:.1f}–{args.load[1]:.1f} on "
        f"{os.cpu_count()} cores (the budgets are wall-clock: a loaded machine gives each "
        "call less CPU).",
        "",
        "| scenario | budget | reference [m] | median predicted [m] (× ref, target) | "
        "worst of seeds [m] (× ref, target) | median MC mean [m] | longest call [s] |",
        "|---|---|---|---|---|---|---|",
    ]

    def cell(value: float, ratio: float | None, bound: float, met: bool | None) -> str:
        if ratio is None:
            return f"{value:.2f}"
        return f"{value:.2f} ({ratio:.3f}, ≤ {bound:g}: {'met' if met else 'NOT met'})"

    for r in results:
        ref = "–" if r["reference_m"] is None else f"{r['reference_m']:.2f}"
        lines.append(
            f"| {r['scenario']} | {r['budget_s']:g} s | {ref} | "
            f"{cell(r['median_predicted_m'], r.get('median_ratio'), r['median_bound'], r.get('median_met'))} | "  # noqa: E501
            f"{cell(r['worst_predicted_m'], r.get('worst_ratio'), r['worst_bound'], r.get('worst_met'))} | "  # noqa: E501
            f"{r['median_mc_mean_m']:.2f} | {r['max_wall_s']:.2f} |"
        )
    lines += ["", "References:", ""]
    listed = set()
    for r in results:
        if r["scenario"] in listed:  # one line per scenario, not per budget
            continue
        listed.add(r["scenario"])
        mc = (
            ""
            if r["reference_mc_mean_m"] is None
            else f", MC mean {r['reference_mc_mean_m']:.2f} m"
        )
        ref = "none" if r["reference_m"] is None else f"{r['reference_m']:.2f} m{mc}"
        lines.append(f"- {r['scenario']}: {ref} ({r['reference_source']})")
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    """Every row, then the files."""
    from planner.app.warm import prepare_kernels

    rows = [r for r in ROWS if r.key in args.rows]
    with OutputSet.open(args.out) as out:
        prepare_kernels()
        load = [os.getloadavg()[0]]
        results = []
        for r in rows:
            results.append(measure(r, args))
            load.append(os.getloadavg()[0])
        args.load = (min(load), max(load))
        table = markdown(results, args)
        write_new(out.staging / "targets.json", json.dumps(json_safe(results), indent=1))
        write_new(out.staging / "targets.md", table)
        out.commit()
    args.results.write_text(table)
    print(table)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run; bad input is one ``error:`` line and exit 2."""
    args = build_parser().parse_args(argv)
    if args.results is None:
        page = "targets.md" if args.seed_offset is None else "targets_heldout.md"
        args.results = Path("docs/results") / page
    if args.seeds is None:
        first = 1 if args.seed_offset is None else args.seed_offset + 1
        args.seeds = list(range(first, first + 10))
    return exit_code(lambda: run(args))


if __name__ == "__main__":
    raise SystemExit(main())
