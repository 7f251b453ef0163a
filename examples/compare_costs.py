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

import argparse
import json
from dataclasses import replace
from pathlib import Path

from benchmark_planners import measure, summarise, table

from planner import load_scenario

VARIANTS = {
    "rollout": {"cost_mode": "rollout"},
    "sampled": {"cost_mode": "sampled"},
    "gramian-min_eig": {"cost_mode": "gramian", "gramian_measure": "min_eig"},
    "gramian-inv_cond": {"cost_mode": "gramian", "gramian_measure": "inv_cond"},
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--time-limit", type=float, default=5.0)
    p.add_argument("--runs", type=int, default=1000)
    p.add_argument("--scenario", default="thesis")
    p.add_argument("--out", type=Path, default=Path("examples/output"))
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    base = load_scenario(args.scenario)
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


if __name__ == "__main__":
    main()
