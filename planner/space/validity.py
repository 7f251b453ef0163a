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

from planner.problem.geometry import FreeSpace
from planner.space.state_space import array_to_state

#: ``invalid(poses, mask) -> bad``: poses ``(c, M+1, N, 3)``, mask and result ``(c, M+1)``.
SampleChecker = Callable[[np.ndarray, np.ndarray], np.ndarray]


class FreeSpaceChecker(ob.StateValidityChecker):
    """The problem's validity checker: :class:`FreeSpace` one joint state at a time.

    Parameters
    ----------
    si : ob.SpaceInformation
        The joint space's information (its states have one Dubins part per vehicle).
    free_space : FreeSpace
        Workspace, obstacles and separation of the scenario.
    n_vehicles : int
        Vehicles N in a joint state.
    """

    def __init__(self, si: ob.SpaceInformation, free_space: FreeSpace, n_vehicles: int) -> None:
        super().__init__(si)
        self.free_space = free_space
        self.n_vehicles = n_vehicles

    def isValid(self, state: ob.State) -> bool:  # noqa: N802 - OMPL's name
        """Whether ``state`` is in free space (a Python ``bool``, as OMPL requires)."""
        p = [(s.getX(), s.getY()) for s in (state[i] for i in range(self.n_vehicles))]
        return bool(self.free_space.valid(np.array(p)))


def sample_checker(si: ob.SpaceInformation) -> SampleChecker:
    """The validity of edge samples under ``si``'s checker, batched when it is ours.

    The returned ``invalid(poses, mask)`` takes joint poses ``(c, M+1, N, 3)``
    ``[x, y, θ]`` and the samples that matter ``mask`` ``(c, M+1)``, and marks
    invalid samples ``(c, M+1)``.  For a :class:`FreeSpaceChecker` every masked
    invalid sample is marked; for any other checker each row is checked in order
    up to and including its first invalid sample (the later ones are left
    unmarked: the edge is cut there anyway).
    """
    checker = si.getStateValidityChecker()
    if isinstance(checker, FreeSpaceChecker):
        free = checker.free_space

        def batched(poses: np.ndarray, mask: np.ndarray) -> np.ndarray:
            return ~free.valid(poses[..., :2]) & mask

        return batched

    state = si.allocState()

    def one_by_one(poses: np.ndarray, mask: np.ndarray) -> np.ndarray:
        bad = np.zeros(mask.shape, dtype=bool)
        cut = np.zeros(mask.shape[0], dtype=bool)  # row already has its first invalid sample
        rows = poses.reshape(poses.shape[:2] + (-1,))
        for c, j in zip(*np.nonzero(mask), strict=True):  # row by row, samples in order
            if not cut[c]:
                bad[c, j] = cut[c] = not si.isValid(array_to_state(rows[c, j], state))
        return bad

    return one_by_one
