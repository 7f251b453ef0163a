"""What a new user's first ``plan.py`` costs: a cold run against a warm one, in one session.

Runs ``python plan.py ARGS --out …`` twice in a child process, with kernel and
numba caches of its own (``COOPNAV_CACHE_DIR``, ``NUMBA_CACHE_DIR`` in a fresh
temporary folder, so nothing this machine compiled before is seen): first cold
(the kernels compile, as on a fresh install), then warm (they load from the
caches the first run wrote).  With ``--clone`` the command runs from a fresh
``git clone`` of this checkout's ``HEAD`` (no ``.pyc`` of the project's own;
the interpreter and its installed packages are this one's).  Each run's wall
time, its CPU time (the child and every process it waited for: the Monte
Carlo kernel compiles in a grandchild), the compile estimate it printed, and
its plan (planning time, predicted final error [m]) are recorded; the issue's
target is a cold wall time of at most 25 s, planning as well as a warm run.

Usage::

    python examples/cold_start.py [--clone] [--repeats 1]
        [--out examples/output/cold_start] [-- PLAN.PY ARGUMENTS]

Writes ``OUT/cold_start.json`` and prints one line per run.  The machine's load
average is recorded with each run: the wall time of a compile on a shared
machine says as much about the load as about the code.
"""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from planner.app.scripts import OneLineParser, positive_int

ROOT = Path(__file__).resolve().parents[1]
#: The line ``plan.py`` prints before a cold compile (``planner.app.warm``).
_ESTIMATE = re.compile(r"compiling the \S+ estimation kernels once .*about (\d+) s")


def _children_cpu() -> float:
    """CPU seconds (user + system) of every child process waited for so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def estimate_of(log: str) -> float | None:
    """The compile estimate [s] ``plan.py`` printed in ``log``, or None (nothing compiled)."""
    found = _ESTIMATE.search(log)
    return float(found.group(1)) if found else None


def run_once(source: Path, caches: Path, out: Path, args: list[str]) -> dict:
    """One ``plan.py`` run from ``source`` with the caches under ``caches``; its measures."""
    env = {
        **os.environ,
        "COOPNAV_CACHE_DIR": str(caches / "kernels"),
        "NUMBA_CACHE_DIR": str(caches / "numba"),
        "PYTHONPATH": os.pathsep.join(p for p in (str(source), os.environ.get("PYTHONPATH")) if p),
    }
    load = os.getloadavg()
    cpu, wall = _children_cpu(), time.perf_counter()
    done = subprocess.run(
        [sys.executable, "plan.py", *args, "--out", str(out)],
        cwd=source, env=env, capture_output=True, text=True,
    )  # fmt: skip
    wall, cpu = time.perf_counter() - wall, _children_cpu() - cpu
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"plan.py exited with {done.returncode}: {last}")
    metrics = json.loads((out / "metrics.json").read_text())
    info = metrics.get("plan_info", {})
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "load_average_before": list(load),
        "load_average_after": list(os.getloadavg()),
        "compile_estimate_s": estimate_of(done.stdout + done.stderr),
        "planner": metrics["planner"],
        "planning_time_s": metrics["planning_time_s"],
        "predicted_cost_m": info.get("predicted_cost"),
        "mc_mean_m": sum(v["mean"] for v in metrics["final_error"]) / len(metrics["final_error"]),
    }


def measure(args: list[str], clone: bool, repeats: int) -> dict:
    """``repeats`` pairs of a cold and a warm run, each pair with caches of its own."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="coopnav-cold-") as tmp:
        source = ROOT
        if clone:
            source = Path(tmp) / "clone"
            subprocess.run(["git", "clone", "-q", str(ROOT), str(source)], check=True)
        for i in range(repeats):
            caches = Path(tmp) / f"caches-{i}"
            for kind in ("cold", "warm"):
                row = run_once(source, caches, Path(tmp) / f"out-{i}-{kind}", args)
                rows.append({"repeat": i + 1, "run": kind, **row})
                print(
                    f"{kind} {i + 1}: {row['wall_s']:.1f} s wall, {row['cpu_s']:.1f} s CPU "
                    f"(estimate {row['compile_estimate_s']}), planned in "
                    f"{row['planning_time_s']:.2f} s to {row['predicted_cost_m']:.3f} m "
                    f"(MC mean {row['mc_mean_m']:.2f} m), load "
                    f"{row['load_average_before'][0]:.1f} -> {row['load_average_after'][0]:.1f}",
                    flush=True,
                )
            shutil.rmtree(caches, ignore_errors=True)
    return {"command": ["plan.py", *args], "clone": clone, "cores": os.cpu_count(), "runs": rows}


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (2 for a usage error, 1 if a run failed)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    extra: list[str] = []
    if "--" in argv:
        cut = argv.index("--")
        argv, extra = argv[:cut], argv[cut + 1 :]
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clone", action="store_true", help="run from a fresh git clone of HEAD")
    parser.add_argument("--repeats", type=positive_int, default=1, help="cold/warm pairs")
    parser.add_argument("--out", type=Path, default=ROOT / "examples" / "output" / "cold_start")
    args = parser.parse_args(argv)
    if "--out" in extra:
        parser.error("plan.py's --out is this script's own; pass --out before the --")
    try:
        result = measure(extra, args.clone, args.repeats)
    except (RuntimeError, subprocess.CalledProcessError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "cold_start.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out / 'cold_start.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
