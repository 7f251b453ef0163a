"""Do the planners stop on time?  Wall time of every planner, the pipeline and refine.

For each scenario of ``--scenarios`` and each limit of ``--limits`` [s], times one
call (seed ``--seed``) of

- every registered planner, ``registry.get(name)(scenario, seed=…, time_limit=T)``
  (a planner that cannot plan the scenario, e.g. a family through an obstacle,
  counts if it returned or raised on time);
- the default pipeline, ``planner.pipeline.plan("rrt-cost", …, refine=True)``
  (what ``python plan.py`` runs);
- :func:`planner.refine.refine` of the ``straight`` plan (where it is valid), with
  the default knots and with knots of 0.5 s (the finest a 0.1 s clock allows is
  0.5 s: 5 steps);

and reports each call's wall time against the allowance: a call is on time if it
ends within ``T + max(5 % of T, 0.1 s)``.  Every kernel is compiled or loaded
before the first clock starts (:func:`planner.app.warm.prepare_kernels`), as
``plan.py`` does.  The machine's load average is written beside the table: on a
shared machine a budget buys less CPU, and an overrun measured under load says
how long one indivisible piece of work took, not only how the code keeps time.

Usage::

    python examples/time_limits.py [--scenarios thesis examples/scenarios/obstacles.toml
        examples/scenarios/team_beacon.toml] [--limits 0.1 0.5 1 2] [--seed 1]
        [--planners NAME …] [--out out/time_limits] [--results docs/results/time_limits.md]

About 2 minutes with the defaults.  Writes ``time_limits.json`` and
``time_limits.md`` to ``--out`` as one set (:class:`planner.app.output.OutputSet`)
and the table to ``--results``.  Bad input is one ``error:`` line and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import planner
from planner import pipeline, registry
from planner.app.output import OutputSet
from planner.app.scripts import EXIT_OK, OneLineParser, exit_code, positive_float, positive_int
from planner.app.studies import json_safe, write_new
from planner.refine import RefineParams, plan_problems, refine
from planner.registry import PlanningError

#: Scenarios timed by default.
SCENARIOS = ("thesis", "examples/scenarios/obstacles.toml", "examples/scenarios/team_beacon.toml")
#: A call is on time if it ends within ``T + max(SLACK_SHARE T, SLACK_S)``.
SLACK_SHARE = 0.05
SLACK_S = 0.1


def allowance(limit: float) -> float:
    """Seconds a call may overrun a limit of ``limit`` [s]: ``max(5 % of it, 0.1 s)``."""
    return max(SLACK_SHARE * limit, SLACK_S)


def build_parser() -> OneLineParser:
    """The command line (module docstring)."""
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    p.add_argument("--limits", nargs="+", type=positive_float, default=[0.1, 0.5, 1.0, 2.0])
    p.add_argument("--seed", type=positive_int, default=1)
    p.add_argument("--planners", nargs="+", default=None, metavar="NAME",
                   help="registered planners timed (default: all)")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("out/time_limits"))
    p.add_argument("--results", type=Path, default=Path("docs/results/time_limits.md"))
    return p


def timed(call) -> tuple[float, str]:
    """Wall time of ``call()`` [s] and how it ended (``plan``, ``no plan`` or the error)."""
    t0 = time.perf_counter()
    try:
        out = call()
    except PlanningError as e:
        return time.perf_counter() - t0, f"refused: {str(e).splitlines()[0][:60]}"
    wall = time.perf_counter() - t0
    solved = getattr(out, "solved", True)
    return wall, "plan" if solved else "no plan"


def calls(scenario, limit: float, seed: int, names: list[str]):
    """``(what, callable)`` of every call timed on ``scenario`` at ``limit``."""
    for name in names:
        yield name, lambda n=name: registry.get(n)(scenario, seed=seed, time_limit=limit)
    yield (
        "pipeline (rrt-cost+refine)",
        lambda: pipeline.plan("rrt-cost", scenario, seed=seed, time_limit=limit),
    )
    try:
        straight = registry.get("straight")(scenario, seed=seed, time_limit=1.0).trajectory
    except PlanningError:
        return
    if straight is None or plan_problems(straight, scenario):
        return
    yield "refine (straight)", lambda: refine(straight, scenario, limit)
    fine = RefineParams(knot_times=(0.5,))
    yield "refine (straight, knots 0.5 s)", lambda: refine(straight, scenario, limit, fine)


def run(args: argparse.Namespace) -> int:
    """Every call, then the files."""
    from planner.app.warm import prepare_kernels

    names = args.planners or registry.names()
    unknown = [n for n in names if n not in registry.names()]
    if unknown:
        raise ValueError(f"unknown planner {unknown[0]!r}; expected one of {registry.names()}")
    scenarios = [planner.load_scenario(s) for s in args.scenarios]
    rows = []
    with OutputSet.open(args.out) as out:
        prepare_kernels()
        load = [os.getloadavg()[0]]
        for scenario in scenarios:
            for limit in args.limits:
                for what, call in calls(scenario, limit, args.seed, names):
                    wall, how = timed(call)
                    over = wall - limit
                    rows.append({
                        "scenario": scenario.name, "limit_s": limit, "call": what,
                        "wall_s": wall, "overrun_s": over, "allowance_s": allowance(limit),
                        "on_time": over <= allowance(limit), "ended": how,
                    })  # fmt: skip
                    print(f"{scenario.name} {limit:g} s {what}: {wall:.3f} s ({how})", flush=True)
            load.append(os.getloadavg()[0])
        table = markdown(rows, load, args)
        write_new(out.staging / "time_limits.json", json.dumps(json_safe(rows), indent=1))
        write_new(out.staging / "time_limits.md", table)
        out.commit()
    args.results.write_text(table)
    print(table)
    return EXIT_OK


def markdown(rows: list[dict], load: list[float], args: argparse.Namespace) -> str:
    """The late calls, then the longest overrun of each call kind."""
    late = [r for r in rows if not r["on_time"]]
    lines = [
        "# Time limits",
        "",
        f"Written by `python examples/time_limits.py` (seed {args.seed}, limits "
        f"{', '.join(f'{t:g}' for t in args.limits)} s).  A call is on time if it ends "
        "within T + max(5 % of T, 0.1 s).  One-minute load average during the run: "
        f"{min(load):.1f}–{max(load):.1f} on {os.cpu_count()} cores.",
        "",
        f"{len(rows) - len(late)} of {len(rows)} calls on time.",
        "",
        "| call | scenario | limit [s] | wall [s] | overrun [s] | allowance [s] | ended |",
        "|---|---|---|---|---|---|---|",
    ]
    worst: dict[str, dict] = {}
    for r in rows:
        if r["call"] not in worst or r["overrun_s"] > worst[r["call"]]["overrun_s"]:
            worst[r["call"]] = r
    for r in sorted(worst.values(), key=lambda r: -r["overrun_s"]):
        mark = "" if r["on_time"] else " **late**"
        lines.append(
            f"| {r['call']} | {r['scenario']} | {r['limit_s']:g} | {r['wall_s']:.3f} | "
            f"{r['overrun_s']:+.3f}{mark} | {r['allowance_s']:.3f} | {r['ended']} |"
        )
    lines += ["", "Each call's longest overrun over the scenarios and limits (negative: early)."]
    if late:
        lines += ["", "Late calls:", ""]
        lines += [
            f"- {r['call']} on {r['scenario']} at {r['limit_s']:g} s: {r['wall_s']:.3f} s"
            for r in late
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` and run; bad input is one ``error:`` line and exit 2."""
    args = build_parser().parse_args(argv)
    return exit_code(lambda: run(args))


if __name__ == "__main__":
    raise SystemExit(main())
