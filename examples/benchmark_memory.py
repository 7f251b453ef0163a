"""Peak memory and throughput of the Monte Carlo evaluator against the number of runs.

Each measurement runs in a fresh child process (so its peak resident set size is
its own): it loads the thesis preset, plans ``straight``, compiles the kernel
(:func:`estimation.montecarlo.warm_up`), then times
:func:`planner.evaluation.montecarlo.evaluate` with ``runs`` runs and reads the
child's peak RSS (``ru_maxrss``) at the end.  The RSS includes the interpreter,
numpy, numba, OMPL and the compiled kernel (about 0.4 GB before any run).

``--tree`` measures another checkout of the project the same way (its packages
first on ``sys.path``), e.g. an older commit made with ``git worktree add``, so
the two can be compared in one session on the same machine load::

    python examples/benchmark_memory.py --runs 1000 10000 100000
    python examples/benchmark_memory.py --runs 1000 10000 --tree /work/old_D

Targets (issue 11): peak RSS under 1 GB at 100 000 runs; throughput within 10 %
of the evaluator before streaming.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from planner.app.scripts import OneLineParser, exit_code, positive_int

ROOT = Path(__file__).resolve().parents[1]

#: Run in the child: plan, warm up, evaluate, report one JSON line.
CHILD = """
import json, resource, sys, time
import planner
from estimation import montecarlo
from planner.evaluation.montecarlo import evaluate
from planner.registry import get

runs = int(sys.argv[1])
scenario = planner.load_scenario("thesis")
plan = get("straight")(scenario, seed=1, time_limit=5.0)
montecarlo.warm_up()
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
ev = evaluate(plan.trajectory, scenario, runs=runs, seed=1)
seconds = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"runs": runs, "seconds": seconds, "peak_rss_kb": peak,
                  "rss_before_kb": before, "package": planner.__file__,
                  "mean_error": ev.metrics["final_error"][0]["mean"]}))
"""


def measure(runs: int, tree: Path) -> dict:
    """One child process: evaluate ``runs`` runs of the thesis plan with the code in ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(runs)],
        cwd=tree,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Measure and print one row per run count."""
    p = OneLineParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=positive_int, nargs="+", default=[1000, 10000, 100000])
    p.add_argument("--tree", type=Path, default=ROOT, help="checkout to measure (default: this)")
    args = p.parse_args(argv)
    tree = args.tree.resolve()
    print(f"code measured: {tree}")
    print(f"{'runs':>8}{'time [s]':>10}{'runs/s':>10}{'RSS before [MB]':>17}{'peak RSS [MB]':>15}")
    for runs in args.runs:
        row = measure(runs, tree)
        if not row["package"].startswith(str(tree)):
            raise SystemExit(f"measured {row['package']}, not the checkout {tree}")
        print(
            f"{runs:>8}{row['seconds']:>10.2f}{runs / row['seconds']:>10.0f}"
            f"{row['rss_before_kb'] / 1024:>17.0f}{row['peak_rss_kb'] / 1024:>15.0f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(exit_code(main))
