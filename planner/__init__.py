"""coopnav's planners as a library: the OMPL problem, its planners, and how to score a plan.

The public API is six functions, imported lazily (``import planner`` loads
neither OMPL nor the filter)::

    import planner

    scenario = planner.load_scenario("thesis")
    problem = planner.make_problem(scenario, seed=1)       # problem.setup: an og.SimpleSetup
    problem.setup.setPlanner(planner.make_planner("rrt-cost", problem, seed=1,
                                                  max_iterations=100))
    problem.setup.solve(30.0)
    trajectory = planner.solution_trajectory(problem)      # the plan, flown at speed
    planner.predicted_final_error(trajectory, scenario)    # [m] per vehicle
    planner.evaluate(trajectory, scenario, runs=1000).metrics
    problem.release()

- :func:`load_scenario` — a scenario from a preset name or a TOML file
  (:func:`planner.problem.scenario.load_scenario`);
- :func:`make_problem` — the OMPL objects of a scenario
  (:func:`planner.space.setup.make_problem`);
- :func:`make_planner` — an ``ob.Planner`` by registry name: our tree planners
  and OMPL's baselines;
- :func:`solution_trajectory` — the flown :class:`~planner.problem.trajectory.Trajectory`
  of the problem's current solution, whichever planner found it;
- :func:`predicted_final_error` — the EKF's predicted position RMSE of each
  vehicle at its arrival;
- :func:`evaluate` — the Monte Carlo evaluation
  (:func:`planner.evaluation.montecarlo.evaluate`).

Any OMPL planner works on ``problem.setup`` (BIT*, AORRTC, …), and every planner,
ours included, honours a validity checker or goal the user puts there instead.

This package owns the built-in planners: importing it hands
:mod:`planner.registry` the loader that imports their modules (which register
themselves) the first time a planner name is asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import TYPE_CHECKING, Any

from planner import registry as _registry

if TYPE_CHECKING:
    from pathlib import Path

    import numpy as np
    from ompl import base as ob

    from planner.evaluation.montecarlo import Evaluation
    from planner.problem.scenario import Scenario
    from planner.problem.trajectory import Trajectory
    from planner.space.setup import JointProblem

__all__ = [
    "evaluate",
    "load_scenario",
    "make_planner",
    "make_problem",
    "predicted_final_error",
    "solution_trajectory",
]


def _builtin_planners() -> Sequence[ModuleType]:
    """Import the modules of the built-in planners (they register themselves), in CLI order."""
    from planner import families, ompl_baselines, trajopt, tree

    return (families, tree, trajopt, ompl_baselines)


_registry.set_loader(_builtin_planners)


def load_scenario(spec: str | Path) -> Scenario:
    """A scenario from a preset name (``"thesis"``, …) or a TOML file path.

    Raises
    ------
    planner.problem.scenario.ScenarioError
        One line: an unknown preset, an unreadable file, invalid TOML or any
        invalid value (:func:`planner.problem.scenario.load_scenario`).
    """
    from planner.problem.scenario import load_scenario as load

    return load(spec)


def make_problem(scenario: Scenario, seed: int = 1) -> JointProblem:
    """The OMPL problem of ``scenario``: space, validity checker, start, goal, objective.

    Parameters
    ----------
    scenario : Scenario
    seed : int
        Seeds the goal's sampler.

    Returns
    -------
    JointProblem
        ``.setup`` is the ``og.SimpleSetup``; ``.si``, ``.pdef``, ``.goal``
        (:class:`~planner.space.goal.JointGoal`) and ``.checker``
        (:class:`~planner.space.validity.FreeSpaceChecker`) its parts.  Call
        ``.release()`` when done.

    Raises
    ------
    planner.registry.PlanningError
        For a start or goal that is non-finite, outside the workspace or in an obstacle.
    """
    from planner.space.setup import make_problem as build

    return build(scenario, seed)


def make_planner(name: str, problem: JointProblem, seed: int = 1, **params: Any) -> ob.Planner:
    """An ``ob.Planner`` registered as ``name``, on ``problem``'s space information.

    Parameters
    ----------
    name : str
        A tree planner (``rrt``, ``rrt-iterative``, ``rrt-cost``) or an OMPL baseline
        (``ompl-rrt``, ``ompl-rrtconnect``, ``ompl-rrtstar``).
    problem : JointProblem
        From :func:`make_problem`.
    seed : int
        Seeds our planners' random draws (OMPL's global generator can be seeded
        only before the problem exists: see :mod:`planner.ompl_baselines`).
    **params
        The planner's parameters (its registry ``params`` dataclass, e.g.
        :class:`~planner.tree.params.TreeParams`), over the scenario's
        ``[planners.<name>]`` table.  For OMPL's planners ``max_iterations``
        bounds the termination condition, not the planner: solve with
        :func:`planner.ompl_baselines.termination` to apply it.

    Raises
    ------
    KeyError
        For an unknown planner name (the message lists the known ones).
    ValueError
        For a name that is not an OMPL planner (a trajectory family), or for an
        unknown parameter or a bad value (:class:`~planner.problem.scenario.ScenarioError`,
        naming the planner and the key).
    """
    from planner import registry
    from planner.problem.params import read_params
    from planner.problem.tables import Table

    entry = registry.entry(name)
    if entry.factory is None:
        planners = [n for n in registry.names() if registry.entry(n).factory is not None]
        raise ValueError(
            f"{name} designs a trajectory, it is not an OMPL planner "
            f"(OMPL planners: {', '.join(planners)})"
        )
    table = Table({**problem.scenario.planner_params(name), **params}, "make_planner", name)
    return entry.factory(problem, seed, read_params(entry.params, table))


def solution_trajectory(problem: JointProblem) -> Trajectory | None:
    """The flown trajectory of ``problem``'s current exact solution (``None`` without one).

    For our tree planners it is the time-synchronised branch they planned; for
    any other planner the joint path is flown at the scenario speed along each
    vehicle's curves (Dubins; an airplane's VanaOwen,
    :func:`planner.ompl_baselines.path_to_trajectory`).
    The result is not checked: see :meth:`Trajectory.violations` and
    :meth:`Trajectory.deadline_met`.
    """
    from planner.ompl_baselines import path_to_trajectory
    from planner.tree.base import TreePlanner

    if not problem.setup.haveExactSolutionPath():
        return None
    solver = problem.setup.getPlanner()
    if isinstance(solver, TreePlanner):
        return solver.result_trajectory()
    name = solver.getName() if solver is not None else "ompl"
    path = problem.setup.getSolutionPath()
    return path_to_trajectory(problem.path_array(path), problem.scenario, name, path)


def predicted_final_error(trajectory: Trajectory, scenario: Scenario) -> np.ndarray:
    """The EKF's predicted position RMSE of each vehicle at its own arrival [m], shape (N,).

    ``√(Pxx + Pyy)`` of the noise-free covariance rollout along the trajectory
    (:func:`planner.evaluation.metrics.predicted_final_rmse`): what the tree
    planners minimise, for any plan.
    """
    import numpy as np

    from planner.evaluation.metrics import predicted_final_rmse

    return np.asarray(predicted_final_rmse(trajectory, scenario))


def evaluate(trajectory: Trajectory, scenario: Scenario, **kwargs: Any) -> Evaluation:
    """Monte Carlo evaluation of ``trajectory`` (:func:`planner.evaluation.montecarlo.evaluate`).

    Keywords: ``runs`` (1000), ``seed`` (1), ``keep``, ``progress``.  Returns an
    ``Evaluation`` whose ``metrics`` hold ``final_error`` (per vehicle ``mean``,
    ``var``, ``rmse``, ``p50``, ``p95`` [m]), ``predicted_final_rmse``, ANEES and
    the dead-reckoning errors.
    """
    from planner.evaluation.montecarlo import evaluate as monte_carlo

    return monte_carlo(trajectory, scenario, **kwargs)
