"""``rrt-iterative``, thesis Algorithm 2: the vehicles take turns leading.

The leader gets a random target; ``candidates`` targets for the others are drawn
within ``epsilon`` of the leader's new vertex (the point it steers to), and the
joint edge with the least cost is kept (as :class:`~planner.tree.cost_rrt.CostRRT`
keeps it).  Anytime.
"""

from __future__ import annotations

import numpy as np

from planner.tree.cost_rrt import CostRRT
from planner.tree.params import IterativeParams


class IterativeRRT(CostRRT):
    """Thesis Algorithm 2: the leader alternates; the followers' n candidates surround it."""

    Params = IterativeParams

    def propose(self) -> tuple[np.ndarray, None]:
        """Leader target plus ``candidates`` follower targets within ``epsilon`` of it."""
        V = self.tree.n_vehicles
        leader = self.iterations % V
        followers = [i for i in range(V) if i != leader]
        n = self.tree_params.candidates
        base = self.sample_targets(1)
        targets = np.repeat(base, n, axis=0)
        if self.rng.uniform() >= self.tree_params.goal_bias:
            # uniform in the disk of radius ε about the leader's target: ρ = ε √u
            r = self.tree_params.epsilon * np.sqrt(self.rng.uniform(size=(n, V - 1)))
            a = self.rng.uniform(0.0, 2.0 * np.pi, size=(n, V - 1))
            q = base[0, leader, :2] + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
            around = np.repeat(base[:, :, :2], n, axis=0)
            around[:, followers] = q
            targets[:, followers, :2] = q
            targets[:, followers, 2] = self._informed.headings(around)[:, followers]
        else:
            targets[:, followers] = self.tree.goal.sample(self.rng, n)[:, followers]
        return targets, None
