"""OMPL Benchmark wiring: our tree planners and OMPL's own, on one joint problem.

``ompl.tools.Benchmark`` runs each planner ``runs`` times on the same
:class:`~planner.space.setup.JointProblem` (every planner built by its registry
entry, :func:`planner.make_planner`) and writes OMPL's benchmark log (readable by
``ompl_benchmark_statistics.py`` and Planner Arena).  Each run also gets the
quantities this project cares about, computed after the run from its plan:

- ``predicted final error REAL``: mean over vehicles of the predicted final
  position RMSE [m] along the plan
  (:func:`~planner.evaluation.metrics.predicted_final_rmse`);
- ``arrival time REAL``: the later vehicle's arrival [s];
- ``deadline met BOOLEAN``: a valid plan that arrives by the horizon.

OMPL passes the post-run event a copy of the run's properties, so values set
there are lost: the event only collects them, and they are written into
``getRecordedExperimentData()`` after ``benchmark()``, before the log is saved.
"""

from __future__ import annotations

import gc
from pathlib import Path

import numpy as np
from ompl import base as ob
from ompl import tools

from planner import make_planner, make_problem, registry, solution_trajectory
from planner.evaluation.metrics import predicted_final_rmse
from planner.problem.scenario import Scenario
from planner.space.setup import JointProblem

#: Per-run properties this module adds to OMPL's log (names end in their SQL type).
PROPERTIES = ("predicted final error REAL", "arrival time REAL", "deadline met BOOLEAN")


def benchmarkable() -> list[str]:
    """Registered planners the Benchmark can run: those with an OMPL ``factory``.

    The trajectory families design a path directly; they are not OMPL planners.
    """
    return [name for name in registry.names() if registry.entry(name).factory is not None]


def _run_metrics(problem: JointProblem) -> dict[str, float]:
    """Predicted final error, arrival and deadline of the plan the run produced."""
    scenario = problem.scenario
    trajectory = solution_trajectory(problem)
    if trajectory is None:
        return dict(zip(PROPERTIES, (float("nan"), float("nan"), 0), strict=True))
    ok = trajectory.deadline_met(scenario) and not trajectory.violations(scenario)
    values = (
        float(np.mean(predicted_final_rmse(trajectory, scenario))),
        float(max(trajectory.arrival_time)),
        int(ok),
    )
    return dict(zip(PROPERTIES, values, strict=True))


def run_benchmark(
    scenario: Scenario,
    planners: list[str],
    *,
    time_limit: float = 5.0,
    runs: int = 10,
    seed: int = 1,
    log: str | Path | None = None,
) -> dict[str, list[dict[str, float]]]:
    """Benchmark ``planners`` on ``scenario`` with ``ompl.tools.Benchmark``.

    Parameters
    ----------
    scenario : Scenario
        Its ``[planners.<name>]`` tables configure the planners, as for the CLI.
    planners : list of str
        Names from :func:`benchmarkable`; each is built by its registry entry
        (:func:`planner.make_planner`).
    time_limit : float
        Per run [s].
    runs : int
        Runs per planner.
    seed : int
        Seeds the tree planners' numpy generators and the goal sampler.  OMPL's
        planners draw from OMPL's global stream (see :mod:`planner.ompl_baselines`).
    log : path, optional
        Where to write OMPL's benchmark log.

    Returns
    -------
    dict
        Planner name → one dict per run: OMPL's ``time REAL`` and ``solved
        BOOLEAN`` plus the :data:`PROPERTIES` of this module.
    """
    known = benchmarkable()
    unknown = [p for p in planners if p not in known]
    if unknown:
        raise ValueError(f"cannot benchmark {unknown} (known: {', '.join(known)})")
    registry.check_tables(scenario)
    problem = make_problem(scenario, seed)
    bench = tools.Benchmark(problem.setup, f"coopnav-{scenario.name}")
    objects: list[ob.Planner] = []
    for name in planners:
        objects.append(make_planner(name, problem, seed))
        bench.addPlanner(objects[-1])
    # The Benchmark solves with each planner directly; making it the setup's planner
    # lets solution_trajectory read the run's plan as it would after setup.solve().
    bench.setPreRunEvent(problem.setup.setPlanner)
    collected: list[dict[str, float]] = []
    bench.setPostRunEvent(lambda _planner, _run: collected.append(_run_metrics(problem)))
    # simplify=True: OMPL shortcuts its planners' paths as the registry baselines do.
    request = tools.Request(time_limit, 4096.0, runs, 0.05, False, False, True)
    bench.benchmark(request)
    data = bench.getRecordedExperimentData()
    out: dict[str, list[dict[str, float]]] = {}
    it = iter(collected)
    for name, experiment in zip(planners, data.planners, strict=True):
        rows = []
        for run in experiment.runs:
            extra = next(it)
            for key, value in extra.items():
                run[key] = str(value)
            rows.append(
                {
                    "time REAL": float(run["time REAL"]),
                    "solved BOOLEAN": int(run["solved BOOLEAN"]),
                    **extra,
                }
            )
        out[name] = rows
    if log is not None:
        bench.saveResultsToFile(str(log))
    del bench, objects
    problem.release()
    gc.collect()
    return out
