"""The joint two-Dubins problem in OMPL: state space, validity, goal and conversions.

A joint state is a compound of two ``DubinsStateSpace`` states, one per vehicle,
bounded by the workspace; as a numpy row it is ``[x1, y1, θ1, x2, y2, θ2]``.
A joint state is valid when both vehicles are inside the workspace and outside
every obstacle and at least ``min_separation`` apart; the goal holds when each
vehicle is within ``goal_tolerance`` of its goal position, at any heading.

The same rules exist twice on purpose: :class:`PositionChecker` checks whole
arrays of sampled positions at once for our planners and for the trajectory
conversion, and :func:`make_setup` wraps it one state at a time for OMPL's own
planners.  Both call the same numpy code, so they cannot disagree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from planner.problem.scenario import Scenario, ScenarioError, check_geometry
from planner.registry import PlanningError

# OMPL informs and debugs on every solve; warnings and errors still show.
ou.setLogLevel(ou.LOG_WARN)

#: The steering radius exceeds the turning radius by this fraction.  The chord
#: headings of the sampled trajectory (see :mod:`planner.problem.trajectory`) turn by
#: exactly ``speed dt / r`` per step on an arc, so without a margin the turn
#: rate sits on the limit (measured: 1e-11 above it, inside the trajectory's
#: 1e-6 tolerance); with it every plan stays 0.1 % below.
TURN_MARGIN = 1e-3


def steering_radius(scenario: Scenario) -> float:
    """Dubins radius used by every planner: turning radius × (1 + TURN_MARGIN) [m]."""
    return scenario.turning_radius * (1.0 + TURN_MARGIN)


class PositionChecker:
    """Batched validity of vehicle positions against one scenario.

    Parameters
    ----------
    scenario : Scenario
        Workspace, obstacles and minimum separation.
    """

    def __init__(self, scenario: Scenario) -> None:
        import shapely
        from shapely.geometry import Polygon

        (self.xmin, self.xmax), (self.ymin, self.ymax) = scenario.workspace
        self.min_separation = scenario.min_separation
        self._obstacles = None
        if scenario.obstacles:
            self._obstacles = shapely.union_all([Polygon(p) for p in scenario.obstacles])
            shapely.prepare(self._obstacles)

    def in_free_space(self, xy: np.ndarray) -> np.ndarray:
        """Points inside the workspace and outside every obstacle; ``xy`` (..., 2) → (...)."""
        import shapely

        xy = np.asarray(xy, dtype=float)
        x, y = xy[..., 0], xy[..., 1]
        ok = (x >= self.xmin) & (x <= self.xmax) & (y >= self.ymin) & (y <= self.ymax)
        if self._obstacles is not None:
            ok &= ~shapely.intersects_xy(self._obstacles, x, y)
        return ok

    def valid(self, positions: np.ndarray) -> np.ndarray:
        """Joint validity of positions ``(..., 2 vehicles, 2)`` → bool ``(...)``."""
        p = np.asarray(positions, dtype=float)
        sep = np.hypot(p[..., 1, 0] - p[..., 0, 0], p[..., 1, 1] - p[..., 0, 1])
        return (
            self.in_free_space(p[..., 0, :])
            & self.in_free_space(p[..., 1, :])
            & (sep >= self.min_separation)
        )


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


def make_space(scenario: Scenario) -> ob.CompoundStateSpace:
    """Compound of two ``DubinsStateSpace(steering_radius)`` bounded by the workspace."""
    space = ob.CompoundStateSpace()
    (xmin, xmax), (ymin, ymax) = scenario.workspace
    for _ in range(2):
        sub = ob.DubinsStateSpace(steering_radius(scenario))
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, xmin)
        bounds.setHigh(0, xmax)
        bounds.setLow(1, ymin)
        bounds.setHigh(1, ymax)
        sub.setBounds(bounds)
        space.addSubspace(sub, 1.0)
    space.lock()
    return space


def state_to_array(state: ob.State) -> np.ndarray:
    """OMPL joint state → ``[x1, y1, θ1, x2, y2, θ2]``, shape (6,)."""
    a, b = state[0], state[1]
    return np.array([a.getX(), a.getY(), a.getYaw(), b.getX(), b.getY(), b.getYaw()])


def array_to_state(row: np.ndarray, state: ob.State) -> ob.State:
    """Write ``[x1, y1, θ1, x2, y2, θ2]`` into an OMPL joint state (returned)."""
    for i in range(2):
        sub = state[i]
        sub.setXY(float(row[3 * i]), float(row[3 * i + 1]))
        sub.setYaw(float(row[3 * i + 2]))
    return state


def goal_distance(positions: np.ndarray, goals: np.ndarray, tolerance: float) -> np.ndarray:
    """Metres by which the worse vehicle is outside its goal disk (0 inside), ``(..., 2, 2)``."""
    d = np.linalg.norm(np.asarray(positions) - goals, axis=-1)
    return np.maximum(d.max(axis=-1) - tolerance, 0.0)


class JointGoal(ob.GoalSampleableRegion):
    """Both vehicles within ``goal_tolerance`` of their goals, any heading.

    ``sampleGoal`` draws each position uniformly in the inner 90 % of its goal
    disk with the heading of the start→goal line, from a numpy generator seeded
    at construction (OMPL's RNG is not used).
    """

    def __init__(self, si: ob.SpaceInformation, scenario: Scenario, seed: int) -> None:
        super().__init__(si)
        self.goals = scenario.goals
        self.tolerance = scenario.goal_tolerance
        start = scenario.start_state.reshape(2, 3)[:, :2]
        d = self.goals - start
        self.headings = np.arctan2(d[:, 1], d[:, 0])
        self.rng = np.random.default_rng(seed)
        # distanceGoal is 0 inside; a tiny threshold absorbs round-off.
        self.setThreshold(1e-9)

    def distanceGoal(self, state: ob.State) -> float:  # noqa: N802 - OMPL's name
        """Distance of the worse vehicle outside its goal disk [m]."""
        a, b = state[0], state[1]
        p = np.array([[a.getX(), a.getY()], [b.getX(), b.getY()]])
        return float(goal_distance(p, self.goals, self.tolerance))

    def sampleGoal(self, state: ob.State) -> None:  # noqa: N802 - OMPL's name
        """Write a random goal state into ``state``."""
        r = 0.9 * self.tolerance * np.sqrt(self.rng.uniform(size=2))
        a = self.rng.uniform(0.0, 2.0 * np.pi, size=2)
        p = self.goals + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
        row = np.array([p[0, 0], p[0, 1], self.headings[0], p[1, 0], p[1, 1], self.headings[1]])
        array_to_state(row, state)

    def maxSampleCount(self) -> int:  # noqa: N802 - OMPL's name
        """Unbounded: any number of goal states can be drawn."""
        return 2**31 - 1


@dataclass
class JointProblem:
    """The OMPL objects of one planning problem; call :meth:`release` when done.

    Attributes
    ----------
    scenario : Scenario
    space : ob.CompoundStateSpace
    setup : og.SimpleSetup
        With validity checker, start state and :class:`JointGoal` set.
    goal : JointGoal
    checker : PositionChecker
    """

    scenario: Scenario
    space: ob.CompoundStateSpace
    setup: og.SimpleSetup
    goal: JointGoal
    checker: PositionChecker

    @property
    def si(self) -> ob.SpaceInformation:
        """The setup's space information."""
        return self.setup.getSpaceInformation()

    def release(self) -> None:
        """Drop the OMPL objects (Python-derived ones must not outlive ``main``)."""
        self.setup.clear()
        for name in ("setup", "goal", "space"):
            setattr(self, name, None)


def make_setup(scenario: Scenario, seed: int = 1) -> JointProblem:
    """Build space, validity checker, start and goal for ``scenario``.

    OMPL's own planners check motions about every 20 m of joint-space distance;
    our planners check every sampled step of their edges instead.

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
    checker = PositionChecker(scenario)

    def is_valid(state: ob.State) -> bool:
        a, b = state[0], state[1]
        p = np.array([[a.getX(), a.getY()], [b.getX(), b.getY()]])
        return bool(checker.valid(p))

    setup.setStateValidityChecker(is_valid)
    start = space.allocState()
    array_to_state(scenario.start_state, start)
    setup.setStartState(start)
    si = setup.getSpaceInformation()
    # Motions are checked about every 20 m of joint distance: finer than any
    # obstacle we load, and coarse enough for a Python checker.
    si.setStateValidityCheckingResolution(min(0.01, 20.0 / space.getMaximumExtent()))
    goal = JointGoal(si, scenario, seed)
    setup.setGoal(goal)
    return JointProblem(scenario, space, setup, goal, checker)
