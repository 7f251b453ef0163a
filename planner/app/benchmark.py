"""OMPL Benchmark wiring: our planners and any of OMPL's, on one joint problem, into a database.

``ompl.tools.Benchmark`` runs each planner ``runs`` times on the same
:class:`~planner.space.setup.JointProblem` and writes OMPL's benchmark log;
:func:`write_database` turns the log into Planner Arena's SQLite database with
OMPL's own converter (``ompl.tools.readBenchmarkLog`` and ``computeViews``, the
code behind ``ompl_benchmark_statistics``).

Planners (:func:`resolve`): a registry name of an OMPL planner (:func:`benchmarkable`:
our tree planners and the ``ompl-*`` baselines) or the class name of any OMPL
geometric planner (``RRTstar``, ``BITstar``, ``AORRTC``, ...: ``ompl.geometric.<name>``
built on the problem's ``SpaceInformation``).  Every planner is logged as the
Benchmark names it, ``geometric_`` + ``getName()``: ``geometric_rrt-cost``, and
OMPL's planners under their own names (``geometric_RRTstar``, ``geometric_kBITstar``),
the ``ompl-*`` baselines included.  Refused in one line: KPIECE1, BKPIECE1 and
LBKPIECE1 (the joint space has no projection) and the multithreaded PRM and PRMstar
(their threads deadlock on the Python validity checker).  AORRTC runs, but OMPL
2.0.1's ``AOXRRTConnect::findNeighbour`` segfaults on some seeds (about 1 in 16 on
the thesis preset): the process dies, with the logs of earlier scenarios written.

Each run also gets, for the plan that run produced (:data:`PROPERTIES`,
:func:`vehicle_properties`; names end in their SQL type, as OMPL's do):

- the predicted final error (the mean over vehicles, and each vehicle's) of the
  noise-free EKF covariance rollout along the plan [m]
  (:func:`~planner.evaluation.metrics.predicted_final_rmse`);
- the Monte Carlo final error of that same plan: each vehicle's mean, RMSE and p95
  over ``mc_runs`` runs, and the mean over vehicles of the means [m]
  (:func:`~planner.evaluation.montecarlo.evaluate`, noise seed ``mc_seed`` for
  every plan, so every plan meets the same noise draws);
- the later vehicle's arrival [s] and whether the plan is valid and in time.

A run without an exact solution has these empty (``NULL`` in the database).  The
number of Monte Carlo runs and their seed are experiment parameters
(``addExperimentParameter``: columns ``mc_runs`` and ``mc_seed`` of ``experiments``;
named with underscores, as the converter joins an experiment property's words
without a separator, while it joins a run property's with ``_``).

Our tree planners also get progress rows (``progress`` table): the predicted
final error of the plan they would return, ``best predicted error REAL``, against
the time since their solve started [s], sampled through the planner's ``progress``
hook (about every 0.25 s), at its first solution and at the end of the run.
OMPL's planners keep their own progress properties (RRT*'s ``best cost``).

How the values reach the log (checked on the 2.0.1 bindings): OMPL passes the
post-run event a *copy* of the run's properties, and ``ob.Planner`` has no
``addPlannerProgressProperty`` in Python.  So the post-run event only collects
each run's plan and samples; after ``benchmark()`` the Monte Carlo runs, and the
properties and progress series are written into ``getRecordedExperimentData()``
(its run maps are mutable; ``progressPropertyNames`` and ``runsProgressData`` are
assigned whole), then ``saveResultsToFile()`` writes one log that OMPL's converter
reads unchanged: nothing is inserted into the database afterwards.
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import math
import re
import sqlite3
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import tools

from planner import make_planner, make_problem, registry, solution_trajectory
from planner.costs.base import team_rmse
from planner.evaluation.errors import MAX_RUNS
from planner.evaluation.metrics import predicted_final_rmse
from planner.evaluation.montecarlo import evaluate
from planner.ompl_baselines import BASELINES, seed_ompl
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory
from planner.space.setup import JointProblem
from planner.tree.base import TreePlanner

#: Per-run properties this module adds to OMPL's log, besides :func:`vehicle_properties`.
PROPERTIES = (
    "predicted final error REAL",
    "mc final error mean REAL",
    "arrival time REAL",
    "deadline met BOOLEAN",
)

#: The progress property of our tree planners (with OMPL's ``time REAL``).
PROGRESS = "best predicted error REAL"

#: Statistics of each vehicle's Monte Carlo final error written per run.
MC_STATISTICS = ("mean", "rmse", "p95")

#: The Benchmark's prefix for geometric planners (``Benchmark.cpp``).
PREFIX = "geometric_"


#: How ``Planner.printProperties()`` flags a multithreaded planner (``getSpecs`` is not bound).
_MULTITHREADED = re.compile(r"^Multithreaded:\s*Yes", re.MULTILINE)


class BenchmarkError(ValueError):
    """A planner name the Benchmark cannot run (the message is one line)."""


def benchmarkable() -> list[str]:
    """Registered planners the Benchmark can run: those with an OMPL ``factory``.

    The trajectory families design a path directly; they are not OMPL planners.
    """
    return [name for name in registry.names() if registry.entry(name).factory is not None]


def ompl_class(name: str) -> type[ob.Planner] | None:
    """``ompl.geometric.<name>`` if it is a planner class, else ``None``."""
    cls = getattr(og, name, None)
    if isinstance(cls, type) and issubclass(cls, ob.Planner):
        return cls
    return None


def ompl_classes() -> list[str]:
    """Names of the planner classes in ``ompl.geometric``."""
    return [name for name in dir(og) if not name.startswith("_") and ompl_class(name)]


def resolve(names: list[str]) -> None:
    """Check that every name is a benchmarkable registry planner or an OMPL planner class.

    Raises
    ------
    BenchmarkError
        One line: the first name that is neither (a trajectory family says so),
        or a name given twice.
    """
    known = benchmarkable()
    for name in names:
        if name in known or ompl_class(name) is not None:
            continue
        if name in registry.names():
            raise BenchmarkError(
                f"{name} designs a trajectory, it is not an OMPL planner "
                f"(ours: {', '.join(known)}; or an ompl.geometric class)"
            )
        raise BenchmarkError(
            f"unknown planner {name!r}: neither ours ({', '.join(known)}) nor an "
            f"ompl.geometric planner class ({', '.join(ompl_classes())})"
        )
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise BenchmarkError(f"planner given twice: {', '.join(twice)}")


def vehicle_properties(n_vehicles: int) -> tuple[str, ...]:
    """Per-vehicle run properties: predicted error and Monte Carlo statistics of vehicle i."""
    out = []
    for i in range(1, n_vehicles + 1):
        out.append(f"predicted final error v{i} REAL")
        out += [f"mc final error {s} v{i} REAL" for s in MC_STATISTICS]
    return tuple(out)


def _build(name: str, problem: JointProblem, seed: int, params: Mapping[str, Any]) -> ob.Planner:
    """The planner ``name`` on ``problem``, named as OMPL names it.

    The ``ompl-*`` baselines are built by their OMPL factory (keeping OMPL's default
    name); ``params`` go to our tree planners only (OMPL's planners stop at the
    Benchmark's time limit, whose termination condition OMPL builds).
    """
    if name not in BASELINES and ompl_class(name) is None:
        return make_planner(name, problem, seed, **params)
    try:
        planner = (
            BASELINES[name][0](problem.si) if name in BASELINES else ompl_class(name)(problem.si)
        )
    except TypeError as exc:
        raise BenchmarkError(f"ompl.geometric.{name}(si) cannot be built: {exc}") from None
    if _MULTITHREADED.search(planner.printProperties()):
        raise BenchmarkError(
            f"{name} is multithreaded: its threads and our Python validity checker deadlock "
            "(OMPL 2.0.1 bindings)"
        )
    # Set up now, as the Benchmark would: a planner this problem cannot serve is one
    # line (KPIECE: "No projection evaluator specified"), and some of OMPL's planners
    # (AORRTC) crash when destroyed without a setup.
    planner.setProblemDefinition(problem.pdef)
    try:
        planner.setup()
    except RuntimeError as exc:
        raise BenchmarkError(f"{name} cannot run on this problem: {exc}") from None
    return planner


class _Progress:
    """(time [s], best predicted error [m]) of one tree planner's current run.

    Sampled through :attr:`TreePlanner.progress` (called about every 0.25 s of its
    solve), at the first solution and, by :meth:`finish`, at the end of the run.
    """

    def __init__(self, planner: TreePlanner) -> None:
        self.planner = planner
        planner.progress = self
        self.t0 = time.perf_counter()
        self.samples: list[tuple[float, float]] = []

    def start(self) -> None:
        self.t0 = time.perf_counter()
        self.samples = []

    def predicted(self, node: int | None) -> float:
        """Predicted final error of tree ``node`` (mean over vehicles, NaN for ``None``) [m]."""
        if node is None:
            return math.nan
        return float(team_rmse(self.planner.tree.arrival_var[node], "mean"))

    def best(self) -> float:
        """:meth:`predicted` of the goal node the planner would return now."""
        return self.predicted(self.planner.best_goal())

    def __call__(self, fraction: float, message: str) -> None:
        self.samples.append((time.perf_counter() - self.t0, self.best()))

    def finish(self, run_time: float, final: float) -> list[tuple[float, float]]:
        """The run's series by time: samples, first solution, then ``final`` at ``run_time``.

        ``run_time`` is OMPL's ``time REAL`` of the run; a sample at or after it (our
        clock starts at the pre-run event, just before OMPL's) gives way to ``final``.
        """
        tree, first = self.planner.tree, self.planner.first_solution_s
        points = list(self.samples)
        if first is not None and tree.n and tree.goal_nodes:
            points.append((first, self.predicted(tree.goal_nodes[0])))
        series: dict[float, float] = {}
        for t, value in sorted(points, key=lambda p: p[0]):  # one value per time: the key
            if round(t, 6) < round(run_time, 6):
                series[round(t, 6)] = value
        series[round(run_time, 6)] = final
        return list(series.items())


def _text(value: float | int) -> str:
    """A property value as the log holds it (``nan`` becomes ``NULL`` in the database)."""
    if isinstance(value, float):
        return "nan" if not math.isfinite(value) else repr(value)
    return str(value)


def _run_properties(
    trajectory: Trajectory | None, scenario: Scenario, mc_runs: int, mc_seed: int
) -> dict[str, float]:
    """Predicted and Monte Carlo final errors, arrival and deadline of one run's plan."""
    n = len(scenario.vehicles)
    out = dict.fromkeys(PROPERTIES + vehicle_properties(n), math.nan)
    out["deadline met BOOLEAN"] = 0
    if trajectory is None:
        return out
    predicted = predicted_final_rmse(trajectory, scenario)
    out["predicted final error REAL"] = float(np.mean(predicted))
    out["arrival time REAL"] = float(max(trajectory.arrival_time))
    ok = trajectory.deadline_met(scenario) and not trajectory.violations(scenario)
    out["deadline met BOOLEAN"] = int(ok)
    for i, p in enumerate(predicted, 1):
        out[f"predicted final error v{i} REAL"] = float(p)
    final = evaluate(trajectory, scenario, runs=mc_runs, seed=mc_seed).metrics["final_error"]
    out["mc final error mean REAL"] = float(np.mean([f["mean"] for f in final]))
    for i, f in enumerate(final, 1):
        for s in MC_STATISTICS:
            out[f"mc final error {s} v{i} REAL"] = float(f[s])
    return out


#: Prefix of coopnav's own parameters among a planner's settings in the log.
SETTING_PREFIX = "coopnav."


def coopnav_settings(
    name: str, scenario: Scenario, params: Mapping[str, Any] | None = None
) -> dict[str, str]:
    """Planner ``name``'s parameters as OMPL log settings, ``coopnav.<key>`` → text.

    What :func:`~planner.make_planner` builds the planner with: its parameter
    dataclass read from the scenario's ``[planners.<name>]`` table with ``params``
    over it.  Planner Arena shows them among the planner's settings, and its
    database keeps two configurations of one planner apart.  ``{}`` for OMPL's
    planners (the baselines and ``ompl.geometric`` classes: OMPL logs their own).
    """
    if name in BASELINES or ompl_class(name) is not None:
        return {}
    entry = registry.entry(name)
    if entry.params is None:
        return {}
    from planner.problem.params import read_params

    table = {**scenario.planner_params(name), **(params or {})}
    values = read_params(entry.params, table, f"planners.{name}")
    out = {}
    for f in dataclasses.fields(values):
        value = getattr(values, f.name)
        text = str(value).lower() if isinstance(value, bool) else str(value)
        out[SETTING_PREFIX + f.name] = text
    return out


def run_benchmark(
    scenario: Scenario,
    planners: list[str],
    *,
    time_limit: float = 5.0,
    runs: int = 10,
    seed: int = 1,
    mc_runs: int = 1000,
    mc_seed: int | None = None,
    params: Mapping[str, Any] | None = None,
    log: str | Path | None = None,
) -> dict[str, list[dict[str, float]]]:
    """Benchmark ``planners`` on ``scenario`` with ``ompl.tools.Benchmark``.

    Parameters
    ----------
    scenario : Scenario
        Its ``[planners.<name>]`` tables configure our planners, as for the CLI.
    planners : list of str
        Names from :func:`benchmarkable` or ``ompl.geometric`` planner classes
        (:func:`resolve`).
    time_limit : float
        Per run [s].
    runs : int
        Runs per planner.
    seed : int
        Seeds our planners' numpy generators, the goal sampler and, when no OMPL
        generator has drawn yet in this process, OMPL's global one
        (:func:`planner.ompl_baselines.seed_ompl`).
    mc_runs : int
        Monte Carlo runs per plan (2 or more).
    mc_seed : int, optional
        Noise seed of every plan's Monte Carlo (default ``seed``).
    params : mapping, optional
        Parameters for our tree planners over their tables (e.g. ``max_iterations``).
    log : path, optional
        Where to write OMPL's benchmark log.

    Returns
    -------
    dict
        Logged planner name (``geometric_…``) → one dict per run: OMPL's ``time REAL``
        and ``solved BOOLEAN`` plus :data:`PROPERTIES` and :func:`vehicle_properties`.

    Raises
    ------
    BenchmarkError
        For a name :func:`resolve` refuses, or two names OMPL would log alike.
    """
    resolve(planners)
    if not 2 <= mc_runs <= MAX_RUNS:
        raise BenchmarkError(f"expected 2 to {MAX_RUNS} Monte Carlo runs, got {mc_runs}")
    registry.check_tables(scenario, planners)
    mc_seed = seed if mc_seed is None else mc_seed
    seed_ompl(seed)
    problem = make_problem(scenario, seed)
    objects: dict[str, ob.Planner] = {}
    settings: dict[str, dict[str, str]] = {}
    try:
        for name in planners:
            planner = _build(name, problem, seed, params or {})
            logged = PREFIX + planner.getName()
            if logged in objects:
                raise BenchmarkError(f"{name} is logged as {logged}, as another planner given")
            objects[logged] = planner
            settings[logged] = coopnav_settings(name, scenario, params)
    except BaseException:
        del objects
        problem.release()
        gc.collect()
        raise
    bench = tools.Benchmark(problem.setup, f"coopnav-{scenario.name}")
    bench.addExperimentParameter("mc_runs", "INTEGER", str(mc_runs))
    bench.addExperimentParameter("mc_seed", "INTEGER", str(mc_seed))
    progress: dict[str, _Progress] = {}
    for logged, planner in objects.items():
        if isinstance(planner, TreePlanner):
            progress[logged] = _Progress(planner)
        bench.addPlanner(planner)

    def pre_run(planner: ob.Planner) -> None:
        # The Benchmark solves with each planner directly; making it the setup's planner
        # lets solution_trajectory read the run's plan as it would after setup.solve().
        problem.setup.setPlanner(planner)
        recorder = progress.get(PREFIX + planner.getName())
        if recorder is not None:
            recorder.start()
        else:
            # OMPL's planner, just cleared by the Benchmark: set it up again, as
            # SimpleSetup.solve would (AORRTC's second solve after clear() crashes otherwise).
            planner.setup()

    plans: dict[str, list[Trajectory | None]] = {name: [] for name in objects}
    series: dict[str, list[list[tuple[float, float]]]] = {name: [] for name in progress}

    def post_run(planner: ob.Planner, run: Mapping[str, str]) -> None:
        logged = PREFIX + planner.getName()
        trajectory = solution_trajectory(problem)
        plans[logged].append(trajectory)
        if logged in progress:
            final = math.nan
            if trajectory is not None:
                final = float(np.mean(predicted_final_rmse(trajectory, scenario)))
            series[logged].append(progress[logged].finish(float(run["time REAL"]), final))

    bench.setPreRunEvent(pre_run)
    bench.setPostRunEvent(post_run)
    # simplify=True: OMPL shortcuts its planners' paths as the registry baselines do.
    bench.benchmark(tools.Request(time_limit, 4096.0, runs, 0.05, False, False, True))
    data = bench.getRecordedExperimentData()
    out: dict[str, list[dict[str, float]]] = {}
    for experiment in data.planners:
        name = experiment.name
        common = experiment.common  # changed in place: the log writes these settings
        for key, value in settings.get(name, {}).items():
            common[key] = value
        rows = []
        for run, trajectory in zip(experiment.runs, plans[name], strict=True):
            extra = _run_properties(trajectory, scenario, mc_runs, mc_seed)
            for key, value in extra.items():
                run[key] = _text(value)
            rows.append(
                {
                    "time REAL": float(run["time REAL"]),
                    "solved BOOLEAN": int(run["solved BOOLEAN"]),
                    **extra,
                }
            )
        out[name] = rows
        if name in series and not experiment.runsProgressData:
            # progressPropertyNames sorted, every sample holding each: the log's order.
            experiment.progressPropertyNames = sorted([PROGRESS, "time REAL"])
            experiment.runsProgressData = [
                [{PROGRESS: _text(v), "time REAL": _text(t)} for t, v in points]
                for points in series[name]
            ]
    if log is not None:
        bench.saveResultsToFile(str(log))
    for recorder in progress.values():
        recorder.planner.progress = None
    del bench, data
    objects.clear()
    progress.clear()
    problem.release()
    gc.collect()
    return out


def write_database(logs: list[str | Path], db: str | Path) -> Path:
    """Planner Arena's SQLite database of benchmark ``logs``, by OMPL's own converter.

    ``ompl.tools.readBenchmarkLog`` and ``computeViews`` (what ``ompl_benchmark_statistics
    -d DB LOG...`` runs); an existing ``db`` is replaced.  The converter's messages go
    to stderr.
    """
    db = Path(db)
    db.unlink(missing_ok=True)
    with contextlib.redirect_stdout(sys.stderr):
        tools.readBenchmarkLog(str(db), [str(p) for p in logs], False)
        tools.computeViews(str(db), False)
    return db


def _columns(conn: sqlite3.Connection, table: str) -> list[str]:
    return [row[1] for row in conn.execute(f"PRAGMA table_info({table})")]


def read_runs(db: str | Path) -> list[dict[str, Any]]:
    """Every run of the database: its columns, ``planner`` (logged name) and ``experiment``."""
    with contextlib.closing(sqlite3.connect(str(db))) as conn:
        conn.row_factory = sqlite3.Row
        rows = conn.execute(
            "SELECT plannerConfigs.name AS planner, experiments.name AS experiment, runs.* "
            "FROM runs JOIN plannerConfigs ON runs.plannerid = plannerConfigs.id "
            "JOIN experiments ON runs.experimentid = experiments.id ORDER BY runs.id"
        ).fetchall()
        return [dict(r) for r in rows]


def read_progress(db: str | Path, column: str = "best_predicted_error") -> dict[str, list]:
    """Progress series of ``column`` by logged planner name: one ``(times, values)`` per run.

    Rows whose value is ``NULL`` (no plan yet) are left out; a database without the
    column gives ``{}``.
    """
    with contextlib.closing(sqlite3.connect(str(db))) as conn:
        if column not in _columns(conn, "progress"):
            return {}
        rows = conn.execute(
            f"SELECT plannerConfigs.name, progress.runid, progress.time, progress.{column} "
            "FROM progress JOIN runs ON progress.runid = runs.id "
            "JOIN plannerConfigs ON runs.plannerid = plannerConfigs.id "
            f"WHERE progress.{column} IS NOT NULL ORDER BY progress.runid, progress.time"
        ).fetchall()
    out: dict[str, dict[int, tuple[list, list]]] = {}
    for name, run, t, value in rows:
        times, values = out.setdefault(name, {}).setdefault(run, ([], []))
        times.append(float(t))
        values.append(float(value))
    return {
        name: [(np.array(t), np.array(v)) for t, v in by_run.values()]
        for name, by_run in out.items()
    }
