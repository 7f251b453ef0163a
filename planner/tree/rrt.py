"""``rrt``, thesis Algorithm 1: sample, nearest, steer, add; stop at the first goal."""

from __future__ import annotations

import numpy as np

from planner.tree.base import TreePlanner


class RRT(TreePlanner):
    """Thesis Algorithm 1: one target per iteration, no cost; returns its first goal path."""

    anytime = False

    def propose(self) -> tuple[np.ndarray, None]:
        """One joint target, extended from its nearest node."""
        return self.sample_targets(1), None
