"""The problem definition's goal, as the tree asks it: targets, arrivals, the way left.

The tree needs four things of a goal (:class:`TreeGoal`): goal targets to steer
toward, which vehicles have arrived at each edge sample, a lower bound on the
straight-line way left (for the deadline), and a point per vehicle to aim the
cost's straight-line continuation at.  :func:`tree_goal` reads them from the
``ProblemDefinition``'s goal:

- a :class:`~planner.space.goal.JointGoal` (ours) is used as it is, in numpy:
  each vehicle arrives at the first sample inside its own disk and holds there;
- any other ``ob.GoalSampleableRegion`` (a user's) goes through OMPL: targets from
  its ``sampleGoal``, arrival where the joint sample ``isSatisfied`` (all
  vehicles at once), no straight-line bound (0 m), and the continuation aimed at
  the positions of one goal sample;
- any other goal cannot give targets: :class:`GoalError`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from ompl import base as ob

from estimation.models import Team
from planner.space.goal import JointGoal
from planner.space.state_space import (
    array_to_state,
    joint_row,
    pose_positions,
    state_to_array,
    tree_poses,
)


class GoalError(ValueError):
    """The problem's goal is not one the tree planners can steer to."""


class TreeGoal(Protocol):
    """What the tree asks of a goal (all batched over leading axes).

    Attributes
    ----------
    goals : ndarray, shape (N, 2), or (N, 3) in 3-D
        A point per vehicle the cost's continuation and the samplers aim at [m].
    tolerance : float
        Radius about :attr:`goals` that counts as arrived for the continuation [m].
    """

    goals: np.ndarray
    tolerance: float

    def reached(self, poses: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Vehicles arrived at tree poses ``(..., N, 3 or 4)``, asked only where ``mask``."""
        ...

    def distance_left(self, positions: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """Lower bound on the horizontal way the worse vehicle has left [m], (...)."""
        ...

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` goal tree poses ``(n, N, 3 or 4)``."""
        ...


class DiskGoal:
    """:class:`~planner.space.goal.JointGoal`'s disks in numpy (each vehicle arrives alone)."""

    def __init__(self, goal: JointGoal) -> None:
        self.joint = goal
        self.goals = goal.goals
        self.tolerance = goal.tolerance

    def reached(self, poses: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Vehicles inside their disks (spheres), where ``mask``."""
        return self.joint.reached(pose_positions(poses)) & mask

    def distance_left(self, positions: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """:meth:`JointGoal.distance_left`."""
        return self.joint.distance_left(positions, arrived)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """:meth:`JointGoal.sample` with the tree's generator."""
        return self.joint.sample(rng, n)


class RegionGoal:
    """Any ``ob.GoalSampleableRegion``, through OMPL one state at a time.

    Parameters
    ----------
    goal : ob.GoalSampleableRegion
    si : ob.SpaceInformation
    team : Team or int
        The vehicles (an ``int`` N: N unicycles).
    """

    tolerance = 0.0

    def __init__(
        self, goal: ob.GoalSampleableRegion, si: ob.SpaceInformation, team: Team | int
    ) -> None:
        self.goal = goal
        self.team = Team.uniform(team) if isinstance(team, int | np.integer) else team
        self.n_vehicles = self.team.size
        self._state = si.allocState()
        self.goals = pose_positions(self._draw(1)[0]).copy()

    def _draw(self, n: int) -> np.ndarray:
        rows = np.empty((n, self.team.state_dim))
        for i in range(n):
            self.goal.sampleGoal(self._state)
            rows[i] = state_to_array(self._state, self.team)
        return tree_poses(rows, self.team)

    def reached(self, poses: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """All vehicles at once where the joint sample satisfies the goal (only under ``mask``)."""
        ask = mask.any(axis=-1)
        joint = np.zeros(ask.shape, dtype=bool)
        rows = joint_row(poses, self.team)
        for idx in zip(*np.nonzero(ask), strict=True):
            joint[idx] = self.goal.isSatisfied(array_to_state(rows[idx], self._state, self.team))
        return joint[..., None] & mask

    def distance_left(self, positions: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """0 m: a general region gives no straight-line bound."""
        return np.zeros(positions.shape[:-2])

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` draws of the goal's own ``sampleGoal`` (``rng`` is not used)."""
        return self._draw(n)


def tree_goal(pdef: ob.ProblemDefinition, si: ob.SpaceInformation, team: Team | int) -> TreeGoal:
    """The tree's view of ``pdef``'s goal.

    Raises
    ------
    GoalError
        When the goal is missing or is not an ``ob.GoalSampleableRegion``.
    """
    goal = pdef.getGoal()
    if isinstance(goal, JointGoal):
        return DiskGoal(goal)
    if isinstance(goal, ob.GoalSampleableRegion):
        if goal.maxSampleCount() > 0:  # canSample()
            return RegionGoal(goal, si, team)
        kind = f"a {type(goal).__name__} that gives no samples (maxSampleCount() is 0)"
    else:
        kind = "no goal" if goal is None else f"{type(goal).__name__}, which cannot be sampled"
    raise GoalError(f"expected a goal to steer to (an ob.GoalSampleableRegion), got {kind}")
