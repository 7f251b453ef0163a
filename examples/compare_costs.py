"""One planner, four costs: the EKF rollout against the observability Gramian (and sampling).

``rrt-cost`` is run with each cost in turn on the same seeds and scenario:

- ``rollout`` — predicted final error from the covariance-only EKF rollout (default);
- ``sampled`` — the thesis's way: simulated noisy EKF runs over each candidate edge;
- ``gramian-min_eig`` / ``gramian-inv_cond`` — the observability Gramian of the
  initial positions along the path (``−λ_min`` or ``−λ_min/λ_max`` beyond the
  translations, :mod:`estimation.observability`).

Each plan is evaluated with the same Monte Carlo as every other planner.

Usage::

    python examples/compare_costs.py [--seeds 10] [--time-limit 5] [--runs 1000]
        [--scenario thesis] [--out DIR]

Writes ``DIR/compare_costs.json`` and ``DIR/compare_costs.md``.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from planner import load_scenario
from planner.app.benchmark_planners import measure, summarise, table
from planner.app.scripts import OneLineParser, exit_code, positive_float, positive_int

VARIANTS = {
    "rollout": {"cost_mode": "rollout"},
    "sampled": {"cost_mode": "sampled"},
    "gramian-min_eig": {"cost_mode": "gramian", "gramian_measure": "min_eig"},
    "gramian-inv_cond": {"cost_mode": "gramian", "gramian_measure": "inv_cond"},
}


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=positive_int, default=10)
    p.add_argument("--time-limit", type=positive_float, default=5.0)
    p.add_argument("--runs", type=positive_int, default=1000)
    p.add_argument("--scenario", default="thesis")
    p.add_argument("--out", type=Path, default=Path("examples/output"))
    args = p.parse_args(argv)
    base = load_scenario(args.scenario)  # a bad name or file: one line, before any output
    args.out.mkdir(parents=True, exist_ok=True)
    rows, summary = {}, {}
    for label, params in VARIANTS.items():
        sc = replace(base, planners={**base.planners, "rrt-cost": params})
        rows[label] = [
            measure(sc, "rrt-cost", seed, args.time_limit, args.runs)
            for seed in range(1, args.seeds + 1)
        ]
        summary[f"rrt-cost ({label})"] = summarise(rows[label])
        print(f"{label}: {summary[f'rrt-cost ({label})']}", flush=True)
    md = table(f"{base.name}: rrt-cost with each cost, {args.seeds} seeds", summary)
    print(md)
    (args.out / "compare_costs.md").write_text(md)
    (args.out / "compare_costs.json").write_text(json.dumps({"rows": rows, "summary": summary}))
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
