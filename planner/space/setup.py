"""One planning problem in OMPL: space, validity checker, start, goal and objective.

:func:`make_problem` turns a :class:`~planner.problem.scenario.Scenario` into the
OMPL objects every planner runs on, ours and OMPL's alike, gathered in a
:class:`JointProblem`; its ``setup`` is an ordinary ``og.SimpleSetup`` that a
user may change (another validity checker, goal or objective), and our planners
take what they need from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from planner.problem.derived import derive
from planner.problem.scenario import Scenario, ScenarioError, check_geometry
from planner.registry import PlanningError
from planner.space.goal import JointGoal
from planner.space.state_space import (
    array_to_state,
    flyable_pitch,
    make_space,
    path_to_array,
    state_to_array,
    vehicle_count,
)
from planner.space.validity import FreeSpaceChecker

#: Joint distance [m] between the states at which OMPL's planners check a motion:
#: finer than any obstacle we load, and coarse enough for a Python checker.
MOTION_CHECK_STEP = 20.0


def check_problem(scenario: Scenario) -> None:
    """Reject a problem OMPL would accept silently: non-finite, outside, inside obstacles.

    Raises
    ------
    ScenarioError
        Naming the offending vehicle key (see :func:`planner.problem.scenario.check_geometry`).
    """
    for i, v in enumerate(scenario.vehicles):
        for what, values in (("start", v.start), ("goal", v.goal)):
            if not all(math.isfinite(c) for c in values):
                raise ScenarioError(
                    f"{scenario.source}: vehicles[{i}].{what}: expected finite numbers, "
                    f"got {list(values)}"
                )
    check_geometry(scenario)


def path_length_objective(si: ob.SpaceInformation) -> ob.OptimizationObjective:
    """Joint path length, as an objective every OMPL optimizing planner can use.

    ``ob.PathLengthOptimizationObjective`` itself makes BIT*, AORRTC and the other
    informed planners throw (its direct informed sampler knows no compound of
    Dubins spaces).  Wrapped as the single term of a ``MultiOptimizationObjective``
    (weight 1: the same costs, exactly), it falls back on OMPL's rejection
    sampler, which works for any space.
    """
    objective = ob.MultiOptimizationObjective(si)
    objective.addObjective(ob.PathLengthOptimizationObjective(si), 1.0)
    return objective


@dataclass
class JointProblem:
    """The OMPL objects of one planning problem; call :meth:`release` when done.

    Attributes
    ----------
    scenario : Scenario
    space : ob.CompoundStateSpace
        One subspace per vehicle, its model's (:func:`~planner.space.state_space.make_space`).
    setup : og.SimpleSetup
        With :attr:`checker`, the start, :attr:`goal` and the joint path-length
        objective set; replace any of them and every planner uses the replacement.
    goal : JointGoal
        The goal :func:`make_problem` set.
    checker : FreeSpaceChecker
        The validity checker :func:`make_problem` set.
    """

    scenario: Scenario
    space: ob.CompoundStateSpace
    setup: og.SimpleSetup
    goal: JointGoal
    checker: FreeSpaceChecker

    @property
    def si(self) -> ob.SpaceInformation:
        """The setup's space information."""
        return self.setup.getSpaceInformation()

    @property
    def pdef(self) -> ob.ProblemDefinition:
        """The setup's problem definition."""
        return self.setup.getProblemDefinition()

    @property
    def n_vehicles(self) -> int:
        """Vehicles N."""
        return vehicle_count(self.space)

    def to_array(self, state: ob.State) -> np.ndarray:
        """An OMPL joint state as the team's joint row (``[x1, y1, θ1, …]`` for unicycles)."""
        return state_to_array(state, self.scenario.team)

    def path_array(self, path: og.PathGeometric) -> np.ndarray:
        """An OMPL path's states as rows, shape (n, state_dim)."""
        return path_to_array(path, self.scenario.team)

    def release(self) -> None:
        """Drop the OMPL objects (Python-derived ones must not outlive ``main``)."""
        self.setup.clear()
        for name in ("setup", "goal", "checker", "space"):
            setattr(self, name, None)


def make_problem(scenario: Scenario, seed: int = 1) -> JointProblem:
    """Build space, validity checker, start, goal and objective for ``scenario``.

    OMPL's own planners check motions every :data:`MOTION_CHECK_STEP` metres of
    joint distance; our planners check every sampled step of their edges instead.

    Parameters
    ----------
    scenario : Scenario
    seed : int
        Seeds the goal's sampler (:class:`JointGoal`).

    Raises
    ------
    PlanningError
        When a start or goal is non-finite, outside the workspace or in an obstacle
        (the message is that of :func:`check_problem`).
    """
    try:
        check_problem(scenario)
    except ScenarioError as exc:
        raise PlanningError(str(exc)) from None
    space = make_space(scenario)
    setup = og.SimpleSetup(space)
    si = setup.getSpaceInformation()
    team = scenario.team
    pitch = {i: flyable_pitch(scenario, i) for i in range(team.size) if team.has_altitude(i)}
    checker = FreeSpaceChecker(si, derive(scenario).free, team, pitch)
    setup.setStateValidityChecker(checker)
    start = space.allocState()
    array_to_state(scenario.start_state, start, scenario.team)
    setup.setStartState(start)
    si.setStateValidityCheckingResolution(min(0.01, MOTION_CHECK_STEP / space.getMaximumExtent()))
    goal = JointGoal(si, scenario, seed)
    setup.setGoal(goal)
    setup.setOptimizationObjective(path_length_objective(si))
    return JointProblem(scenario, space, setup, goal, checker)
