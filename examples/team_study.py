"""Final error against team size: a parallel formation flying straight, and ``rrt-cost``.

For N = 2 … 6 vehicles in a parallel formation (lanes ``--spacing`` apart, every
vehicle flying 4000 m east as in the thesis preset, every pair measuring range),
each planner is run with and without one absolute range beacon below the
formation.  Each plan is scored by the same Monte Carlo evaluator as ``plan.py``;
the table reports, per N and variant, the median over seeds of the team's mean
final error (mean over vehicles of the per-vehicle mean error) and the share of
steps during which some vehicle hears the beacon.

Two effects are expected and measured, not assumed:

* without a beacon, the common-mode error (a translation and rotation of the
  whole team) is invisible to the inter-vehicle ranges, so a larger team
  averages the odometry noise of more vehicles into that common mode but cannot
  remove it;
* with a beacon, ``rrt-cost`` can bend the paths towards it when the predicted
  error says that pays.

Usage::

    python examples/team_study.py [--sizes 2 3 4 5 6] [--seeds 3] [--time-limit 10]
        [--runs 1000] [--beacon 2000 -450] [--beacon-range 600] [--out DIR]

Writes ``DIR/team_study.json``, ``DIR/team_study.md`` and ``DIR/team_study.png``.
With the defaults it takes about 10 minutes (rrt-cost uses its full time limit).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np

from planner import registry
from planner.app.scripts import OneLineParser, exit_code, positive_float, positive_int
from planner.evaluation.montecarlo import evaluate
from planner.problem.filtering import filter_config
from planner.problem.scenario import scenario_from_dict

PLANNERS = ("straight", "rrt-cost")


def formation(
    n: int, spacing: float, beacon: tuple[float, float] | None, beacon_range: float
) -> dict:
    """The scenario mapping of an ``n``-vehicle parallel formation (thesis clock and noise)."""
    top = (n - 1) * spacing
    data: dict = {
        "name": f"formation-{n}" + ("-beacon" if beacon else ""),
        "vehicles": [
            {"start": [0.0, i * spacing, 0.0], "goal": [4000.0, i * spacing]} for i in range(n)
        ],
        "workspace": {"x": [-500.0, 4500.0], "y": [-1000.0, top + 1000.0]},
    }
    if beacon is not None:
        data["beacons"] = [
            {"position": list(beacon), "max_range": beacon_range, "sigma_range": 1.0}
        ]
    return data


def beacon_share(trajectory, scenario) -> float:
    """Fraction of the steps 1..K at which at least one beacon row is in range."""
    suite = filter_config(scenario).sensors
    beacon_rows = suite.kind_rows("beacon range")
    if not beacon_rows.any():
        return 0.0
    measured = np.asarray(suite.in_range(trajectory.states[1:]), dtype=bool)
    return float(measured[:, beacon_rows].any(axis=1).mean())


def measure(data: dict, planner: str, seed: int, time_limit: float, runs: int) -> dict:
    """Plan once and evaluate; the team's mean final error [m] and what it was made of."""
    scenario = scenario_from_dict(data, f"team_study:{data['name']}")
    result = registry.get(planner)(scenario, seed=seed, time_limit=time_limit)
    if not result.solved or result.trajectory is None:
        return {"solved": False, "seed": seed}
    ev = evaluate(result.trajectory, scenario, runs=runs, seed=seed)
    fe = [e["mean"] for e in ev.metrics["final_error"]]
    dr = [e["mean"] for e in ev.metrics["dead_reckoning_final_error"]]
    return {
        "solved": True,
        "seed": seed,
        "team_mean_error": float(np.mean(fe)),
        "per_vehicle_mean_error": fe,
        "dead_reckoning_mean_error": float(np.mean(dr)),
        "predicted_final_rmse": ev.metrics["predicted_final_rmse"],
        "beacon_share": beacon_share(result.trajectory, scenario),
        "planning_time_s": result.planning_time_s,
    }


def summarise(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["solved"]]
    if not ok:
        return {"solved": 0, "seeds": len(rows)}
    err = [r["team_mean_error"] for r in ok]
    return {
        "solved": len(ok),
        "seeds": len(rows),
        "median": statistics.median(err),
        "min": min(err),
        "max": max(err),
        "dead_reckoning": statistics.median(r["dead_reckoning_mean_error"] for r in ok),
        "beacon_share": statistics.median(r["beacon_share"] for r in ok),
    }


def markdown(summary: dict, sizes: list[int], args: argparse.Namespace) -> str:
    variants = list(next(iter(summary.values())).keys())
    lines = [
        f"Team mean final error [m], median over {args.seeds} seeds (min–max); "
        f"{args.runs} Monte Carlo runs; rrt-cost {args.time_limit:g} s; "
        f"beacon at ({args.beacon[0]:g}, {args.beacon[1]:g}) m, heard within "
        f"{args.beacon_range:g} m (share of steps it is heard in brackets).",
        "",
        "| N | dead reckoning | " + " | ".join(variants) + " |",
        "|---|---|" + "---|" * len(variants),
    ]
    for n in sizes:
        cells = []
        for v in variants:
            s = summary[n][v]
            if not s.get("median"):
                cells.append(f"{s['solved']}/{s['seeds']} solved")
                continue
            text = f"{s['median']:.2f} ({s['min']:.2f}–{s['max']:.2f})"
            if "beacon" in v:
                text += f" [{100 * s['beacon_share']:.0f}%]"
            cells.append(text)
        dr = summary[n][variants[0]].get("dead_reckoning", float("nan"))
        lines.append(f"| {n} | {dr:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(summary: dict, sizes: list[int], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    styles = {"straight": "tab:blue", "rrt-cost": "tab:red"}
    for v in next(iter(summary.values())):
        planner, beacon = v.split(" + ")[0], " + beacon" in v
        xs = [n for n in sizes if summary[n][v].get("median")]
        med = [summary[n][v]["median"] for n in xs]
        lo = [summary[n][v]["median"] - summary[n][v]["min"] for n in xs]
        hi = [summary[n][v]["max"] - summary[n][v]["median"] for n in xs]
        ax.errorbar(xs, med, yerr=[lo, hi], marker="s" if beacon else "o", capsize=3, label=v,
                    color=styles[planner], linestyle="--" if beacon else "-")  # fmt: skip
    ax.set_xlabel("team size N")
    ax.set_ylabel("team mean final error [m]")
    ax.set_xticks(sizes)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Final error against team size (median, min–max over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=positive_int, nargs="+", default=[2, 3, 4, 5, 6])
    p.add_argument("--seeds", type=positive_int, default=3)
    p.add_argument("--time-limit", type=positive_float, default=10.0)
    p.add_argument("--runs", type=positive_int, default=1000)
    p.add_argument("--spacing", type=positive_float, default=300.0, help="lane spacing [m]")
    p.add_argument("--beacon", type=float, nargs=2, default=[2000.0, -450.0], help="[m]")
    p.add_argument("--beacon-range", type=positive_float, default=600.0, help="[m]")
    p.add_argument("--out", type=Path, default=Path("examples/output"))
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows: dict = {}
    summary: dict = {}
    for n in args.sizes:
        rows[n], summary[n] = {}, {}
        for planner in PLANNERS:
            for beacon in (None, tuple(args.beacon)):
                label = planner + (" + beacon" if beacon else "")
                data = formation(n, args.spacing, beacon, args.beacon_range)
                seeds = [1] if planner == "straight" else range(1, args.seeds + 1)
                runs = [measure(data, planner, s, args.time_limit, args.runs) for s in seeds]
                rows[n][label] = runs
                summary[n][label] = summarise(runs)
                print(f"N={n} {label}: {summary[n][label]}", flush=True)
    md = markdown(summary, args.sizes, args)
    print(md)
    (args.out / "team_study.md").write_text(md + "\n")
    record = {"rows": rows, "summary": summary}
    (args.out / "team_study.json").write_text(json.dumps(record, indent=1))
    figure(summary, args.sizes, args.out / "team_study.png")
    print(f"wrote {args.out / 'team_study.md'}, team_study.json, team_study.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
