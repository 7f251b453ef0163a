"""Where the tree planners aim: informed targets from which the deadline can still be met.

Goal targets come from the goal itself (:meth:`planner.tree.goals.TreeGoal.sample`:
for our :class:`~planner.space.goal.JointGoal`, :func:`planner.space.goal.sample_goal_poses`,
the one goal sampler, with the tree's generator).
"""

from __future__ import annotations

import numpy as np

from planner.problem.geometry import FreeSpace


class InformedSampler:
    """Targets from which each vehicle could still reach its goal by the deadline.

    Each vehicle's target is uniform over the free part of the ellipse with foci
    at its start ``s`` and goal ``g`` and ``|q − s| + |q − g| ≤ speed × horizon +
    tol``; its heading points at the goal.

    In 3-D (``starts`` and ``goals`` with a z column) the targets are tree poses
    ``[x, y, θ, z]``.  A flying vehicle's z is uniform over the vertical analogue
    of the ellipse, ``|z − z_s| + |z − z_g| ≤ speed × horizon × sin γ_max + tol``
    (the heights it can reach and still come back to its goal's), within the
    altitude band; a vehicle without an altitude state keeps its known altitude.
    Draws: the horizontal targets vehicle by vehicle, then the heights ``(n, N)``.

    Parameters
    ----------
    starts, goals : ndarray, shape (N, 2), or (N, 3) in 3-D
        Each vehicle's start and goal position [m].
    tolerance : float
        Goal radius [m].
    reach : float
        ``speed × horizon``: the longest way a vehicle can fly [m].
    free_space : FreeSpace
        Targets are drawn in the scenario's free space (only edges are checked
        against the problem's validity checker).
    flying : sequence of bool, optional
        In 3-D: which vehicles have an altitude state.
    climb : float
        In 3-D: ``sin γ_max``, the climb per horizontal metre.
    band : (float, float)
        In 3-D: the altitude band ``workspace.z`` [m].
    """

    def __init__(
        self,
        starts: np.ndarray,
        goals: np.ndarray,
        tolerance: float,
        reach: float,
        free_space: FreeSpace,
        flying: tuple[bool, ...] = (),
        climb: float = 0.0,
        band: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.free_space = free_space
        starts = np.asarray(starts, dtype=float)
        goals = np.asarray(goals, dtype=float)
        self.heights: np.ndarray | None = None  # (N, 2): [lo, hi] of each vehicle's z
        if starts.shape[-1] == 3:
            zs, zg = starts[:, 2], goals[:, 2]
            half = 0.5 * (reach * climb + tolerance)
            lo = np.maximum(0.5 * (zs + zg) - half, band[0])
            hi = np.minimum(0.5 * (zs + zg) + half, band[1])
            fly = np.asarray(flying, dtype=bool)
            self.heights = np.stack([np.where(fly, lo, zs), np.where(fly, hi, zs)], -1)
        self.starts = starts[:, :2]
        self.goals = goals[:, :2]
        self.tol = tolerance
        n = len(self.goals)
        a = 0.5 * (reach + tolerance)  # semi-major axis
        half = 0.5 * np.linalg.norm(self.goals - self.starts, axis=-1)  # focal half-distance
        # semi-minor axis b = √(a² − c²), at least 1 m
        self.axes = np.stack([np.full(n, a), np.sqrt(np.maximum(a * a - half * half, 1.0))], -1)
        d = self.goals - self.starts
        self.angle = np.arctan2(d[:, 1], d[:, 0])
        self.centre = 0.5 * (self.goals + self.starts)

    def headings(self, q: np.ndarray) -> np.ndarray:
        """Headings for targets at ``q`` (..., N, 2): at the goal, or along start→goal nearby."""
        d = self.goals - q
        far = np.linalg.norm(d, axis=-1) > self.tol
        return np.where(far, np.arctan2(d[..., 1], d[..., 0]), self.angle)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` joint targets ``(n, N, 3 or 4)``; vehicle by vehicle, by rejection sampling."""
        out = np.empty((n, len(self.goals), 3 if self.heights is None else 4))
        for i in range(len(self.goals)):
            out[:, i, :2] = self._vehicle(rng, n, i)
        out[..., 2] = self.headings(out[..., :2])
        if self.heights is not None:
            lo, hi = self.heights[:, 0], self.heights[:, 1]
            out[..., 3] = lo + (hi - lo) * rng.uniform(size=(n, len(self.goals)))
        return out

    def _vehicle(self, rng: np.random.Generator, n: int, i: int) -> np.ndarray:
        got = np.empty((0, 2))
        for _ in range(100):
            m = 2 * (n - len(got)) + 4
            r = np.sqrt(rng.uniform(size=m))
            a = rng.uniform(0.0, 2.0 * np.pi, size=m)
            u = np.stack([r * np.cos(a), r * np.sin(a)], -1) * self.axes[i]
            c, s = np.cos(self.angle[i]), np.sin(self.angle[i])
            q = self.centre[i] + u @ np.array([[c, s], [-s, c]])
            got = np.concatenate([got, q[self.free_space.in_free_space(q)]])
            if len(got) >= n:
                return got[:n]
        # the ellipse is almost all obstacle: fall back to the goal
        return np.concatenate([got, np.repeat(self.goals[i][None], n, axis=0)])[:n]
