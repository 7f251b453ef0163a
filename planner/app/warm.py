"""Every compiled kernel a command uses, compiled or loaded before the clock that needs it.

The estimation kernels are numba functions generated once per set of registered
parts (:mod:`estimation.compiled`) and cached on disk beside their source.  A
fresh install compiles them on the first run: the batch covariance rollout the
planners, costs and refiner use, the refiner's kinematics, and the Monte Carlo
kernel of the evaluator, each tens of seconds of CPU.  :func:`plan_kernels`
does that for ``plan.py``, and says so:

* a marker file beside the generated kernels (:func:`marker`, one per kernel
  job, kernel module, numba version and machine) records a completed job; without
  the markers of :data:`PLAN_JOBS` the command prints one line, "compiling the
  estimation kernels once …, about N s";
* the Monte Carlo kernel and the rollouts with the kinematics are compiled in
  two child processes (numba writes its cache), so on two cores the two
  compilations overlap; this process then loads each from the cache (or
  compiles a job itself if its child failed), as a warm run does.  It compiles
  nothing itself because a process that has compiled plans worse afterwards:
  with the rollouts compiled here, three cold ``plan.py`` runs all planned the
  thesis preset to 9.513 m, where warm runs and this way give 9.489 m
  (``python examples/cold_start.py``, 2026-12-24, load 3-4.5; the compiler's
  objects left on this process's heap slow what follows);
* the planning clock starts once the planners' kernels are loaded; the Monte
  Carlo kernel, which only the evaluation after the plan needs, goes on
  compiling in its child on the other core while the command plans (on one
  core it is compiled first: a compile beside the planner would take half its
  core).  :func:`prepare_kernels` waits for both, for commands whose clock
  covers the evaluation too.

:func:`compile_kernels` (``coopnav warm``, and the test suite before its first
test) runs every job of every filter in child processes, one per core.
"""

from __future__ import annotations

import importlib
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

#: Seconds of a cold compile of each filter's :data:`PLAN_JOBS`, each job in its own
#: process, two at a time (``compile_kernels(..., jobs=PLAN_JOBS)``, as ``coopnav warm``
#: runs them) on the 2-core machine (load 1.2-1.6), empty kernel and numba caches,
#: the kernels plain loops compiled by :class:`estimation.jit.Compiler` (its own
#: inlining and copy propagation, the results stored entry by entry), 2026-12-24:
#: 96 s for the eight.  Used for the filters' relative costs; a filter not in the
#: table (a plug-in) is estimated as the slowest one.
COLD_COMPILE_S = {
    "ekf": {"monte-carlo": 20.0, "rollouts": 15.0},
    "ukf": {"monte-carlo": 22.0, "rollouts": 20.0},
    "inekf": {"monte-carlo": 24.0, "rollouts": 20.0},
    "inekf-iter": {"monte-carlo": 28.0, "rollouts": 26.0},
}
#: Wall seconds ``plan.py`` waits for the EKF's kernels before it plans, on two cores:
#: ``python examples/cold_start.py --clone``, twice, alternated with the code before
#: this session's compile cuts (9b7b93b), 2-core machine at load 0.8-1.6, 2026-12-24:
#: cold runs of 24.2 and 23.7 s against warm runs of 9.5 and 10.1 s, so about 14 s
#: (9b7b93b: 37.5 and 37.2 s cold, 10.6 and 10.5 s warm, all of its compile before
#: the plan).  The estimate's scale: the other filters are scaled from it by their
#: relative cost.
PLAN_COMPILE_EKF_S = 14.0
#: The kernels of one filter, each compiled (or loaded) in its own process by
#: ``module.function(filter_name)``: ``{job: (module, function, what it is)}``.
#: ``monte-carlo`` and ``rollouts`` are what ``plan.py`` needs; ``replay`` is the
#: recorded-data replay (``examples/real_data.py``).  Each job compiles functions
#: no other job compiles, so parallel jobs never write the same cache index.
JOBS = {
    "monte-carlo": ("estimation.montecarlo.engine", "warm_up", "the Monte Carlo kernel"),
    "rollouts": ("planner.refine", "prepare", "the covariance rollouts and the kinematics"),
    "replay": ("estimation.datasets.replay", "warm_up", "the replay of recorded data"),
}
#: The jobs ``plan.py`` needs before its clock.
PLAN_JOBS = ("monte-carlo", "rollouts")
#: What a child process runs: ``JOBS[job]`` for a filter (``argv[1:]`` module, function, filter).
_CHILD = (
    "import importlib, sys; getattr(importlib.import_module(sys.argv[1]), sys.argv[2])(sys.argv[3])"
)


def marker(filter_name: str = "ekf", job: str = "monte-carlo") -> Path:
    """The file that records a completed ``job`` of one filter's kernels, as registered now."""
    import numba

    from estimation import compiled

    _check_job(job)
    name = compiled.kernels(filter_name).__name__
    tag = f"{name}.numba-{numba.__version__}.{platform.machine()}.py{sys.version_info[0]}"
    return compiled.cache_dir() / f"{tag}{sys.version_info[1]}.{job}.warm"


def _check_job(job: str) -> None:
    """``ValueError`` for a name that is not in :data:`JOBS`."""
    if job not in JOBS:
        raise ValueError(f"unknown kernel job {job!r} (known: {', '.join(JOBS)})")


def _mark_done(filter_name: str, job: str) -> None:
    """Leave the marker of a completed ``job`` of ``filter_name``."""
    done = marker(filter_name, job)
    done.parent.mkdir(parents=True, exist_ok=True)
    done.touch()


def _child(job: str, filter_name: str, stderr) -> subprocess.Popen:
    """A child process compiling (or loading) ``job`` of ``filter_name``."""
    import estimation

    module, function, _ = JOBS[job]
    root = str(Path(estimation.__file__).resolve().parent.parent)  # a checkout, if not installed
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    return subprocess.Popen(
        [sys.executable, "-c", _CHILD, module, function, filter_name],
        stdout=subprocess.DEVNULL,
        stderr=stderr,
        env={**os.environ, "PYTHONPATH": path},
    )


def _last_line(log) -> str:
    """The last non-blank line of a child's error output (a file opened ``w+``)."""
    log.seek(0)
    return next((ln for ln in reversed(log.read().splitlines()) if ln.strip()), "")


class _Children:
    """Kernel jobs compiling (or loading) in child processes, ``workers`` at a time.

    ``todo`` is a list of ``(filter, job)`` keys, started in its order as workers
    free up.  :meth:`wait` returns when the keys asked for have ended, each ended
    job's wall seconds in :attr:`seconds`, its failure (if it failed) in
    :attr:`failed` and its marker left (if it did not); :meth:`kill` stops the
    children still running.
    """

    def __init__(self, todo: list[tuple[str, str]], workers: int,
                 say: Callable[[str], None] | None = None) -> None:  # fmt: skip
        self.todo = list(todo)
        self.workers = workers
        self.say = say
        self.total = len(todo)
        self.running: dict[tuple[str, str], tuple[subprocess.Popen, float, object]] = {}
        self.seconds: dict[tuple[str, str], float] = {}
        self.failed: dict[tuple[str, str], str] = {}

    def yield_to_others(self, key: tuple[str, str], niceness: int = 10) -> None:
        """Lower running job ``key``'s CPU priority (Unix ``nice``), if it runs and can be.

        A child compiling beside a planner then takes only the cycles the planner
        leaves: on two cores, the second core while the planner works on one.
        """
        if key in self.running and hasattr(os, "setpriority"):
            try:
                os.setpriority(os.PRIO_PROCESS, self.running[key][0].pid, niceness)
            except OSError:  # it has just ended, or this system refuses
                pass

    def busy(self, keys: tuple[tuple[str, str], ...] | None = None) -> bool:
        """Whether a job of ``keys`` (default: any) is still queued or running."""
        pending = self.todo + list(self.running)
        return any(k in pending for k in keys) if keys is not None else bool(pending)

    def start(self) -> None:
        """Start queued jobs while fewer than ``workers`` children run."""
        while self.todo and len(self.running) < self.workers:
            key = self.todo.pop(0)
            log = tempfile.TemporaryFile("w+")  # a file, not a pipe: warnings cannot block it
            self.running[key] = (_child(key[1], key[0], log), time.perf_counter(), log)

    def wait(self, keys: tuple[tuple[str, str], ...] | None = None) -> None:
        """Run the queue until every job of ``keys`` (default: every job) has ended."""
        try:
            while self.busy(keys):
                self.start()
                time.sleep(0.1)
                for key, (proc, t0, log) in list(self.running.items()):
                    if proc.poll() is None:
                        continue
                    del self.running[key]
                    self.seconds[key] = time.perf_counter() - t0
                    f, j = key
                    last = _last_line(log)
                    log.close()
                    if proc.returncode != 0:
                        self.failed[key] = f"{JOBS[j][2]} of {f} (exit {proc.returncode}): {last}"
                        continue
                    _mark_done(f, j)
                    if self.say is not None:
                        self.say(f"[{len(self.seconds)}/{self.total}] {JOBS[j][2]} of {f}: "
                                 f"{self.seconds[key]:.0f} s")  # fmt: skip
        except BaseException:  # e.g. Ctrl-C: do not leave children compiling
            self.kill()
            raise

    def kill(self) -> None:
        """Stop every child still running and forget the queue."""
        for proc, _, log in self.running.values():
            proc.kill()
            proc.wait()
            log.close()
        self.running.clear()
        self.todo.clear()


def compile_kernels(
    filter_names: list[str] | tuple[str, ...],
    jobs: tuple[str, ...] = tuple(JOBS),
    workers: int | None = None,
    say: Callable[[str], None] | None = None,
) -> dict[tuple[str, str], float]:
    """Compile every ``job`` of every filter in ``filter_names``, ``workers`` processes at a time.

    numba caches what each child compiles on disk, so a later process (a test,
    ``plan.py``) loads it in a second.  Jobs whose marker exists are skipped.
    ``workers`` defaults to the number of cores (:func:`cores`).  ``say(line)`` hears one line
    per job as it ends.  Returns the wall seconds of each job run.

    Raises
    ------
    RuntimeError
        A child failed (the message names the job, the filter and its last line of
        error output); the other children are left to finish.
    """
    children = _start(filter_names, jobs, workers, say)
    children.wait()
    if children.failed:
        raise RuntimeError("could not compile " + "; ".join(children.failed.values()))
    return children.seconds


def _start(filter_names, jobs, workers, say) -> _Children:
    """The queue of the jobs not yet done (unknown names refused before any work)."""
    from estimation import filters

    names = [filters.get(f).name for f in filter_names]
    for job in jobs:  # an unknown job: one line, before any work
        _check_job(job)
    todo = [(f, j) for j in jobs for f in names if not marker(f, j).exists()]
    return _Children(todo, max(1, workers or cores()), say)


def cores() -> int:
    """The cores this process may run on (:func:`estimation.threads.cores`)."""
    from estimation.threads import cores as affinity

    return affinity()


def _overlaps() -> bool:
    """Whether there is a core per plan job (the Monte Carlo one then compiles while planning)."""
    return cores() >= len(PLAN_JOBS)


def _before_planning(jobs: dict[str, float], overlaps: bool = True) -> float:
    """Seconds of compile before the planning starts, from one filter's job times."""
    return jobs["rollouts"] if overlaps else sum(jobs[job] for job in PLAN_JOBS)


def estimate_s(filter_name: str = "ekf") -> float:
    """Expected wall time [s] of ``plan.py``'s cold compile of ``filter_name``, before it plans.

    :data:`PLAN_COMPILE_EKF_S` scaled by the filter's cost relative to the EKF's
    (:data:`COLD_COMPILE_S`): its jobs run side by side, one per core, and the
    planning starts when the rollouts job is done, so on two or more cores that
    job sets the time (the Monte Carlo job finishes while the command plans); on
    one core they run in turn before the plan.  A filter not in the table (a
    plug-in) is estimated as the slowest one.
    """
    here = _overlaps()
    table = COLD_COMPILE_S.get(filter_name) or max(
        COLD_COMPILE_S.values(), key=lambda jobs: _before_planning(jobs, here)
    )
    # PLAN_COMPILE_EKF_S was measured on two cores: the scale is the EKF's rollouts job
    return (
        PLAN_COMPILE_EKF_S * _before_planning(table, here) / _before_planning(COLD_COMPILE_S["ekf"])
    )


def compile_message(filter_name: str = "ekf") -> str:
    """The line a command prints before compiling ``filter_name``'s kernels for ``plan.py``."""
    later = "; the Monte Carlo kernel finishes while it plans" if _overlaps() else ""
    return (
        f"compiling the {filter_name} estimation kernels once (first run after install or "
        f"after an update), about {estimate_s(filter_name):.0f} s before planning{later}"
    )


@contextmanager
def plan_kernels(
    say: Callable[[str], None] | None = None,
    filter_name: str = "ekf",
    preload: Callable[[], None] | None = None,
    overlap: bool = True,
) -> Iterator[Callable[[], None]]:
    """Every kernel ``plan.py`` uses with ``filter_name``: the planners' now, the evaluator's later.

    On entry the covariance rollouts and the kinematics (the planners', the
    costs' and the refiner's kernels) are compiled or loaded in this process.
    The body gets ``monte_carlo()``, to call before the evaluation: it returns
    when the Monte Carlo kernel is loaded here too.  On a cold start with two or
    more cores that kernel goes on compiling in its child while the body plans
    (the rollouts' child is done by then; the Monte Carlo child runs at a lower
    priority, so it takes only the cycles the planner leaves); on one core, or warm, it is
    ready before the body starts, as it is with ``overlap=False``.  A child that
    failed is compiled here instead.
    ``say(message)`` is told, before a cold compile, what is happening and about
    how long it takes.  ``preload()``, if given, runs once the children are
    started (imports the command needs later: on a cold start they overlap the
    compile).  Leaving the block early (an error, Ctrl-C) stops the children.
    """
    mc, planners = (filter_name, "monte-carlo"), (filter_name, "rollouts")
    children = _start((filter_name,), PLAN_JOBS, None, None)
    if children.todo and say is not None:
        say(compile_message(filter_name))
    overlap = overlap and _overlaps()
    try:
        children.start()
        if overlap:  # the planner comes first: the Monte Carlo compile takes what it leaves
            children.yield_to_others(mc)
        if preload is not None:
            preload()
        children.wait((planners,) if overlap else None)
        _load("rollouts", filter_name)

        def monte_carlo() -> None:
            if children.busy((mc,)) and say is not None:
                say("waiting for the Monte Carlo kernel to finish compiling")
            children.wait((mc,))
            _load("monte-carlo", filter_name)

        yield monte_carlo
    finally:
        children.kill()


def _load(job: str, filter_name: str) -> None:
    """Load ``job`` of ``filter_name`` from the children's caches, as its child ran it.

    If its child failed (no marker), it is compiled here, and fails here if it must.
    """
    from numba.core.errors import NumbaIRAssumptionWarning

    module, function, _ = JOBS[job]
    with warnings.catch_warnings():
        # numba's own pedantic IR check fires while it inlines the UKF's and the
        # iterated InEKF's loops ("variable … is not in scope"); those kernels equal
        # their oracles at 1e-9 (tests/estimation/test_new_filters.py), so a user's
        # first run is not shown the numba bug-report text (the children's is discarded)
        warnings.simplefilter("ignore", NumbaIRAssumptionWarning)
        getattr(importlib.import_module(module), function)(filter_name)
    if not marker(filter_name, job).exists():  # compiled here: a child failed
        _mark_done(filter_name, job)


def prepare_kernels(say: Callable[[str], None] | None = None, filter_name: str = "ekf") -> float:
    """Compile or load every kernel ``plan.py`` uses with ``filter_name``; returns the seconds.

    :func:`plan_kernels`, waiting for the Monte Carlo kernel at once: for a
    command that starts a clock after it and evaluates inside it.
    """
    t0 = time.perf_counter()
    with plan_kernels(say, filter_name, overlap=False) as monte_carlo:
        monte_carlo()
    return time.perf_counter() - t0


def main(argv: list[str] | None = None, prog: str = "coopnav warm") -> int:
    """``coopnav warm``: compile every kernel once, in parallel, before the first real run."""
    from estimation import filters
    from planner.app.scripts import EXIT_OK, OneLineParser, exit_code, positive_int

    p = OneLineParser(
        prog=prog,
        description="Compile (or load) the estimation kernels of the given filters once, "
        "one process per kernel job on every core, so that the first plan.py, study or "
        "test run loads them from numba's cache instead of compiling.",
    )
    p.add_argument(
        "--filters",
        nargs="+",
        default=list(filters.filter_names()),
        metavar="NAME",
        choices=list(filters.filter_names()),
        help="filters whose kernels to compile (default: every registered one)",
    )
    p.add_argument(
        "--jobs",
        nargs="+",
        default=list(JOBS),
        choices=list(JOBS),
        metavar="JOB",
        help=f"kernel jobs (default: all of {', '.join(JOBS)})",
    )
    p.add_argument("--workers", type=positive_int, default=None,
                   help="processes at a time (default: the number of cores)")  # fmt: skip
    args = p.parse_args(sys.argv[1:] if argv is None else argv)

    def body() -> int:
        t0 = time.perf_counter()
        try:
            seconds = compile_kernels(tuple(args.filters), tuple(args.jobs), args.workers, print)
        except RuntimeError as exc:  # a child failed: its own error, in one line
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(f"{len(seconds)} kernel jobs compiled or loaded in {time.perf_counter() - t0:.0f} s"
              f" ({len(args.filters) * len(args.jobs) - len(seconds)} already warm)")  # fmt: skip
        return EXIT_OK

    return exit_code(body)


if __name__ == "__main__":
    sys.exit(main())
