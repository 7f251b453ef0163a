"""``rrt-cost``, thesis Algorithm 3: extend toward the least predicted error of n candidates.

``candidates`` random joint targets one edge ahead of the newest vertex x_new
(within the angle its slack before the deadline allows); the EKF is rolled out
along the edge from x_new to each, and the edge with the least cost is kept; it
becomes the next x_new.  A walk that reaches the goal (or is blocked) restarts
from the node plain RRT would extend next.  Anytime: it searches until the
termination condition and returns the goal-reaching path of least cost.
"""

from __future__ import annotations

import numpy as np

from planner.tree.base import TreePlanner
from planner.tree.params import CostRRTParams
from planner.tree.steer import Edges
from planner.tree.tree import climb_slope


class CostRRT(TreePlanner):
    """Thesis Algorithm 3: of n random candidates, extend toward the least predicted error."""

    anytime = True
    Params = CostRRTParams

    def propose(self) -> tuple[np.ndarray, np.ndarray]:
        """``candidates`` joint targets around the newest vertex x_new, extended from it.

        With probability ``goal_bias`` the targets are the goals.  After a goal
        is reached (or no candidate was valid) the walk restarts from the node
        plain RRT would extend next (the nearest to a random target), which
        spreads the restarts over the unexplored parts of the tree.
        """
        n = self.tree_params.candidates
        tree = self.tree
        node = self.newest
        if node < 0:
            # Restart where plain RRT would extend: the nearest node to a random target.
            node = int(tree.nearest(self.sample_targets(1))[0])
        if node < 0:
            open_nodes = np.flatnonzero(~tree.arrived[: tree.n].all(axis=-1))
            node = int(self.rng.choice(open_nodes)) if len(open_nodes) else 0
        if self.rng.uniform() < self.tree_params.goal_bias:
            targets = tree.goal.sample(self.rng, n)
        else:
            targets = self.forward_targets(node, n)
        return targets, np.full(n, node)

    def score(self, edges: Edges) -> np.ndarray:
        """The cost's score of each candidate (:meth:`Tree.scores`, the planner's generator)."""
        return self.tree.scores(edges, self.rng)

    def choose(self, scores: np.ndarray, goal: np.ndarray) -> list[int]:
        """The candidate with the least cost.

        Goal-reaching candidates are exact solutions, while the others carry a
        straight-line continuation; letting them compete would fill the tree with
        goal leaves.  So the best goal-reaching candidate is added only when it
        beats every solution so far, and the tree grows with the best of the rest.
        """
        out = []
        if goal.any():
            i = int(np.flatnonzero(goal)[np.argmin(scores[goal])])
            known = self.tree.goal_scores()
            if not len(known) or scores[i] < known.min():
                out.append(i)
        if (~goal).any():
            out.append(int(np.flatnonzero(~goal)[np.argmin(scores[~goal])]))
        return out

    def forward_targets(self, node: int, n: int) -> np.ndarray:
        """``n`` joint targets one edge ahead of ``node``, time-aware.

        Each vehicle's target lies between half and one full edge length ``r``
        from its position, at an angle ``a`` off the line to its goal with
        ``|a| ≤ spread``, and no wider than its slack allows: the detour
        ``r (1 − cos a)`` may use at most a share ``slack_share × r / remaining``
        of the metres it can still lose before the deadline: the slack is spread
        along the way, and every target stays reachable in time.

        In 3-D a flying vehicle's target height is its height on the straight line
        to its goal's, ``r / remaining`` of the way along, plus a uniform offset of
        up to ``± r sin γ_max / 2`` (half the climb the edge allows), within the
        sampler's heights (:class:`~planner.tree.sampling.InformedSampler`); these
        draws come after the horizontal ones.  A ground vehicle keeps its altitude.
        """
        sc = self.problem.scenario
        tree, p = self.tree, self.tree_params
        pos = tree.pose[node, :, :2]
        d = tree.goal.goals[:, :2] - pos
        toward = np.arctan2(d[:, 1], d[:, 0])
        left = np.maximum(np.linalg.norm(d, axis=-1) - tree.goal.tolerance, 0.0)
        slack = sc.speed * (sc.horizon - tree.k[node] * sc.dt) - left  # (N,) [m]
        r = sc.speed * p.edge_time * self.rng.uniform(0.5, 1.0, size=(n, tree.n_vehicles))
        # Spend the slack in proportion to the way still to go, not all at once.
        share = np.minimum(1.0, p.slack_share * r / np.maximum(left, 1.0))
        widest = np.arccos(np.clip(1.0 - share * np.maximum(slack, 0.0) / r, -1.0, 1.0))
        a = toward + np.minimum(widest, p.spread) * self.rng.uniform(-1, 1, size=r.shape)
        q = pos + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
        out = np.empty(r.shape + (tree.width,))
        out[..., :2] = q
        out[..., 2] = self._informed.headings(q)
        if tree.spatial:
            z = tree.pose[node, :, 3]
            along = np.minimum(1.0, r / np.maximum(left, 1.0))
            wobble = 0.5 * r * climb_slope(sc) * self.rng.uniform(-1, 1, size=r.shape)
            lo, hi = self._informed.heights[:, 0], self._informed.heights[:, 1]
            zt = z + (tree.goal.goals[:, 2] - z) * along + wobble
            out[..., 3] = np.where(tree.flying, np.clip(zt, lo, hi), z)
        return out
