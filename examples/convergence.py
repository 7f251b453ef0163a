"""Best predicted error against time: each planner with and without refinement, per budget.

For each planner of ``--planners`` and each budget of ``--budgets`` [s], with and
without refinement, and for each seed of ``--seeds``, one call of
:func:`planner.pipeline.plan` (search and refinement on one clock).  Every plan is
scored by the same exact cost, :func:`planner.refine.plan_cost`: the mean over the
vehicles of the EKF-rollout position RMSE at arrival [m],

    J = (1/N) Σ_i √var_i(arrival_i),

``NaN`` ("no plan") when the call found no valid plan, and the call's wall time
[s] is recorded beside it.  The families (``straight``, ``sine-*``) do not depend
on the budget or the seed: unrefined, they are planned once per budget with the
first seed only; refined, the kicks depend on the seed, so every seed runs.

``--reference FILE`` is a ``trajectory.json`` of the scenario, typically trajopt's
long run (``python plan.py --planner trajopt --time-limit 300 --out DIR``): its
cost J_ref is drawn as a horizontal line and every cell gets its gap
``100 (J_median − J_ref) / J_ref`` [%].  ``--reference-cost M`` gives J_ref
without a plan, e.g. the best plan known of ``examples/targets.py`` (9.23 m for
the thesis preset, found by an exact-derivative optimiser; not shipped).

Usage::

    python examples/convergence.py [--planners rrt rrt-iterative rrt-cost]
        [--budgets 0.5 1 2 5 10 20 60] [--seeds 1 2 3] [--scenario thesis]
        [--reference DIR/trajectory.json | --reference-cost M] [--out out/convergence]
        [--quick] [--quiet]

With the defaults it takes about 30 minutes (every call uses its whole budget);
``--quick`` is a smoke run (budgets 0.5 1, the first seed).

Writes, as one set swapped in at the end (:class:`planner.app.output.OutputSet`:
an error or Ctrl-C leaves ``--out`` as it was), ``convergence.csv`` (planner,
refine, budget_s, seed, predicted_error_m, wall_s), ``convergence.json`` (the
rows, the per-cell summary and the reference), ``convergence.png`` (median
against budget, log x, min–max band over seeds) and, with ``--reference``, the
reference as ``trajectory.json``.  Prints the markdown table: rows planner ±
refine, columns budgets, cells ``median (min–max)`` [m].  Bad input is one
``error:`` line and exit status 2.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

import planner
from planner import pipeline, registry
from planner.app.output import OutputSet
from planner.app.scripts import EXIT_OK, OneLineParser, exit_code, positive_float, positive_int
from planner.app.studies import gap, json_safe, load_reference, write_new
from planner.problem.scenario import PRESETS, Scenario
from planner.refine import plan_cost, prepare
from planner.registry import PlanningError

DEFAULT_PLANNERS = ("rrt", "rrt-iterative", "rrt-cost")
DEFAULT_BUDGETS = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 60.0)
DEFAULT_SEEDS = (1, 2, 3)
QUICK_BUDGETS = (0.5, 1.0)
CSV_COLUMNS = ("planner", "refine", "budget_s", "seed", "predicted_error_m", "wall_s")


def build_parser() -> OneLineParser:
    """The command line (module docstring)."""
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--planners", nargs="+", default=list(DEFAULT_PLANNERS), metavar="NAME",
        help="registry names (default: rrt rrt-iterative rrt-cost; families accepted)",
    )  # fmt: skip
    p.add_argument(
        "--budgets", nargs="+", type=positive_float, default=None, metavar="S",
        help="time limits [s] (default: 0.5 1 2 5 10 20 60; with --quick 0.5 1)",
    )  # fmt: skip
    p.add_argument(
        "--seeds", nargs="+", type=positive_int, default=None, metavar="SEED",
        help="planner seeds (default: 1 2 3; --quick keeps the first)",
    )  # fmt: skip
    p.add_argument(
        "--scenario", default="thesis", help=f"TOML file or preset ({', '.join(PRESETS)})"
    )
    refs = p.add_mutually_exclusive_group()
    refs.add_argument(
        "--reference", type=Path, default=None, metavar="FILE",
        help="trajectory.json of the reference plan (e.g. trajopt's): line and gaps [%%]",
    )  # fmt: skip
    refs.add_argument(
        "--reference-cost", type=positive_float, default=None, metavar="M",
        help="the reference's predicted error [m] without its plan (e.g. the best plan "
        "known, 9.23 for the thesis preset): line and gaps [%%]",
    )  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("out/convergence"), help="output directory")
    p.add_argument("--quick", action="store_true", help="smoke run: budgets 0.5 1, one seed")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """Parsed arguments with the defaults and ``--quick`` applied; bad names exit 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    known = registry.names()
    unknown = [name for name in args.planners if name not in known]
    if unknown:
        parser.error(f"unknown planner {unknown[0]!r} (known: {', '.join(known)})")
    args.planners = list(dict.fromkeys(args.planners))
    if args.budgets is None:
        args.budgets = list(QUICK_BUDGETS if args.quick else DEFAULT_BUDGETS)
    if args.seeds is None:
        args.seeds = list(DEFAULT_SEEDS)
    if args.quick:
        args.seeds = args.seeds[:1]
    args.budgets = sorted(set(args.budgets))
    args.seeds = list(dict.fromkeys(args.seeds))
    return args


def is_constant(name: str) -> bool:
    """A hand-designed family: its plan depends on neither the budget nor the seed."""
    return registry.entry(name).plan.__module__ == "planner.families"


def jobs(planners: list[str], budgets: list[float], seeds: list[int]) -> list[tuple]:
    """Every ``(planner, refine, budget [s], seed)`` call, unrefined families with one seed."""
    out = []
    for name in planners:
        for refine in (False, True):
            mine = seeds[:1] if is_constant(name) and not refine else seeds
            out += [(name, refine, b, s) for b in budgets for s in mine]
    return out


def measure(scenario: Scenario, name: str, refine: bool, budget: float, seed: int) -> dict:
    """One pipeline call: its predicted error J [m] (``NaN`` if no plan) and wall time [s]."""
    row = {"planner": name, "refine": refine, "budget_s": budget, "seed": seed}
    t0 = time.perf_counter()
    try:
        result = pipeline.plan(name, scenario, seed=seed, time_limit=budget, refine=refine)
    except PlanningError as exc:  # the planner cannot plan this scenario at all
        return row | {"predicted_error_m": math.nan, "wall_s": time.perf_counter() - t0,
                      "error": str(exc)}  # fmt: skip
    wall = time.perf_counter() - t0
    solved = result.solved and result.trajectory is not None
    cost = plan_cost(result.trajectory, scenario) if solved else math.nan
    return row | {"predicted_error_m": cost, "wall_s": wall}


def run_all(scenario: Scenario, calls: list[tuple], quiet: bool) -> list[dict]:
    """:func:`measure` every call, with a progress bar in budget seconds on stderr."""
    from tqdm import tqdm

    rows = []
    total = float(sum(c[2] for c in calls))
    with tqdm(total=total, unit="s", disable=quiet, file=sys.stderr,
              bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s budget [{elapsed}<{remaining}]"
              "{postfix}") as bar:  # fmt: skip
        for name, refine, budget, seed in calls:
            bar.set_postfix_str(f"{label(name, refine)} {budget:g} s seed {seed}")
            rows.append(measure(scenario, name, refine, budget, seed))
            if "error" in rows[-1]:
                bar.write(f"{label(name, refine)}: {rows[-1]['error']}", file=sys.stderr)
            bar.update(budget)
    return rows


def label(name: str, refine: bool) -> str:
    """Row label of a planner with or without refinement."""
    return f"{name} + refine" if refine else name


def summarise(rows: list[dict], reference: float | None) -> list[dict]:
    """Per (planner, refine, budget): median, min and max of J [m] over the plans, gap [%]."""
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        cells.setdefault((r["planner"], r["refine"], r["budget_s"]), []).append(r)
    out = []
    for (name, refine, budget), mine in cells.items():
        costs = [r["predicted_error_m"] for r in mine if math.isfinite(r["predicted_error_m"])]
        wall = float(np.median([r["wall_s"] for r in mine]))
        cell = {"planner": name, "refine": refine, "budget_s": budget, "plans": len(mine),
                "solved": len(costs), "median_wall_s": wall}  # fmt: skip
        if costs:
            median = float(np.median(costs))
            cell |= {"median_m": median, "min_m": min(costs), "max_m": max(costs),
                     "gap_percent": gap(median, reference)}  # fmt: skip
        out.append(cell)
    return out


def cell_text(cell: dict | None) -> str:
    """``median (min–max)`` [m], the gap to the reference and the solved count if short."""
    if cell is None:
        return "–"
    if not cell["solved"]:
        return "no plan"
    text = f"{cell['median_m']:.2f} ({cell['min_m']:.2f}–{cell['max_m']:.2f})"
    if cell["gap_percent"] is not None:
        text += f" {cell['gap_percent']:+.1f}%"
    if cell["solved"] < cell["plans"]:
        text += f" [{cell['solved']}/{cell['plans']} solved]"
    return text


def markdown(summary: list[dict], args, scenario: Scenario, reference: float | None) -> str:
    """The table: rows planner ± refine, columns budgets, cells :func:`cell_text`."""
    by = {(c["planner"], c["refine"], c["budget_s"]): c for c in summary}
    source = args.reference if args.reference is not None else "--reference-cost"
    ref = (
        f"; gap to the reference ({reference:.2f} m, {source}) in %"
        if reference is not None else ""
    )  # fmt: skip
    lines = [
        f"Predicted final error [m] on {scenario.name} (plan_cost: mean over vehicles of the "
        f"predicted RMSE at arrival), median (min–max) over seeds "
        f"{' '.join(map(str, args.seeds))}{ref}.",
        "",
        "| planner | " + " | ".join(f"{b:g} s" for b in args.budgets) + " |",
        "|---|" + "---|" * len(args.budgets),
    ]
    for name in args.planners:
        for refine in (False, True):
            cells = [cell_text(by.get((name, refine, b))) for b in args.budgets]
            lines.append(f"| {label(name, refine)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(summary: list[dict], args, scenario: Scenario, reference: float | None):
    """Median J [m] against budget [s] (log x), min–max band, the reference line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for k, name in enumerate(args.planners):
        for refine in (False, True):
            mine = sorted(
                (c for c in summary if c["planner"] == name and c["refine"] == refine
                 and c["solved"]), key=lambda c: c["budget_s"],
            )  # fmt: skip
            if not mine:
                continue
            x = [c["budget_s"] for c in mine]
            style = dict(color=f"C{k}", linestyle="-" if refine else "--")
            ax.plot(x, [c["median_m"] for c in mine], marker="o", markersize=3,
                    label=label(name, refine), **style)  # fmt: skip
            ax.fill_between(x, [c["min_m"] for c in mine], [c["max_m"] for c in mine],
                            color=f"C{k}", alpha=0.25 if refine else 0.12, linewidth=0)  # fmt: skip
    if reference is not None:
        ax.axhline(reference, color="k", linestyle=":", label=f"reference {reference:.2f} m")
    ax.set_xscale("log")
    ax.set_xticks(args.budgets, [f"{b:g}" for b in args.budgets])
    ax.minorticks_off()
    ax.set_xlabel("time limit [s]")
    ax.set_ylabel("predicted final error [m] (mean over vehicles)")
    ax.set_title(f"{scenario.name}: best predicted error against time "
                 f"(median, min–max over seeds {' '.join(map(str, args.seeds))})")  # fmt: skip
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def csv_text(rows: list[dict]) -> str:
    """The rows as CSV (:data:`CSV_COLUMNS`; no plan is ``nan``)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in rows:
        writer.writerow([r["planner"], int(r["refine"]), f"{r['budget_s']:g}", r["seed"],
                         f"{r['predicted_error_m']:.6f}", f"{r['wall_s']:.3f}"])  # fmt: skip
    return buf.getvalue()


def run(args) -> int:
    """Load, check ``--out``, plan every call, then write the set and print the table."""
    scenario = planner.load_scenario(args.scenario)
    registry.check_tables(scenario)
    ref_traj = None if args.reference is None else load_reference(args.reference, scenario)
    reference = args.reference_cost if ref_traj is None else plan_cost(ref_traj, scenario)
    with OutputSet.open(args.out) as out:  # checked and locked before any work
        prepare()  # compiles the rollout kernel before any clock starts
        rows = run_all(scenario, jobs(args.planners, args.budgets, args.seeds), args.quiet)
        summary = summarise(rows, reference)
        table = markdown(summary, args, scenario, reference)
        record = {
            "scenario": scenario.name,
            "planners": args.planners,
            "budgets_s": args.budgets,
            "seeds": args.seeds,
            "cost": "planner.refine.plan_cost (reduce='mean') [m]",
            "reference": None if reference is None else {
                "file": None if ref_traj is None else str(args.reference),
                "planner": None if ref_traj is None else ref_traj.planner,
                "predicted_error_m": reference,
            },
            "rows": rows,
            "summary": summary,
        }  # fmt: skip
        write_new(out.staging / "convergence.csv", csv_text(rows))
        write_new(out.staging / "convergence.json",
                  json.dumps(json_safe(record), indent=1, allow_nan=False))  # fmt: skip
        if ref_traj is not None:
            write_new(out.staging / "trajectory.json", json.dumps(ref_traj.to_dict()))
        fig = figure(summary, args, scenario, reference)
        fig.savefig(out.staging / "convergence.png", dpi=120)
        import matplotlib.pyplot as plt

        plt.close(fig)
        written = out.commit()
    print(table)
    print("wrote " + ", ".join(str(args.out / p.name) for p in written))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run the study; returns the exit code (0, 2 bad input, 130 interrupted)."""
    args = parse_args(argv)
    return exit_code(lambda: run(args))


if __name__ == "__main__":
    raise SystemExit(main())
