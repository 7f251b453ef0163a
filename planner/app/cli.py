"""Command line: plan, evaluate by Monte Carlo, write metrics, trajectory and figures.

``main(argv) -> int`` returns the exit code: 0 success; 1 no plan, either none
found within the time limit or one found and rejected (the line says which
constraint it breaks, or by how much it misses the deadline); 2 bad input
(scenario, ``[planners.*]`` tables, arguments).  Both failures end with one line
on stderr, no traceback, and nothing written.  Output files get the mode ``open``
would give them (0644 under the usual umask 022), figures and JSON alike.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path

from planner import registry
from planner.problem.scenario import PRESETS, ScenarioError, load_scenario
from planner.problem.trajectory import TrajectoryError
from planner.registry import PlanningError, PlanResult

EXIT_OK, EXIT_NO_PLAN, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, like every bad input
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The ``plan.py`` argument parser (choices come from the planner registry)."""
    names = registry.names()
    p = _Parser(
        prog="plan.py",
        description="Plan paths for two cooperating Dubins vehicles and evaluate the "
        "navigation error at the goal by Monte Carlo.",
    )
    p.add_argument(
        "--scenario",
        default="thesis",
        help=f"TOML file or preset ({', '.join(PRESETS)}); default: thesis",
    )
    p.add_argument(
        "--planner",
        default=registry.default_planner(),
        choices=names,
        metavar="NAME",
        help=f"one of: {', '.join(names)}; default: {registry.default_planner()}",
    )
    p.add_argument("--runs", type=_positive_int, default=1000, help="Monte Carlo runs (≥ 2)")
    p.add_argument("--seed", type=_positive_int, default=1, help="seed (≥ 1) of planner and noise")
    p.add_argument("--time-limit", type=_positive_float, default=5.0, help="planning time [s]")
    p.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def _atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file, with the mode ``open`` would give.

    ``mkstemp`` creates the file 0600; it gets ``0666 & ~umask`` (0644 under the usual
    umask 022), like the figures and any file ``open(path, "w")`` creates.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def no_plan_message(planner: str, result: PlanResult, time_limit: float) -> str:
    """Why ``result`` is not a plan, in one line.

    A planner that found a path and rejected it says which constraints the path
    breaks (``info["violations"]``: obstacle, workspace, separation, limits, or
    by how much it misses the deadline); otherwise no path was found in time.
    """
    problems = result.info.get("violations", [])
    if result.trajectory is not None and problems:
        return f"{planner} found a path but rejected it: " + "; ".join(problems)
    iterations = result.info.get("iterations")
    budget = f"{time_limit:g} s" + (f" ({iterations} iterations)" if iterations else "")
    return f"{planner} found no path to the goals within {budget}"


def _summary(metrics: dict) -> str:
    fe, dr = metrics["final_error"], metrics["dead_reckoning_final_error"]
    an = metrics["anees"]
    lo, hi = an["bounds95"]["full"]
    lines = [
        f"planner {metrics['planner']} on {metrics['scenario']}: "
        f"{metrics['runs']} runs, seed {metrics['seed']}, "
        f"planned in {metrics['planning_time_s']:.2f} s",
        f"arrival {' / '.join(f'{t:.1f} s' for t in metrics['arrival_time_s'])} "
        f"(deadline {'met' if metrics['deadline_met'] else 'MISSED'})",
        "",
        f"{'final error [m]':<18}{'mean':>9}{'var':>10}{'rmse':>9}{'p95':>9}"
        f"{'pred. rmse':>12}{'dead-reck.':>12}",
    ]
    for i, e in enumerate(fe):
        lines.append(
            f"{'vehicle ' + str(i + 1):<18}{e['mean']:>9.2f}{e['var']:>10.2f}{e['rmse']:>9.2f}"
            f"{e['p95']:>9.2f}{metrics['predicted_final_rmse'][i]:>12.2f}{dr[i]['mean']:>12.2f}"
        )
    verdict = "consistent" if lo <= an["full"] <= hi else (
        "overconfident" if an["full"] > hi else "conservative"
    )  # fmt: skip
    lines.append("")
    lines.append(
        f"ANEES full state {an['full']:.2f} (95% bounds [{lo:.2f}, {hi:.2f}]: {verdict}); "
        f"vehicles {', '.join(f'{v:.2f}' for v in an['vehicles'])}"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run ``plan.py``; returns the exit code."""
    args = build_parser().parse_args(argv)
    err = sys.stderr
    try:
        scenario = load_scenario(args.scenario)
        registry.check_tables(scenario)
    except ScenarioError as exc:
        print(f"error: {exc}", file=err)
        return EXIT_BAD_INPUT
    if args.runs < 2:
        print("error: --runs must be at least 2", file=err)
        return EXIT_BAD_INPUT
    if args.out.exists() and not args.out.is_dir():
        print(f"error: --out {args.out} exists and is not a directory", file=err)
        return EXIT_BAD_INPUT

    from tqdm import tqdm

    plan = registry.get(args.planner)
    with tqdm(total=1.0, desc=f"planning ({args.planner})", disable=args.quiet, file=err,
              bar_format="{desc}: {percentage:3.0f}% {postfix}") as bar:  # fmt: skip

        def progress(fraction: float, message: str) -> None:
            bar.n = min(max(fraction, 0.0), 1.0)
            bar.set_postfix_str(message, refresh=True)

        try:
            result = plan(scenario, seed=args.seed, time_limit=args.time_limit, progress=progress)
        except (PlanningError, TrajectoryError, ScenarioError) as exc:
            bar.close()
            print(f"error: {exc}", file=err)
            return EXIT_BAD_INPUT
        progress(1.0, "done")
    if not result.solved or result.trajectory is None:
        print(f"error: {no_plan_message(args.planner, result, args.time_limit)}", file=err)
        return EXIT_NO_PLAN
    traj = result.trajectory

    from planner.evaluation.metrics import plan_metrics
    from planner.evaluation.montecarlo import evaluate

    with tqdm(total=args.runs, desc="Monte Carlo", unit="run", disable=args.quiet, file=err) as bar:
        evaluation = evaluate(traj, scenario, runs=args.runs, seed=args.seed, progress=bar.update)

    metrics = plan_metrics(args.planner, scenario, args.seed, result, evaluation)
    args.out.mkdir(parents=True, exist_ok=True)
    _atomic_write(args.out / "trajectory.json", json.dumps(traj.to_dict()))
    _atomic_write(args.out / "metrics.json", json.dumps(metrics, indent=2))
    written = [args.out / "trajectory.json", args.out / "metrics.json"]
    if not args.no_plots:
        from planner.app.figures import save_figures

        written += save_figures(args.out, evaluation, traj, scenario, result.info)
    print(_summary(metrics))
    print("\nwrote " + ", ".join(str(p) for p in written))
    return EXIT_OK
