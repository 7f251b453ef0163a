"""The joint goal: every vehicle within ``goal_tolerance`` of its goal position, any heading.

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

from estimation import layout
from planner.problem.scenario import Scenario
from planner.space.state_space import array_to_state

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
    """Metres by which the worse vehicle is outside its goal disk (0 inside), ``(..., N, 2)``."""
    d = np.linalg.norm(np.asarray(positions) - goals, axis=-1)
    return np.maximum(d.max(axis=-1) - tolerance, 0.0)


def sample_goal_poses(
    rng: np.random.Generator, n: int, goals: np.ndarray, headings: np.ndarray, tolerance: float
) -> np.ndarray:
    """``n`` joint goal poses, shape (n, N, 3): uniform in the inner disks, given headings.

    Each position is uniform over the disk of radius ``GOAL_SAMPLE_SHARE ×
    tolerance`` about its goal (radius ``ρ √u``, angle uniform); draws: the radii
    ``(n, N)``, then the angles ``(n, N)``.
    """
    r = GOAL_SAMPLE_SHARE * tolerance * np.sqrt(rng.uniform(size=(n, len(goals))))
    a = rng.uniform(0.0, 2.0 * np.pi, size=(n, len(goals)))
    out = np.empty((n, len(goals), 3))
    out[..., :2] = goals + np.stack([r * np.cos(a), r * np.sin(a)], -1)
    out[..., 2] = headings
    return out


class JointGoal(ob.GoalSampleableRegion):
    """Every vehicle within ``tolerance`` of its goal position, at any heading.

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
        self.goals = np.asarray(scenario.goals, dtype=float)
        self.tolerance = float(scenario.goal_tolerance)
        d = self.goals - layout.positions(scenario.start_state)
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
        """Each vehicle inside its goal disk, ``(..., N, 2)`` → bool ``(..., N)``."""
        return np.linalg.norm(positions - self.goals, axis=-1) <= self.tolerance

    def distance_left(self, positions: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """Straight-line metres the worse vehicle still has to its disk, ``(..., N, 2)`` → (...).

        ``max_i (‖g_i − p_i‖ − tol)⁺`` over the vehicles not yet ``arrived`` (..., N).
        """
        d = np.linalg.norm(positions - self.goals, axis=-1) - self.tolerance
        return np.where(arrived, 0.0, np.maximum(d, 0.0)).max(axis=-1)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` goal poses ``(n, N, 3)`` drawn from ``rng``."""
        return sample_goal_poses(rng, n, self.goals, self.headings, self.tolerance)

    # ------------------------------------------------------------------ OMPL
    def distanceGoal(self, state: ob.State) -> float:  # noqa: N802 - OMPL's name
        """Distance of the worse vehicle outside its goal disk [m]."""
        p = [(s.getX(), s.getY()) for s in (state[i] for i in range(self.n_vehicles))]
        return float(goal_distance(np.array(p), self.goals, self.tolerance))

    def sampleGoal(self, state: ob.State) -> None:  # noqa: N802 - OMPL's name
        """Write a random goal state into ``state``."""
        array_to_state(layout.join_state(self.sample(self.rng, 1)[0]), state)

    def maxSampleCount(self) -> int:  # noqa: N802 - OMPL's name
        """:data:`MAX_GOAL_SAMPLES`: finite, so that BIT* stops asking."""
        return MAX_GOAL_SAMPLES
