"""The three RRT variants of thesis §4.8–4.10 and their registry entries.

All three grow the same :class:`~planner.tree.tree.Tree` (time-stamped joint nodes,
cached covariances, joint Dubins steering); each adds only its selection rule:

- ``rrt`` (Algorithm 1): one target per iteration, no cost; returns its first
  goal-reaching path.
- ``rrt-iterative`` (Algorithm 2): the vehicles take turns leading.  The leader
  gets a random target; ``candidates`` targets for the follower are drawn within
  ``epsilon`` of the leader's new vertex (the point it steers to), and the
  joint edge with the least predicted final error is kept.
- ``rrt-cost`` (Algorithm 3): ``candidates`` random joint targets one edge
  ahead of the newest vertex x_new (within the angle its slack before the
  deadline allows), the EKF is rolled out along the edge from x_new to each,
  and the edge with the least predicted final error is kept; it becomes the
  next x_new.  A walk that reaches the goal (or is blocked) restarts from the
  node plain RRT would extend next.

The last two are anytime: they search until the termination condition and
return the goal-reaching path with the least predicted final error.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable

import numpy as np

from planner.problem.scenario import Scenario, ScenarioError
from planner.registry import PlanningError, PlanResult, checked_result, register, search_budget
from planner.space.joint import make_setup
from planner.tree.params import TreeParams
from planner.tree.tree import Edges, TreePlanner


class RRT(TreePlanner):
    """Thesis Algorithm 1: sample, nearest, steer, add; stop at the first goal."""

    anytime = False

    def propose(self) -> tuple[np.ndarray, None]:
        """One joint target, extended from its nearest node."""
        return self.sample_targets(1), None


class CostRRT(TreePlanner):
    """Thesis Algorithm 3: of n random candidates, extend toward the least predicted error."""

    anytime = True

    def propose(self) -> tuple[np.ndarray, np.ndarray]:
        """``candidates`` joint targets around the newest vertex x_new, extended from it.

        With probability ``goal_bias`` the targets are the goals.  After a goal
        is reached (or no candidate was valid) the walk restarts from the node
        plain RRT would extend next (the nearest to a random target), which
        spreads the restarts over the unexplored parts of the tree.
        """
        n = self.params.candidates
        tree = self.tree
        node = self.newest
        if node < 0:
            # Restart where plain RRT would extend: the nearest node to a random target.
            node = int(tree.nearest(self.sample_targets(1))[0])
        if node < 0:
            open_nodes = np.flatnonzero(~tree.arrived[: tree.n].all(axis=-1))
            node = int(self.rng.choice(open_nodes)) if len(open_nodes) else 0
        if self.rng.uniform() < self.params.goal_bias:
            targets = self._informed.goal_targets(self.rng, n)
        else:
            targets = self.forward_targets(node, n)
        return targets, np.full(n, node)

    def choose(self, edges: Edges) -> list[int]:
        """The candidate with the least predicted final error.

        Goal-reaching candidates are exact solutions, while the others carry a
        straight-line continuation; letting them compete would fill the tree with
        goal leaves.  So the best goal-reaching candidate is added only when it
        beats every solution so far, and the tree grows with the best of the rest.
        """
        score = self.tree.scores(edges, self.rng)
        goal = edges.goal
        out = []
        if goal.any():
            i = int(np.flatnonzero(goal)[np.argmin(score[goal])])
            known = self.tree.goal_scores()
            if not len(known) or score[i] < known.min():
                out.append(i)
        if (~goal).any():
            out.append(int(np.flatnonzero(~goal)[np.argmin(score[~goal])]))
        return out


class IterativeRRT(CostRRT):
    """Thesis Algorithm 2: the leader alternates; the follower's n candidates surround it."""

    def propose(self) -> tuple[np.ndarray, None]:
        """Leader target plus ``candidates`` follower targets within ``epsilon`` of it."""
        leader = self.iterations % 2
        follower = 1 - leader
        n = self.params.candidates
        base = self.sample_targets(1)
        targets = np.repeat(base, n, axis=0)
        if self.rng.uniform() >= self.params.goal_bias:
            r = self.params.epsilon * np.sqrt(self.rng.uniform(size=n))
            a = self.rng.uniform(0.0, 2.0 * np.pi, size=n)
            q = base[0, leader, :2] + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
            targets[:, follower, :2] = q
            targets[:, follower, 2] = self._informed.headings(
                np.broadcast_to(q[:, None], (n, 2, 2))
            )[:, follower]
        else:
            targets[:, follower] = self._informed.goal_targets(self.rng, n)[:, follower]
        return targets, None


def _tree_plan(cls: type[TreePlanner], name: str) -> Callable[..., PlanResult]:
    def plan(
        scenario: Scenario,
        *,
        seed: int,
        time_limit: float,
        progress: Callable[[float, str], None] | None = None,
    ) -> PlanResult:
        t0 = time.perf_counter()
        try:
            params = TreeParams.from_scenario(scenario, name)
        except ScenarioError as exc:  # the CLI reports planning errors with exit code 2
            raise PlanningError(str(exc)) from None
        problem = make_setup(scenario, seed)
        planner = cls(problem, name, seed, params, progress=progress, time_limit=time_limit)
        problem.setup.setPlanner(planner)
        problem.setup.solve(search_budget(time_limit, t0))
        exact = problem.setup.haveExactSolutionPath()
        trajectory = planner.result_trajectory() if exact else None
        info = planner.result_info()
        elapsed = time.perf_counter() - t0
        del planner
        problem.release()
        gc.collect()
        return checked_result(trajectory, scenario, elapsed, info)

    plan.__name__ = f"plan_{name.replace('-', '_')}"
    plan.__doc__ = f"Plan with ``{name}`` (see :mod:`planner.tree.variants`)."
    return plan


plan_rrt = register("rrt", "thesis Algorithm 1: RRT on the joint two-Dubins space")(
    _tree_plan(RRT, "rrt")
)
plan_rrt_iterative = register(
    "rrt-iterative",
    "thesis Algorithm 2: vehicles take turns, least predicted error of n follower candidates",
)(_tree_plan(IterativeRRT, "rrt-iterative"))
plan_rrt_cost = register(
    "rrt-cost", "thesis Algorithm 3: extend toward the least predicted error of n candidates"
)(_tree_plan(CostRRT, "rrt-cost"))
