"""Command line: plan, evaluate by Monte Carlo, write metrics, trajectory and figures.

``main(argv) -> int`` returns the exit code:

- 0: success; the output set is in ``--out``.
- 1: no plan: none found within the time limit, or one found and rejected (the
  line says which constraint it breaks, or by how much it misses the deadline).
- 2: bad input: the scenario, its ``[planners.*]`` tables, the arguments, an
  ``--out`` that cannot take the outputs (checked before any work), another run
  writing the same ``--out``, or Monte Carlo statistics that are not finite.
- 130: interrupted (Ctrl-C, SIGINT).

Each of these ends with one line on stderr (``error: …`` or ``interrupted``), no
traceback, and ``--out`` as it was.  Only the errors above, which the code raises
on purpose (:class:`ScenarioError`, :class:`PlanningError`,
:class:`TrajectoryError`, :class:`EvaluationError`, :class:`OutputError`), become
one line: any other exception is a bug and keeps its traceback (exit 1, Python's),
so that it can be seen and reported; ``--out`` is then left as it was too.

The outputs (``trajectory.json``, ``metrics.json``, ``runs.npz``, the figures) are one set,
written aside and swapped in whole (:mod:`planner.app.output` states the exact
guarantees): at every instant ``--out`` holds either the previous complete set or
the new one, and the new set holds only what this run produced.  Output files get
the mode ``open`` gives them (``0666 & ~umask``: 0644 under the usual umask 022),
figures and JSON alike.

``runs.npz`` (numpy's ``savez``, uncompressed, numeric arrays only, so
``np.load(path)`` needs no ``allow_pickle``) holds every Monte Carlo run's final
errors and NEES, and the seed, runs, block size, steps and measurement rows that
fix each run's noise draws; ``metrics.json``'s error statistics and ANEES follow
from it (:meth:`planner.evaluation.montecarlo.Evaluation.run_arrays` lists the
keys and how; the evaluator's module docstring says when run r of two plans
shares its draws).  It is written with or without ``--no-plots``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from estimation.filters import filter_names
from estimation.plugins import PluginError
from planner import registry
from planner.app import logs
from planner.app.output import OutputError, OutputSet
from planner.app.studies import write_new
from planner.costs import cost_names
from planner.evaluation.errors import EvaluationError, check_runs
from planner.problem.scenario import PRESETS, ScenarioError, load_scenario
from planner.problem.trajectory import TrajectoryError
from planner.registry import PlanningError, PlanResult

if TYPE_CHECKING:
    from planner.evaluation.montecarlo import Evaluation
    from planner.problem.scenario import Scenario
    from planner.problem.trajectory import Trajectory

EXIT_OK, EXIT_NO_PLAN, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Largest --seed: seeds are unsigned 64-bit integers (numpy, OMPL).
MAX_SEED = 2**64 - 1


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help that shows each option's default (``(default: 5.0)``), except ``None`` and flags."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "%(default)" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        if isinstance(action, argparse._CountAction | argparse._VersionAction):
            return text
        return super()._get_help_string(action)


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit 2, like every bad input.

    Its help shows the defaults (:class:`HelpFormatter`).
    """

    def __init__(self, *args, **kwargs) -> None:  # noqa: ANN002, ANN003
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:
        """Print ``error: message`` (as every bad input does) and exit 2."""
        self.exit(EXIT_BAD_INPUT, f"error: {message}\n")


def positive_int(text: str) -> int:
    """An argparse type: an integer ≥ 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _seed(text: str) -> int:
    value = positive_int(text)
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected an integer in [1, 2**64 - 1], got {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan  # not a number: the same one line as any other bad value
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def build_parser(prog: str = "plan.py") -> argparse.ArgumentParser:
    """The ``plan.py`` / ``coopnav plan`` argument parser (choices come from the registry)."""
    names = registry.names()
    p = OneLineParser(
        prog=prog,
        description="Plan paths for a team of cooperating Dubins vehicles and evaluate the "
        "navigation error at the goal by Monte Carlo.",
        epilog=f"costs ([planners.NAME.cost] mode): {', '.join(cost_names())}",
    )
    p.add_argument(
        "--scenario",
        default="thesis",
        help=f"TOML file or preset ({', '.join(PRESETS)})",
    )
    p.add_argument(
        "--planner",
        default=None,
        choices=names,
        metavar="NAME",
        help=f"one of: {', '.join(names)}; default: {registry.default_planner()} with --refine",
    )
    p.add_argument(
        "--refine",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="refine the plan by trajectory optimisation within the same --time-limit "
        "(default: on without --planner, off with it)",
    )
    p.add_argument(
        "--runs", type=positive_int, default=1000, help="Monte Carlo runs (2 to 10 000 000)"
    )
    p.add_argument(
        "--seed", type=_seed, default=1, help="seed (1 to 2**64 - 1) of planner and noise"
    )
    p.add_argument(
        "--time-limit", type=positive_float, default=5.0,
        help="planning time [s], search and refinement together",
    )  # fmt: skip
    p.add_argument(
        "--filter", default=None, choices=filter_names(), metavar="NAME",
        help=f"one of: {', '.join(filter_names())}; default: the scenario's [filter] kind",
    )  # fmt: skip
    p.add_argument(
        "--bound", action="store_true",
        help="also the posterior Cramér–Rao bound of the final positions (metrics.json filters)",
    )  # fmt: skip
    p.add_argument(
        "--smoother-runs", type=positive_int, default=None, metavar="N",
        help="also the GTSAM batch smoother on the first N Monte Carlo runs (metrics.json "
        "filters.smoother; needs coopnav[smoother])",
    )  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument(
        "--animation", action="store_true",
        help="also write flight.gif: run 1 animated, 3σ ellipses, range links lit (a few s)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bars; log level error")
    logs.add_arguments(p)
    return p


def no_plan_message(planner: str, result: PlanResult, time_limit: float) -> str:
    """Why ``result`` is not a plan, in one line.

    A planner that found a path and rejected it says which constraints the path
    breaks (``info["violations"]``: obstacle, workspace, separation, limits, or
    by how much it misses the deadline); one that gave up says why
    (``info["reason"]``, e.g. a family whose time limit ended before its paths were
    built); otherwise no path was found in time.
    """
    problems = result.info.get("violations", [])
    if result.trajectory is not None and problems:
        return f"{planner} found a path but rejected it: " + "; ".join(problems)
    if result.info.get("reason"):  # a planner that says why it has nothing
        return f"{planner} found no plan: {result.info['reason']}"
    iterations = result.info.get("iterations")
    budget = f"{time_limit:g} s" + (f" ({iterations} iterations)" if iterations else "")
    return f"{planner} found no path to the goals within {budget}"


def _anees_text(value: float | None, bounds: list[float] | None, dof: float, n: int) -> str:
    """``full state 5.98 (95% bounds [5.89, 6.11]: consistent)``, or why there is none.

    The degrees of freedom are shown when some state is known exactly (fewer than 3N).
    """
    if value is None or bounds is None:
        return "full state n/a (the whole state is known exactly)"
    lo, hi = bounds
    verdict = "consistent" if lo <= value <= hi else (
        "overconfident" if value > hi else "conservative"
    )  # fmt: skip
    rank = "" if dof == 3 * n else f", {dof:g} dof"
    return f"full state {value:.2f} (95% bounds [{lo:.2f}, {hi:.2f}]{rank}: {verdict})"


def _summary(metrics: dict) -> str:
    fe, dr = metrics["final_error"], metrics["dead_reckoning_final_error"]
    an = metrics["anees"]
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
            # each value after a space: a wide number still stands apart from the next
            f"{'vehicle ' + str(i + 1):<18} {e['mean']:>8.2f} {e['var']:>9.2f} {e['rmse']:>8.2f}"
            f" {e['p95']:>8.2f} {metrics['predicted_final_rmse'][i]:>11.2f} {dr[i]['mean']:>11.2f}"
        )
    lines.append("")
    per = ", ".join("n/a" if v is None else f"{v:.2f}" for v in an["vehicles"])
    full = _anees_text(an["full"], an["bounds95"]["full"], an["dof"]["full"], len(fe))
    lines.append(f"ANEES {full}; vehicles {per}")
    return "\n".join(lines)


#: The errors that are bad input, not bugs: one line on stderr and exit 2.
KNOWN_ERRORS = (
    ScenarioError, PlanningError, TrajectoryError, EvaluationError, OutputError, PluginError
)  # fmt: skip


def exit_code(body: Callable[[], int]) -> int:
    """``body()``'s exit code; a known error is one ``error:`` line and 2, Ctrl-C 130.

    The one rule of every command (``plan.py``, the sweep, the reproduction): any
    other exception is a bug and keeps its traceback.
    """
    try:
        return body()
    except KNOWN_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def main(argv: list[str] | None = None, prog: str = "plan.py") -> int:
    """Run ``plan.py`` (``coopnav plan``); returns the exit code (module docstring)."""

    def body() -> int:
        # the parser lists the plug-ins: a broken one is bad input (PluginError, one line)
        args = _arguments(build_parser(prog), argv)
        logs.configure(logs.level_of(args))
        with logs.ompl_messages():
            return _run(args)

    return exit_code(body)  # Ctrl-C while parsing too


def _arguments(parser: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace:
    """The parsed arguments, defaults resolved (bad ones: argparse's one line and exit 2)."""
    args = parser.parse_args(argv)
    if args.refine is None:  # the default pipeline: the best planner, refined
        args.refine = args.planner is None
    if args.planner is None:
        args.planner = registry.default_planner()
    return args


def _run(args: argparse.Namespace) -> int:
    """Load, check ``--out``, plan, evaluate, write the set; the known errors propagate."""
    scenario = load_scenario(args.scenario)
    if args.filter is not None:
        scenario = with_filter(scenario, args.filter)
    registry.check_tables(scenario, args.planner)
    if not scenario.is_planar and args.animation:  # the animation is planar so far
        raise ScenarioError(
            f"{scenario.source}: vehicles: the animation (--animation) is planar so far and "
            "the team has an airplane; leave out --animation"
        )
    logs.LOGGER.info("scenario %s (%s): %d vehicles", scenario.name, scenario.source,
                     scenario.n_vehicles)  # fmt: skip

    check_runs(args.runs, "--runs")
    if args.smoother_runs:
        from planner.evaluation.smoothing import check_smoother_runs

        check_smoother_runs(args.smoother_runs, args.runs, "--smoother-runs", scenario)
        try:
            import gtsam  # noqa: F401
        except ImportError:
            print("error: --smoother-runs needs gtsam: pip install 'coopnav[smoother]'",
                  file=sys.stderr)  # fmt: skip
            return EXIT_BAD_INPUT
    from planner.app.warm import plan_kernels

    say = None if args.quiet else lambda m: print(m, file=sys.stderr, flush=True)
    # --out checked and locked before any work; the planners' kernels compiled or loaded
    # before the planning clock, the evaluator's before the evaluation (saying so if compiling)
    with (
        OutputSet.open(args.out) as out,
        plan_kernels(say, scenario.filter_kind, lambda: _preload(args)) as monte_carlo,
    ):
        from planner.evaluation.metrics import plan_metrics

        result = _plan(args, scenario)
        if not result.solved or result.trajectory is None:
            message = no_plan_message(args.planner, result, args.time_limit)
            print(f"error: {message}", file=sys.stderr)
            return EXIT_NO_PLAN
        traj = result.trajectory
        monte_carlo()
        evaluation = _monte_carlo(args, traj, scenario)
        if args.smoother_runs:
            from planner.evaluation.smoothing import smoother_entry

            evaluation.metrics["filters"]["smoother"] = smoother_entry(
                traj, scenario, args.runs, args.seed, args.smoother_runs
            )
        from planner.pipeline import refined

        # refined, or the plan as it came (a pipeline short of time may give a start)
        name = f"{args.planner}+refine" if refined(result) else traj.planner or args.planner
        metrics = plan_metrics(name, scenario, args.seed, result, evaluation)
        write_new(out.staging / "trajectory.json", json.dumps(traj.to_dict(), allow_nan=False))
        write_new(out.staging / "metrics.json", json.dumps(metrics, indent=2, allow_nan=False))
        _write_arrays(out.staging / "runs.npz", evaluation.run_arrays())
        if not args.no_plots:
            from planner.app.figures import save_figures

            save_figures(out.staging, evaluation, traj, scenario, result.info, label=name)
        if args.animation:
            from planner.app.figures import save_animation

            save_animation(out.staging / "flight.gif", evaluation, traj, scenario, label=name)
        written = out.commit()
    print(_summary(metrics))
    print("\nwrote " + ", ".join(str(args.out / p.name) for p in written))
    return EXIT_OK


def _preload(args: argparse.Namespace) -> None:
    """Import what the run needs after its plan: the evaluator, the metrics, the figures.

    :func:`~planner.app.warm.plan_kernels` calls it while the kernels compile or
    load, so that on a cold start these imports (about a second) overlap the compile.
    """
    import planner.evaluation.metrics  # noqa: F401
    import planner.evaluation.montecarlo  # noqa: F401

    if not args.no_plots:
        from planner.app.figures import pyplot

        pyplot()


def with_filter(scenario: Scenario, name: str) -> Scenario:
    """``scenario`` with ``[filter] kind = name`` (``--filter``); ScenarioError if it cannot."""
    from planner.problem.derived import derive

    out = replace(scenario, filter_kind=name)
    try:
        _ = derive(out).config  # the filter's own check of the team (kept for every layer)
    except ValueError as e:
        raise ScenarioError(f"--filter {name}: {e}") from None
    return out


def _plan(args: argparse.Namespace, scenario: Scenario) -> PlanResult:
    """The planner's result, with a progress bar on stderr."""
    from tqdm import tqdm

    from planner import pipeline

    what = f"{args.planner} + refine" if args.refine else args.planner
    with tqdm(total=1.0, desc=f"planning ({what})", disable=args.quiet, file=sys.stderr,
              bar_format="{desc}: {percentage:3.0f}% {postfix}") as bar:  # fmt: skip

        def progress(fraction: float, message: str) -> None:
            bar.n = min(max(fraction, 0.0), 1.0)
            bar.set_postfix_str(message, refresh=True)

        result = pipeline.plan(
            args.planner, scenario, seed=args.seed, time_limit=args.time_limit,
            refine=args.refine, progress=progress,
        )  # fmt: skip
        progress(1.0, "done")
    return result


def _monte_carlo(args: argparse.Namespace, traj: Trajectory, scenario: Scenario) -> Evaluation:
    """The Monte Carlo evaluation, with a progress bar on stderr."""
    from tqdm import tqdm

    from planner.evaluation.montecarlo import evaluate

    with tqdm(total=args.runs, desc="Monte Carlo", unit="run", disable=args.quiet,
              file=sys.stderr) as bar:  # fmt: skip
        return evaluate(traj, scenario, runs=args.runs, seed=args.seed, progress=bar.update,
                        bound=args.bound)  # fmt: skip


def _write_arrays(path: Path, arrays: dict) -> None:
    """Write ``arrays`` to a new ``.npz`` file ``path`` (``np.savez``: uncompressed, no pickles)."""
    import numpy as np

    with open(path, "xb") as fh:
        np.savez(fh, **arrays)
