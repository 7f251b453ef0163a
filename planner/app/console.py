"""The ``coopnav`` command: one entry point, a subcommand per tool.

``coopnav COMMAND [ARGS]`` runs the command's own ``main(ARGS)``; each command's
``--help`` lists its flags with their defaults:

- ``plan``: plan, evaluate by Monte Carlo, write ``out/`` (:mod:`planner.app.cli`);
- ``sweep``: a grid of scenario values × planners × seeds (:mod:`planner.app.sweep`);
- ``benchmark``: planners against the families, or OMPL's Benchmark
  (:mod:`planner.app.benchmark_planners`);
- ``reproduce``: thesis chapter 4, every row and figure type (:mod:`planner.app.reproduce`);
- ``observability``: ranks, Gramians and verdicts (:mod:`planner.app.observability_report`);
- ``consistency``: the EKF's ANEES over the flight (:mod:`planner.app.consistency`);
- ``warm``: compile every estimation kernel once, in parallel (:mod:`planner.app.warm`).

``coopnav plan`` is ``python plan.py``: the same parser (but its name), the same
outputs and exit codes.  ``coopnav --version`` prints the installed version;
``-v`` / ``--log-level`` before the command set the log level of
``logging.getLogger("coopnav")`` and of OMPL's messages (:mod:`planner.app.logs`);
``plan`` also takes them after the command.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from importlib import metadata

from planner.app import logs
from planner.app.cli import OneLineParser

#: Command → (module whose ``main(argv, prog)`` runs it, one-line summary).
COMMANDS = {
    "plan": ("planner.app.cli", "plan, evaluate by Monte Carlo, write metrics, runs, figures"),
    "sweep": ("planner.app.sweep", "a grid of scenario values × planners × seeds (Dask)"),
    "benchmark": (
        "planner.app.benchmark_planners",
        "planners against the families; --ompl-benchmark: OMPL's Benchmark and Planner Arena",
    ),
    "reproduce": ("planner.app.reproduce", "thesis chapter 4: Tables 4.1, 4.2 and figures"),
    "observability": (
        "planner.app.observability_report",
        "observability: Lie rank, Gramians, their Monte Carlo check",
    ),
    "consistency": ("planner.app.consistency", "the EKF's ANEES along the thesis families"),
    "warm": ("planner.app.warm", "compile every estimation kernel once, on every core"),
}


def version() -> str:
    """The installed distribution's version (``unknown`` when run from an uninstalled tree)."""
    try:
        return metadata.version("coopnav")
    except metadata.PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """``coopnav [--version] [-v] [--log-level L] COMMAND ...``."""
    width = max(map(len, COMMANDS))
    listing = "\n".join(f"  {name:<{width}}  {summary}" for name, (_, summary) in COMMANDS.items())
    p = OneLineParser(
        prog="coopnav",
        description="Observability-aware path planning for cooperating Dubins vehicles "
        "without GPS, evaluated by Monte Carlo.",
        epilog=f"commands:\n{listing}\n\n'coopnav COMMAND --help' shows a command's flags.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"coopnav {version()}")
    logs.add_arguments(p)
    p.add_argument("command", choices=list(COMMANDS), metavar="COMMAND", help="see below")
    p.add_argument("args", nargs=argparse.REMAINDER, help="the command's arguments")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run ``coopnav``; returns the command's exit code."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    logs.configure(logs.level_of(args))
    module = importlib.import_module(COMMANDS[args.command][0])
    rest = list(args.args)
    if args.command == "plan":  # plan reads the log flags itself: pass the global ones on
        if args.log_level:
            rest = ["--log-level", args.log_level, *rest]
        elif args.verbose:
            rest = ["-" + "v" * args.verbose, *rest]
        return module.main(rest, prog="coopnav plan")
    with logs.ompl_messages():
        return module.main(rest, prog=f"coopnav {args.command}")


if __name__ == "__main__":
    sys.exit(main())
