"""State validity as OMPL sees it, and as our planners check it: one state or whole edges.

:class:`FreeSpaceChecker` is the problem's ``ob.StateValidityChecker``: a joint
state is valid when :class:`~planner.problem.geometry.FreeSpace` says so (every
vehicle in the workspace and outside every obstacle, every pair at least
``min_separation`` apart).  OMPL's planners call :meth:`FreeSpaceChecker.isValid`
one state at a time.

Our tree planners check every sample of many candidate edges at once.
:func:`sample_checker` gives them the checker of a ``SpaceInformation``,
batched: when the checker is a :class:`FreeSpaceChecker` the whole array goes to
numpy in one call; any other checker (a user's, whatever it is) is asked
through ``si.isValid`` one sample at a time, in order, stopping at each edge's
first invalid sample.  Both give the same answer for the same rule.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from ompl import base as ob

from estimation.models import Team
from planner.problem.geometry import FreeSpace
from planner.space.state_space import (
    array_to_state,
    joint_row,
    pose_positions,
    state_to_array,
    tree_poses,
)

#: ``invalid(poses, mask) -> bad``: tree poses ``(c, M+1, N, 3 or 4)``
#: (:mod:`planner.space.state_space`), mask and result ``(c, M+1)``.
SampleChecker = Callable[[np.ndarray, np.ndarray], np.ndarray]


class FreeSpaceChecker(ob.StateValidityChecker):
    """The problem's validity checker: :class:`FreeSpace` one joint state at a time.

    Parameters
    ----------
    si : ob.SpaceInformation
        The joint space's information (one part per vehicle, in its model's space).
    free_space : FreeSpace
        Workspace, obstacles and separation of the scenario.
    team : Team or int
        The vehicles (an ``int`` N: N unicycles).
    pitch_limits : dict of int to float, optional
        Vehicle index → the steepest pitch [rad] it flies
        (:func:`~planner.space.state_space.flyable_pitch`): a state of a curve-pitched
        space (``VanaOwenStateSpace``) steeper than that is invalid.  OMPL's own
        planners reach such states by interpolating (a VanaOwen path between two
        nearby states can loop in the vertical plane, pitch up to π); our model does
        not fly them.  Our planners write every state at pitch 0.
    """

    def __init__(
        self,
        si: ob.SpaceInformation,
        free_space: FreeSpace,
        team: Team | int,
        pitch_limits: dict[int, float] | None = None,
    ) -> None:
        super().__init__(si)
        self.free_space = free_space
        self.team = Team.uniform(team) if isinstance(team, int | np.integer) else team
        self.n_vehicles = self.team.size
        self.pitch_limits = dict(pitch_limits or {})

    def isValid(self, state: ob.State) -> bool:  # noqa: N802 - OMPL's name
        """Whether ``state`` is in free space (a Python ``bool``, as OMPL requires)."""
        for i, limit in self.pitch_limits.items():
            if abs(state[i].getPitch()) > limit * (1 + 1e-9):
                return False
        p = pose_positions(tree_poses(state_to_array(state, self.team), self.team))
        return bool(self.free_space.valid(p))


def sample_checker(si: ob.SpaceInformation, team: Team | None = None) -> SampleChecker:
    """The validity of edge samples under ``si``'s checker, batched when it is ours.

    The returned ``invalid(poses, mask)`` takes joint tree poses ``(c, M+1, N, 3)``
    ``[x, y, θ]`` (``(…, 4)`` ``[x, y, θ, z]`` in 3-D) and the samples that matter
    ``mask`` ``(c, M+1)``, and marks
    invalid samples ``(c, M+1)``.  For a :class:`FreeSpaceChecker` every masked
    invalid sample is marked; for any other checker each row is checked in order
    up to and including its first invalid sample (the later ones are left
    unmarked: the edge is cut there anyway).  ``team`` gives the joint rows the
    other checker is asked (default: unicycles).
    """
    checker = si.getStateValidityChecker()
    if isinstance(checker, FreeSpaceChecker):
        free = checker.free_space

        def batched(poses: np.ndarray, mask: np.ndarray) -> np.ndarray:
            return ~free.valid(pose_positions(poses)) & mask

        return batched

    state = si.allocState()

    def one_by_one(poses: np.ndarray, mask: np.ndarray) -> np.ndarray:
        bad = np.zeros(mask.shape, dtype=bool)
        cut = np.zeros(mask.shape[0], dtype=bool)  # row already has its first invalid sample
        rows = (
            joint_row(poses, team) if team is not None else poses.reshape(poses.shape[:2] + (-1,))
        )
        for c, j in zip(*np.nonzero(mask), strict=True):  # row by row, samples in order
            if not cut[c]:
                bad[c, j] = cut[c] = not si.isValid(array_to_state(rows[c, j], state, team))
        return bad

    return one_by_one
