"""The initial-heading sweep: every filter's consistency and error against the posterior bound.

For each initial heading σθ₀ in ``--sigmas`` the thesis preset gets
``initial_cov = [1, 1, σθ₀², 1, 1, σθ₀²]`` (position σ 1 m, as in issue 17's
table), the ``straight`` plan is flown ``--runs`` times by every filter in
``--filters`` on the same noise draws (seed ``--seed``), and the table lists,
per filter, the full-state ANEES at the last step (in the filter's own error
coordinates, 6 dof, with its 95 % bounds), the team's mean final error [m],
and beside them the posterior Cramér–Rao bound of the final position
(:mod:`estimation.bound`, ``√(tr B_pp)`` averaged over the vehicles [m]) and,
when gtsam is installed, the batch smoother's mean final error on the first 50
runs (``planner.evaluation.smoothing.sweep_final_error(trajectory, scenario,
runs, seed)``).

Usage::

    python examples/filter_sweep.py [--runs 500] [--sigmas 0 0.01 0.03 0.1 0.3]
        [--filters ekf ukf inekf] [--seed 1] [--out examples/output/filter_sweep]
        [--docs docs/results/filters.md]

Writes ``OUT/filter_sweep.json`` and the results page ``--docs`` (the page is
written by this command: re-running it re-measures the page).
"""

from __future__ import annotations

import dataclasses
import datetime
import importlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from planner.app.scripts import OneLineParser, positive_int

SIGMAS = (0.0, 0.01, 0.03, 0.1, 0.3)


def _smoother():
    """``planner.evaluation.smoothing.sweep_final_error`` if gtsam is installed, else None."""
    try:
        importlib.import_module("gtsam")
        mod = importlib.import_module("planner.evaluation.smoothing")
    except ImportError:
        return None
    return getattr(mod, "sweep_final_error", None)


def measure(runs: int, sigmas, names, seed: int) -> list[dict]:
    """One row per (σθ₀, filter): ANEES with dof and bounds, final error, bound, smoother."""
    from planner import load_scenario
    from planner.evaluation.montecarlo import evaluate
    from planner.families import make_family

    base = load_scenario("thesis")
    smoother = _smoother()
    rows = []
    for s in sigmas:
        sc = dataclasses.replace(base, initial_cov=(1.0, 1.0, s * s, 1.0, 1.0, s * s))
        traj, _ = make_family("straight", sc)
        smooth = None if smoother is None else float(smoother(traj, sc, runs=runs, seed=seed))
        for name in names:
            t0 = time.perf_counter()
            ev = evaluate(traj, dataclasses.replace(sc, filter_kind=name), runs=runs, seed=seed,
                          bound=True)  # fmt: skip
            block = ev.metrics["filters"][name]
            anees = block["anees"]
            rows.append({
                "sigma_theta0": s,
                "filter": name,
                "coordinates": block["coordinates"],
                "anees": anees["full"],
                "anees_dof": anees["dof"]["full"],
                "anees_bounds95": anees["bounds95"]["full"],
                "final_error_mean": float(np.mean(block["final_error_mean"])),
                "bound_final_rmse": float(np.mean(block["bound_final_rmse"])),
                "final_error_rmse": float(np.mean(block["final_error_rmse"])),
                "smoother_final_error_mean": smooth,
                "seconds": time.perf_counter() - t0,
            })  # fmt: skip
            print(f"σθ0 {s:<5g} {name:<6} ANEES {anees['full']:.3g}  "
                  f"error {rows[-1]['final_error_mean']:.2f} m", file=sys.stderr)  # fmt: skip
    return rows


def page(rows: list[dict], command: str, runs: int) -> str:
    """The results page: the table, how it was measured, what it says."""
    names = list(dict.fromkeys(r["filter"] for r in rows))
    coords = {r["filter"]: r["coordinates"] for r in rows}
    lo, hi = rows[0]["anees_bounds95"] if rows[0]["anees_bounds95"] else (None, None)
    smooth = any(r["smoother_final_error_mean"] is not None for r in rows)
    head = (
        ["σθ₀ [rad]"]
        + [f"`{n}` ANEES" for n in names]
        + [f"`{n}` error mean (RMS) [m]" for n in names]
    )
    head += ["bound (PCRB) [m]"] + (["smoother error [m]"] if smooth else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in dict.fromkeys(r["sigma_theta0"] for r in rows):
        at = {r["filter"]: r for r in rows if r["sigma_theta0"] == s}
        cells = [f"{s:g}"]
        for n in names:
            a = at[n]["anees"]
            b = at[n]["anees_bounds95"]
            inside = b is not None and b[0] <= a <= b[1]
            cells.append(f"**{a:.3g}**" if inside else f"{a:.3g}")
        cells += [
            f"{at[n]['final_error_mean']:.1f} ({at[n]['final_error_rmse']:.1f})" for n in names
        ]
        cells.append(f"{at[names[0]]['bound_final_rmse']:.2f}")
        if smooth:
            v = at[names[0]]["smoother_final_error_mean"]
            cells.append("–" if v is None else f"{v:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    bounds = f"{lo:.2f}–{hi:.2f}" if lo is not None else "–"
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    smoother_line = (
        "- **smoother**: the batch smoother's mean final error on the same runs."
        if smooth
        else "- The batch smoother (`estimation.smoother`) was not installed when this ran."
    )
    below = sorted(
        {r["sigma_theta0"] for r in rows if r["final_error_rmse"] < r["bound_final_rmse"]}
    )
    caveat = (
        ""
        if not below
        else "\n\nAt σθ₀ = " + ", ".join(f"{s:g}" for s in below) + " rad a filter's RMS final "
        "error is *below* the bound, so there the bound, as computed, is not one. It is "
        "linearised at the one true trajectory (the Tichavský terms' expectations taken at "
        "the truth, not over the initial heading's spread) and, so taken, bounds only "
        "estimators unbiased to first order; these filters are biased once the heading "
        "error bends the position error. Which of the two accounts for the gap has not "
        "been measured."
    )
    coord_lines = "\n".join(f"- `{n}`: {coords[n]}" for n in names)
    return f"""# Filters against the initial heading error

Written by `{command}` on {stamp} ({platform.machine()}, {os.cpu_count()} cores,
shared with other work). The thesis preset (two vehicles 300 m apart flying
4 km, range only, `straight` plan) with `initial_cov = [1, 1, σθ₀², 1, 1, σθ₀²]`;
{runs} Monte Carlo runs per cell, the same noise draws for every filter.

{chr(10).join(lines)}

- **ANEES**: the full state's NEES at the last step, averaged over the runs,
  each filter's in its own error coordinates, 6 degrees of freedom (the rank
  of the covariance); its 95 % bounds for {runs} runs are {bounds}; **bold**
  is inside them.
- **error**: the team's final position error, its mean and its RMS over the
  runs (each averaged over the two vehicles).
- **bound (PCRB)**: the posterior Cramér–Rao bound of the final position along
  the true trajectory, `√(tr B_pp)` averaged over the vehicles, to be compared
  with the RMS: in the linear regime no estimator's RMS is below it. See
  [Filters](../filters.md).
{smoother_line}{caveat}

Error coordinates:

{coord_lines}

The raw numbers, with each cell's ANEES bounds and RMS errors, are in
`filter_sweep.json` beside the command's output.
"""


def main(argv: list[str] | None = None) -> int:
    """Run the sweep; bad input is one ``error:`` line and exit 2."""
    p = OneLineParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=500)
    p.add_argument("--sigmas", type=float, nargs="+", default=list(SIGMAS))
    p.add_argument("--filters", nargs="+", default=["ekf", "ukf", "inekf"])
    p.add_argument("--seed", type=positive_int, default=1)
    p.add_argument("--out", type=Path, default=Path("examples/output/filter_sweep"))
    p.add_argument("--docs", type=Path, default=Path("docs/results/filters.md"))
    args = p.parse_args(argv)
    from estimation import filters

    try:
        if args.runs < 2:
            raise ValueError(f"--runs: expected at least 2, got {args.runs}")
        if not all(np.isfinite(s) and s >= 0 for s in args.sigmas):
            raise ValueError(f"--sigmas: expected finite values ≥ 0 [rad], got {args.sigmas}")
        for name in args.filters:
            filters.get(name)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rows = measure(args.runs, args.sigmas, args.filters, args.seed)
    command = "python examples/filter_sweep.py" + (
        ""
        if argv is None and len(sys.argv) == 1
        else " " + " ".join(sys.argv[1:] if argv is None else argv)
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "filter_sweep.json").write_text(json.dumps(rows, indent=2, allow_nan=False))
    args.docs.parent.mkdir(parents=True, exist_ok=True)
    args.docs.write_text(page(rows, command, args.runs))
    print(f"wrote {args.out / 'filter_sweep.json'}, {args.docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
