"""The joint goal: every vehicle within ``goal_tolerance`` of its goal position, any heading.

The goal is a disk about ``(x, y)`` for a planar team, and a sphere about
``(x, y, z)`` for a team with an airplane (a ground vehicle's goal at its known
altitude): the rule of :meth:`planner.problem.trajectory.Trajectory.goal_misses`.

:class:`JointGoal` is the problem's ``ob.GoalSampleableRegion`` and, for our
tree planners, the same disks in numpy (:meth:`JointGoal.reached`,
:meth:`JointGoal.distance_left`, :meth:`JointGoal.sample`).  Goal states are
drawn by :func:`sample_goal_poses`, the one goal sampler: OMPL's planners get it
through ``sampleGoal`` (the goal's own generator), the tree planners call it with
theirs.
"""

from __future__ import annotations

import numpy as np
from ompl import base as ob

from planner.problem.scenario import Scenario
from planner.space.state_space import (
    array_to_state,
    joint_row,
    pose_positions,
    pose_width,
    state_to_array,
    tree_poses,
)

#: Goal samples lie within this share of the tolerance of each goal position, so
#: that a path ending at one is inside the goal disk with room to spare.
GOAL_SAMPLE_SHARE = 0.5

#: ``maxSampleCount``: the goal states OMPL's planners may draw.  Finite because
#: BIT* (``ImplicitGraph::updateStartAndGoalStates``) draws goal samples while
#: ``haveMoreGoalStates()``, i.e. up to this count, and keeps every one as a graph
#: vertex; RRT* and RRTConnect stop adding goal motions at it.  100 distinct goal
#: states cost BIT* a few milliseconds and give the optimizing planners plenty of
#: ends to improve on.
MAX_GOAL_SAMPLES = 100


def goal_distance(positions: np.ndarray, goals: np.ndarray, tolerance: float) -> np.ndarray:
    """Metres by which the worse vehicle is outside its goal disk or sphere (0 inside).

    ``positions`` (..., N, 2) against ``goals`` (N, 2), or (..., N, 3) against (N, 3).
    """
    d = np.linalg.norm(np.asarray(positions) - goals, axis=-1)
    return np.maximum(d.max(axis=-1) - tolerance, 0.0)


def sample_goal_poses(
    rng: np.random.Generator, n: int, goals: np.ndarray, headings: np.ndarray, tolerance: float
) -> np.ndarray:
    """``n`` joint goal tree poses, shape (n, N, 3): uniform in the inner disks, given headings.

    Each position is uniform over the disk of radius ``GOAL_SAMPLE_SHARE ×
    tolerance`` about its goal (radius ``ρ √u``, angle uniform); draws: the radii
    ``(n, N)``, then the angles ``(n, N)``.  With 3-D ``goals`` (N, 3) the poses
    are ``[x, y, θ, z]`` (n, N, 4) at the goal's height: inside the goal sphere.
    """
    goals = np.asarray(goals, dtype=float)
    r = GOAL_SAMPLE_SHARE * tolerance * np.sqrt(rng.uniform(size=(n, len(goals))))
    a = rng.uniform(0.0, 2.0 * np.pi, size=(n, len(goals)))
    out = np.empty((n, len(goals), 1 + goals.shape[-1]))
    out[..., :2] = goals[:, :2] + np.stack([r * np.cos(a), r * np.sin(a)], -1)
    out[..., 2] = headings
    if goals.shape[-1] == 3:
        out[..., 3] = goals[:, 2]
    return out


class JointGoal(ob.GoalSampleableRegion):
    """Every vehicle within ``tolerance`` of its goal position (a disk, in 3-D a sphere).

    Goal samples (:func:`sample_goal_poses`) head along each vehicle's start→goal
    line; ``sampleGoal`` draws them from a numpy generator seeded at construction
    (OMPL's RNG is not used).

    Parameters
    ----------
    si : ob.SpaceInformation
    scenario : Scenario
        Starts, goal positions and ``goal_tolerance`` [m].
    seed : int
        Seed of ``sampleGoal``'s generator.
    """

    def __init__(self, si: ob.SpaceInformation, scenario: Scenario, seed: int) -> None:
        super().__init__(si)
        self.team = scenario.team
        spatial = pose_width(self.team) == 4
        goals = scenario.goal_points() if spatial else scenario.goals
        self.goals = np.asarray(goals, dtype=float)
        self.tolerance = float(scenario.goal_tolerance)
        d = self.goals[:, :2] - tree_poses(scenario.start_state, self.team)[:, :2]
        self.headings = np.arctan2(d[:, 1], d[:, 0])
        self.rng = np.random.default_rng(seed)
        # distanceGoal is 0 inside; a tiny threshold absorbs round-off.
        self.setThreshold(1e-9)

    @property
    def n_vehicles(self) -> int:
        """Vehicles N."""
        return len(self.goals)

    # ------------------------------------------------------------------ numpy, batched
    def reached(self, positions: np.ndarray) -> np.ndarray:
        """Each vehicle inside its goal disk (sphere), ``(..., N, 2 or 3)`` → bool ``(..., N)``."""
        return np.linalg.norm(positions - self.goals, axis=-1) <= self.tolerance

    def distance_left(self, positions: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """Horizontal metres the worse vehicle still has, ``(..., N, 2 or 3)`` → (...).

        ``max_i (‖g_i − p_i‖_xy − tol)⁺`` over the vehicles not yet ``arrived`` (..., N):
        the way to the disk; in 3-D a lower bound on the horizontal way into the sphere
        (the planners fly at a horizontal speed).
        """
        d = np.linalg.norm(positions[..., :2] - self.goals[:, :2], axis=-1) - self.tolerance
        return np.where(arrived, 0.0, np.maximum(d, 0.0)).max(axis=-1)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` goal tree poses ``(n, N, 3 or 4)`` drawn from ``rng``."""
        return sample_goal_poses(rng, n, self.goals, self.headings, self.tolerance)

    # ------------------------------------------------------------------ OMPL
    def distanceGoal(self, state: ob.State) -> float:  # noqa: N802 - OMPL's name
        """Distance of the worse vehicle outside its goal disk (sphere) [m]."""
        p = pose_positions(tree_poses(state_to_array(state, self.team), self.team))
        return float(goal_distance(p, self.goals, self.tolerance))

    def sampleGoal(self, state: ob.State) -> None:  # noqa: N802 - OMPL's name
        """Write a random goal state into ``state``."""
        array_to_state(joint_row(self.sample(self.rng, 1)[0], self.team), state, self.team)

    def maxSampleCount(self) -> int:  # noqa: N802 - OMPL's name
        """:data:`MAX_GOAL_SAMPLES`: finite, so that BIT* stops asking."""
        return MAX_GOAL_SAMPLES
