"""Run the same plans in two checkouts of coopnav and compare their metrics.json, number by number.

How a refactoring shows "the same numbers as before": check the old code out
in a worktree (``git worktree add ../old <commit>``), then::

    python examples/compare_checkouts.py ../old . [--runs 300] [--out DIR]

Each case runs ``plan.py`` in each checkout (its own ``PYTHONPATH``): the four
families on the thesis preset, the three tree planners capped by
``max_iterations`` (so the plan does not depend on the machine's speed) without
refinement, and ``straight`` on the team-with-a-beacon and limited-range
scenarios.  Prints, per case, the largest relative difference over every
floating-point value of ``metrics.json`` except wall-clock times, and exits 1
when one exceeds ``--rtol`` (default 1e-9).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from planner.app.scripts import OneLineParser, exit_code, positive_float, positive_int

CAPPED = """name = "capped"
[planners.rrt-cost]
max_iterations = 40
[planners.rrt]
max_iterations = 60
[planners.rrt-iterative]
max_iterations = 30
"""


def cases(capped: Path) -> list[tuple[str, list[str]]]:
    """``(name, plan.py arguments)`` of every case."""
    out = [
        (f, ["--planner", f]) for f in ("straight", "sine-inphase", "sine-outphase", "sine-diff")
    ]
    out += [
        (p, ["--planner", p, "--no-refine", "--scenario", str(capped), "--time-limit", "600"])
        for p in ("rrt-cost", "rrt", "rrt-iterative")
    ]
    for name in ("team_beacon", "limited_range"):
        out.append(
            (name, ["--planner", "straight", "--scenario", f"examples/scenarios/{name}.toml"])
        )
    return out


def flat(d: object, prefix: str = "") -> dict[str, object]:
    """Every leaf of a JSON value by its dotted path."""
    if isinstance(d, dict):
        return {k2: v for k, v in d.items() for k2, v in flat(v, f"{prefix}.{k}").items()}
    if isinstance(d, list):
        return {k2: v for i, v in enumerate(d) for k2, v in flat(v, f"{prefix}[{i}]").items()}
    return {prefix: d}


def run(checkout: Path, args: list[str], out: Path, runs: int) -> dict[str, object]:
    """``plan.py`` of ``checkout`` with ``args``; its metrics.json, flattened."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    cmd = [sys.executable, str(checkout / "plan.py"), *args, "--runs", str(runs), "--out",
           str(out), "--no-plots", "--quiet"]  # fmt: skip
    done = subprocess.run(cmd, cwd=checkout, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"error: {checkout}: {' '.join(args)}: {done.stderr.strip()}")
    return flat(json.loads((out / "metrics.json").read_text()))


def worst(a: dict[str, object], b: dict[str, object]) -> tuple[float, str]:
    """Largest relative difference of the floats both have (times left out), and where."""
    diff, where = 0.0, ""
    for k, v in a.items():
        w = b.get(k)
        if isinstance(v, float) and isinstance(w, float) and "time" not in k:
            r = abs(v - w) / max(abs(v), 1e-300)
            if r > diff:
                diff, where = r, k
    return diff, where


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("old", type=Path, help="the reference checkout")
    p.add_argument("new", type=Path, help="the checkout under test")
    p.add_argument("--runs", type=positive_int, default=300, help="Monte Carlo runs per case")
    p.add_argument("--rtol", type=positive_float, default=1e-9, help="largest relative difference")
    args = p.parse_args(argv)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        capped = Path(tmp) / "capped.toml"
        capped.write_text(CAPPED)
        for name, plan_args in cases(capped):
            a = run(args.old.resolve(), plan_args, Path(tmp) / f"old-{name}", args.runs)
            b = run(args.new.resolve(), plan_args, Path(tmp) / f"new-{name}", args.runs)
            diff, where = worst(a, b)
            missing = sorted(set(a) - set(b))
            bad += diff > args.rtol or bool(missing)
            print(f"{name:15s} max relative difference {diff:.2e} ({where or '-'})"
                  + (f"; keys only in old: {missing[:3]}" if missing else ""))  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
