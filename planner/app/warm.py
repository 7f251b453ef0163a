"""Every compiled kernel a command uses, compiled or loaded before its planning clock.

The estimation kernels are numba functions generated once per set of registered
parts (:mod:`estimation.compiled`) and cached on disk beside their source.  A
fresh install compiles them on the first run: the batch covariance rollout the
planners, costs and refiner use, the refiner's kinematics, and the Monte Carlo
kernel of the evaluator, each tens of seconds of CPU.  :func:`prepare_kernels`
does all of that before ``plan.py`` starts its clock, and says so:

* a marker file beside the generated kernels (:func:`marker`, one per kernel
  module, numba version and machine) records a completed warm-up; without it the
  command prints one line, "compiling the estimation kernels once …, about N s";
* the Monte Carlo kernel is compiled in a child process (numba writes its cache)
  while this one compiles the rollout and the kinematics, so on two cores the
  two compilations overlap; this process then loads the Monte Carlo kernel from
  the cache (or compiles it itself if the child failed);
* the planning clock starts only after both are done, so the first run plans as
  a warm one does.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

#: CPU seconds of a cold compile of every kernel: with an empty kernel cache, ``python
#: plan.py --scenario examples/scenarios/air_pair.toml --runs 100 --no-plots`` on an idle
#: 2-core machine took 212 s of CPU and 129 s of wall time, of which about 7 s planning
#: and Monte Carlo (2026-12-23, after the iterated InEKF and the 3-D refiner landed).
#: The basis of the estimate shown.
COMPILE_CPU_S = 205.0
#: Cores the compile keeps busy on a 2-core machine (the same run: 212 s CPU / 129 s wall).
COMPILE_PARALLELISM = 1.6
#: What the child process runs: compile (or load) the Monte Carlo kernel of filter ``argv[1]``.
_CHILD = "import sys; from estimation.montecarlo.engine import warm_up; warm_up(sys.argv[1])"


def marker(filter_name: str = "ekf") -> Path:
    """The file that records a completed warm-up of one filter's kernels, as registered now."""
    import numba

    from estimation import compiled

    name = compiled.kernels(filter_name).__name__
    tag = f"{name}.numba-{numba.__version__}.{platform.machine()}.py{sys.version_info[0]}"
    return compiled.cache_dir() / f"{tag}{sys.version_info[1]}.warm"


def estimate_s() -> float:
    """Expected wall time [s] of a cold compile here: its CPU cost over the cores it keeps busy."""
    return COMPILE_CPU_S / min(COMPILE_PARALLELISM, os.cpu_count() or 1)


def prepare_kernels(say: Callable[[str], None] | None = None, filter_name: str = "ekf") -> float:
    """Compile or load every kernel ``plan.py`` uses with ``filter_name``; returns the seconds.

    ``say(message)`` is told, before a cold compile, what is happening and about
    how long it takes.
    """
    from estimation.montecarlo.engine import warm_up as warm_monte_carlo
    from planner.refine import prepare

    t0 = time.perf_counter()
    done = marker(filter_name)
    if done.exists():
        prepare(filter_name)
        warm_monte_carlo(filter_name)
        return time.perf_counter() - t0
    if say is not None:
        say(
            f"compiling the {filter_name} estimation kernels once (first run after install or "
            f"after an update), about {estimate_s():.0f} s"
        )
    import estimation

    root = str(Path(estimation.__file__).resolve().parent.parent)  # a checkout, if not installed
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    child = subprocess.Popen(  # the Monte Carlo kernel, on the other core
        [sys.executable, "-c", _CHILD, filter_name],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONPATH": path},
    )
    try:
        prepare(filter_name)  # the rollouts and the kinematics, here
        child.wait()
    except BaseException:  # e.g. Ctrl-C: do not leave the child compiling
        child.kill()
        child.wait()
        raise
    warm_monte_carlo(filter_name)  # loaded from the child's cache, or compiled here if it failed
    done.parent.mkdir(parents=True, exist_ok=True)
    done.touch()
    return time.perf_counter() - t0
