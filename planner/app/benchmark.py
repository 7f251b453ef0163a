"""OMPL Benchmark wiring: our tree planners and OMPL's own, on one joint problem.

``ompl.tools.Benchmark`` runs each planner ``runs`` times on the same
:class:`~planner.space.joint.JointProblem` and writes OMPL's benchmark log (readable by
``ompl_benchmark_statistics.py`` and Planner Arena).  Each run also gets the
quantities this project cares about, computed after the run from its plan:

- ``predicted final error REAL``: mean over vehicles of the predicted final
  position RMSE [m] along the plan (EKF covariance rollout);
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

from estimation.rollout import position_rmse
from planner.ompl_baselines import BASELINES, path_to_trajectory
from planner.problem.filtering import predicted_covariance
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory
from planner.space.joint import make_setup, state_to_array
from planner.tree.tree import TreePlanner
from planner.tree.variants import RRT, CostRRT, IterativeRRT

#: Planners the Benchmark can run (OMPL objects; the families are not planners).
TREE_PLANNERS: dict[str, type[TreePlanner]] = {
    "rrt": RRT,
    "rrt-iterative": IterativeRRT,
    "rrt-cost": CostRRT,
}
BENCHMARKABLE = (*TREE_PLANNERS, *BASELINES)


def _run_metrics(planner: ob.Planner, scenario: Scenario, name: str) -> dict[str, float]:
    """Predicted final error, arrival and deadline of the plan the run produced."""
    trajectory: Trajectory | None = None
    if isinstance(planner, TreePlanner):
        trajectory = planner.result_trajectory()
    else:
        pdef = planner.getProblemDefinition()
        if pdef.hasExactSolution():
            path = pdef.getSolutionPath()
            states = np.array([state_to_array(s) for s in path.getStates()])
            trajectory = path_to_trajectory(states, scenario, name)
    if trajectory is None:
        return {"predicted final error REAL": float("nan"), "arrival time REAL": float("nan"),
                "deadline met BOOLEAN": 0}  # fmt: skip
    P = predicted_covariance(trajectory, scenario)
    a = trajectory.arrival_step
    rmse = [position_rmse(P[a[i]])[i] for i in range(2)]
    ok = trajectory.deadline_met(scenario) and not trajectory.violations(scenario)
    return {
        "predicted final error REAL": float(np.mean(rmse)),
        "arrival time REAL": float(max(trajectory.arrival_time)),
        "deadline met BOOLEAN": int(ok),
    }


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
    planners : list of str
        Names from :data:`BENCHMARKABLE`.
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
        BOOLEAN`` plus the three properties of this module.
    """
    unknown = [p for p in planners if p not in BENCHMARKABLE]
    if unknown:
        raise ValueError(f"cannot benchmark {unknown} (known: {', '.join(BENCHMARKABLE)})")
    problem = make_setup(scenario, seed)
    if any(BASELINES[p][1] for p in planners if p in BASELINES):
        problem.setup.setOptimizationObjective(ob.PathLengthOptimizationObjective(problem.si))
    bench = tools.Benchmark(problem.setup, f"coopnav-{scenario.name}")
    objects = []
    for name in planners:
        if name in TREE_PLANNERS:
            p = TREE_PLANNERS[name](problem, name, seed, time_limit=time_limit)
        else:
            p = BASELINES[name][0](problem.si)
            p.setName(name)
        objects.append(p)
        bench.addPlanner(p)
    collected: list[dict[str, float]] = []
    names = iter(name for name in planners for _ in range(runs))
    bench.setPostRunEvent(lambda planner, _run: collected.append(
        _run_metrics(planner, scenario, next(names))))  # fmt: skip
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
