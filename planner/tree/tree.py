"""The one tree the RRT variants share: time-stamped nodes, joint steering, path extraction.

A node is a joint pose of both vehicles at one time step ``k`` (time ``k dt``),
its parent, the EKF covariance there, and which vehicles have arrived (and
their position variance at arrival).  The range needs both vehicles at the
same instant, so an edge moves **both** vehicles for the same number of steps
at the scenario speed: each follows the first ``speed × steps × dt`` metres of
its shortest Dubins curve toward its target (straight on past the target).
A vehicle arrives at the first sample inside its goal disk and holds still
from then on; a node where both have arrived is a goal node.

Every edge sample is checked (workspace, obstacles, separation) and an edge is
cut before its first invalid sample.  A node is added only if it lies within
the horizon and the straight-line time to the goals still fits before it
(``k dt + max_i (‖g_i − p_i‖ − tol) / v ≤ horizon``): a node that cannot make
the deadline is never added.  Nearest-node search is time-aware in the same
way: among the tree's nodes closest to a target it picks, by Dubins length,
one that can reach the target and then the goals by the deadline.

All of it is numpy over arrays of nodes and candidates; OMPL sees only the
final path.  :class:`TreePlanner` is the ``ob.Planner`` around it; the
variants in :mod:`planner.tree.variants` add only how they propose targets and which
candidate edge they keep.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og

from planner.costs.model import CostModel, position_var
from planner.problem.scenario import Scenario, ScenarioError
from planner.problem.trajectory import Trajectory
from planner.space import dubins
from planner.space.joint import JointProblem, array_to_state, state_to_array, steering_radius
from planner.tree.params import TreeParams


@dataclass
class Edges:
    """Candidate edges from :meth:`Tree.steer`, batched over candidates ``c``.

    Attributes
    ----------
    parent : ndarray of int, shape (c,)
    positions : ndarray, shape (c, M+1, 2, 2)
        Samples every ``dt``; past ``steps`` they repeat the last one.
    steps : ndarray of int, shape (c,)
        Number of steps of each edge.
    pose : ndarray, shape (c, 2, 3)
        Pose of each vehicle at the edge's end.
    arrived : ndarray of bool, shape (c, 2)
        Arrived by the edge's end.
    arrival_var : ndarray, shape (c, 2)
        Position variance at arrival [m²] (NaN where not arrived).
    arrival_local : ndarray of int, shape (c, 2)
        Sample index of an arrival within this edge (−1 if none).
    cov : ndarray, shape (c, 6, 6)
        Covariance at the edge's end.
    moving : ndarray of bool, shape (c, M, 2)
        Vehicle under way during each step.
    gram : ndarray, shape (c, 4, 4), or None
        Observability Gramian from the root to the edge's end (``"gramian"`` mode only).
    """

    parent: np.ndarray
    positions: np.ndarray
    steps: np.ndarray
    pose: np.ndarray
    arrived: np.ndarray
    arrival_var: np.ndarray
    arrival_local: np.ndarray
    cov: np.ndarray
    moving: np.ndarray
    gram: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.parent)

    @property
    def goal(self) -> np.ndarray:
        """Edges ending at a goal node."""
        return self.arrived.all(axis=-1)

    def end_positions(self) -> np.ndarray:
        """Positions at the edge ends, shape (c, 2, 2)."""
        return self.positions[np.arange(len(self)), self.steps]


class Tree:
    """Time-stamped joint tree with cached covariances (arrays grow by doubling).

    Parameters
    ----------
    problem : JointProblem
        Scenario and batched validity checker.
    cost : CostModel
        Covariance rollouts.
    params : TreeParams
    """

    def __init__(self, problem: JointProblem, cost: CostModel, params: TreeParams) -> None:
        sc = problem.scenario
        self.scenario = sc
        self.checker = problem.checker
        self.cost = cost
        self.params = params
        self.radius = steering_radius(sc)
        self.step_len = sc.speed * sc.dt
        self.min_steps = max(1, int(round(params.min_edge_time / sc.dt)))
        self.max_steps = max(self.min_steps, int(round(params.edge_time / sc.dt)))
        self.horizon_steps = sc.horizon_steps
        self.goals = sc.goals
        self.n = 0

    # ------------------------------------------------------------------ storage
    def reset(self, start: np.ndarray, P0: np.ndarray) -> None:
        """Empty the tree and add the root at ``start`` (6,) with covariance ``P0``."""
        cap = 1024
        self.pose = np.zeros((cap, 2, 3))
        self.k = np.zeros(cap, dtype=int)
        self.parent = np.full(cap, -1, dtype=int)
        self.cov = np.zeros((cap, 6, 6))
        self.arrived = np.zeros((cap, 2), dtype=bool)
        self.arrival_var = np.full((cap, 2), np.nan)
        self.arrival_k = np.full((cap, 2), -1, dtype=int)
        self.gram = np.zeros((cap, 4, 4))
        self.samples: list[np.ndarray] = []
        self.goal_nodes: list[int] = []
        self.pose[0] = np.asarray(start, dtype=float).reshape(2, 3)
        self.cov[0] = P0
        d = np.linalg.norm(self.pose[0, :, :2] - self.goals, axis=-1)
        self.arrived[0] = d <= self.scenario.goal_tolerance
        self.arrival_var[0] = np.where(self.arrived[0], position_var(P0), np.nan)
        self.arrival_k[0] = np.where(self.arrived[0], 0, -1)
        self.samples.append(self.pose[0][None, :, :2].copy())
        if self.cost.mode == "gramian":
            self.gram[0] = self.cost.sample_gramians(self.pose[0, :, :2], self.scenario.dt)
        self.n = 1

    def _grow(self) -> None:
        for name in ("pose", "k", "parent", "cov", "arrived", "arrival_var", "arrival_k", "gram"):
            a = getattr(self, name)
            setattr(self, name, np.concatenate([a, np.empty_like(a)]))

    def add(self, edges: Edges, i: int) -> int:
        """Add candidate ``i`` of ``edges`` as a node; returns its index."""
        if self.n == len(self.k):
            self._grow()
        j, p, m = self.n, int(edges.parent[i]), int(edges.steps[i])
        self.pose[j] = edges.pose[i]
        self.k[j] = self.k[p] + m
        self.parent[j] = p
        self.cov[j] = edges.cov[i]
        self.arrived[j] = edges.arrived[i]
        self.arrival_var[j] = edges.arrival_var[i]
        if edges.gram is not None:
            self.gram[j] = edges.gram[i]
        local = edges.arrival_local[i]
        self.arrival_k[j] = np.where(local >= 0, self.k[p] + local, self.arrival_k[p])
        self.samples.append(edges.positions[i, : m + 1].copy())
        self.n += 1
        if self.arrived[j].all():
            self.goal_nodes.append(j)
        return j

    # ------------------------------------------------------------------ search
    def remaining_steps(self, positions: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """Straight-line lower bound on the steps still needed to the goals, ``(..., 2, 2)``."""
        d = np.linalg.norm(positions - self.goals, axis=-1) - self.scenario.goal_tolerance
        d = np.where(arrived, 0.0, np.maximum(d, 0.0))
        return d.max(axis=-1) / self.step_len

    def nearest(self, targets: np.ndarray) -> np.ndarray:
        """Time-aware nearest node to each joint target ``(c, 2, 3)``; −1 where none fits.

        Of the ``nearest_pool`` nodes closest in the plane (the worse vehicle's
        distance), the one with the least Dubins length (again the worse
        vehicle's: both move together) among those that can reach the target and
        then the goals by the deadline.  Goal nodes are never extended.
        """
        n = self.n
        pos = self.pose[:n, :, :2]
        arrived = self.arrived[:n]
        planar = np.linalg.norm(pos[None] - targets[:, None, :, :2], axis=-1)  # (c, n, 2)
        planar = np.where(arrived[None], 0.0, planar).max(axis=-1)
        planar[:, arrived.all(axis=-1)] = np.inf
        pool = min(self.params.nearest_pool, n)
        idx = np.argpartition(planar, pool - 1, axis=1)[:, :pool]  # (c, pool)
        _, seg = dubins.shortest_paths(self.pose[idx], targets[:, None], self.radius)
        length = np.where(self.arrived[idx], 0.0, seg.sum(axis=-1)).max(axis=-1)
        arrive_k = self.k[idx] + length / self.step_len
        left = self.remaining_steps(targets[:, None, :, :2], self.arrived[idx])
        fits = (arrive_k + left <= self.horizon_steps) & np.isfinite(
            np.take_along_axis(planar, idx, axis=1)
        )
        score = np.where(fits, length, np.inf)
        best = np.argmin(score, axis=1)
        rows = np.arange(len(targets))
        return np.where(np.isfinite(score[rows, best]), idx[rows, best], -1)

    # ------------------------------------------------------------------ steering
    def steer(self, parents: np.ndarray, targets: np.ndarray) -> Edges | None:
        """Edges from ``parents`` toward joint ``targets``; only the valid ones are returned."""
        sc = self.scenario
        keep = parents >= 0
        parents, targets = parents[keep], targets[keep]
        if len(parents) == 0:
            return None
        c = len(parents)
        pose0 = self.pose[parents]
        arr0 = self.arrived[parents]
        word, seg = dubins.shortest_paths(pose0, targets, self.radius)
        length = np.where(arr0, 0.0, seg.sum(axis=-1)).max(axis=-1)
        m = np.clip(np.ceil(length / self.step_len - 1e-9), self.min_steps, self.max_steps)
        m = np.minimum(m.astype(int), self.horizon_steps - self.k[parents])
        M = int(max(m.max(), 1))
        j = np.arange(M + 1)
        s = np.broadcast_to(j * self.step_len, (c, 2, M + 1))
        poses = dubins.sample(pose0, word, seg, self.radius, s)  # (c, 2, M+1, 3)
        poses = np.where(arr0[:, :, None, None], pose0[:, :, None, :], poses)
        pos = np.swapaxes(poses[..., :2], 1, 2).copy()  # (c, M+1, 2, 2)

        # Arrival: first sample inside the goal disk; the vehicle holds from there.
        J = j[None, :, None]
        dist = np.linalg.norm(pos - self.goals, axis=-1)  # (c, M+1, 2)
        inside = (dist <= sc.goal_tolerance) & (J >= 1) & (J <= m[:, None, None])
        inside &= ~arr0[:, None, :]
        has = inside.any(axis=1)
        first = np.where(has, np.argmax(inside, axis=1), M + 1)  # (c, 2)
        held = np.take_along_axis(pos, np.minimum(first, M)[:, None, :, None], axis=1)
        pos = np.where((J > first[:, None, :])[..., None], held, pos)

        # Cut before the first invalid sample; arrivals after the cut do not count.
        bad = ~self.checker.valid(pos) & (j[None] >= 1) & (j[None] <= m[:, None])
        cut = np.where(bad.any(axis=1), np.argmax(bad, axis=1) - 1, m)
        has &= first <= cut[:, None]
        first = np.where(has, first, M + 1)
        done = arr0 | has
        goal = done.all(axis=-1)
        end = np.where(goal, np.where(arr0, 0, first).max(axis=-1), cut)
        ok = (end >= 1) & (goal | (end >= np.minimum(m, self.min_steps)))

        # Deadline: the straight-line time to the goals must still fit.
        rows = np.arange(c)
        end_pos = pos[rows, end]
        k_end = self.k[parents] + end
        ok &= k_end + self.remaining_steps(end_pos, done) <= self.horizon_steps + 1e-9
        if not ok.any():
            return None
        sel = np.flatnonzero(ok)
        pos, poses, pose0 = pos[sel], poses[sel], pose0[sel]
        end, first, has, arr0, done = end[sel], first[sel], has[sel], arr0[sel], done[sel]
        parents = parents[sel]
        rows = np.arange(len(sel))
        # Past its end an edge repeats its last sample (no motion, no noise).
        pos = np.where((j[None, :] > end[:, None])[..., None, None], pos[rows, end][:, None], pos)
        step_j = j[None, :-1, None]
        moving = (~arr0[:, None, :]) & (step_j < first[:, None, :]) & (step_j < end[:, None, None])
        hist = self.cost.edge_rollout(self.cov[parents], pos, moving)
        at = np.minimum(np.where(has, first, end[:, None]), M)  # (c, 2): sample of the end pose
        var_at = np.take_along_axis(position_var(hist), at[:, None, :], axis=1)[:, 0]
        arrival_var = np.where(arr0, self.arrival_var[parents], np.where(has, var_at, np.nan))
        end_pose = np.take_along_axis(poses, at[:, :, None, None], axis=2)[:, :, 0]
        end_pose = np.where(arr0[..., None], pose0, end_pose)
        return Edges(
            parent=parents,
            positions=pos,
            steps=end,
            pose=end_pose,
            arrived=done,
            arrival_var=arrival_var,
            arrival_local=np.where(has, first, -1),
            cov=hist[rows, end],
            moving=moving,
            gram=(
                self.gram[parents] + self.cost.edge_gramian(pos, end)
                if self.cost.mode == "gramian"
                else None
            ),
        )

    def predicted_final_var(
        self, edges: Edges, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Predicted position variance of each vehicle at its arrival, shape (c, 2) [m²].

        In ``"sampled"`` cost mode (needs ``rng``) the simulated error at the
        edge's end (or arrival) replaces the rollout's variance there.
        """
        final = self.cost.predicted_final_var(
            edges.end_positions(), edges.cov, edges.arrived, edges.arrival_var
        )
        if self.cost.mode != "sampled":
            return final
        here = edges.arrival_local >= 0
        at = np.where(here, edges.arrival_local, edges.steps[:, None])
        predicted = np.where(here, edges.arrival_var, position_var(edges.cov))
        sampled = self.cost.sampled_var(
            self.cov[edges.parent], edges.positions, edges.moving, at, rng
        )
        before = self.arrived[edges.parent]
        return np.where(before, final, final - predicted + sampled)

    def scores(self, edges: Edges, rng: np.random.Generator | None = None) -> np.ndarray:
        """Scalar cost of each candidate edge (lower is better), shape (c,).

        The predicted final RMSE [m] (rollout and sampled modes) or the Gramian
        cost of the whole path (``"gramian"`` mode).
        """
        if self.cost.mode == "gramian":
            return self.cost.gramian_score(edges.gram, edges.end_positions(), edges.arrived)
        return CostModel.score(self.predicted_final_var(edges, rng))

    # ------------------------------------------------------------------ results
    def branch(self, node: int) -> list[int]:
        """Node indices from the root to ``node``."""
        out = []
        while node >= 0:
            out.append(node)
            node = int(self.parent[node])
        return out[::-1]

    def branch_positions(self, node: int) -> np.ndarray:
        """Positions at every step from the root to ``node``, shape (k+1, 2, 2)."""
        nodes = self.branch(node)
        parts = [self.samples[nodes[0]]] + [self.samples[i][1:] for i in nodes[1:]]
        return np.concatenate(parts, axis=0)

    def trajectory(self, node: int, planner: str) -> Trajectory:
        """The :class:`Trajectory` of the branch to goal node ``node``."""
        pos = self.branch_positions(node)
        arrival = self.arrival_k[node]
        paths = tuple(pos[: int(arrival[i]) + 1, i] for i in range(2))
        return Trajectory.from_positions(self.scenario.dt, paths, planner)

    def goal_scores(self) -> np.ndarray:
        """Cost of every goal node (in :attr:`goal_nodes` order), as :meth:`scores` rates it."""
        if not self.goal_nodes:
            return np.zeros(0)
        if self.cost.mode == "gramian":
            from estimation.observability import cost_from_gramian

            return cost_from_gramian(self.gram[self.goal_nodes], self.cost.gramian_measure)
        return CostModel.score(self.arrival_var[self.goal_nodes])

    def edge_segments(self) -> np.ndarray:
        """Edges for the tree figure: ``(E, 2 vehicles, 2 endpoints, 2)`` [m]."""
        child = np.arange(1, self.n)
        a = self.pose[self.parent[child], :, :2]
        b = self.pose[child, :, :2]
        return np.stack([a, b], axis=2)


class TreePlanner(ob.Planner):
    """An ``ob.Planner`` growing a :class:`Tree`; subclasses say how to propose and pick.

    Subclasses set :attr:`anytime` and implement :meth:`propose` (joint targets)
    and, when they score candidates, :meth:`choose`.

    Parameters
    ----------
    problem : JointProblem
        The problem whose ``si`` the planner runs on.
    name : str
        Planner name (also the ``[planners.<name>]`` table).
    seed : int
        Seeds the numpy generator behind every random draw (OMPL's RNG is unused).
    params : TreeParams, optional
        Defaults to the scenario's table for ``name``.
    progress : callable, optional
        ``progress(fraction, message)``, called about every 0.25 s with the
        fraction of ``time_limit`` used.
    time_limit : float
        Only for the progress fraction [s].
    """

    anytime = False

    def __init__(
        self,
        problem: JointProblem,
        name: str,
        seed: int,
        params: TreeParams | None = None,
        progress: Callable[[float, str], None] | None = None,
        time_limit: float = 0.0,
    ) -> None:
        super().__init__(problem.si, name)
        self.problem = problem
        self.params = params or TreeParams.from_scenario(problem.scenario, name)
        try:
            self.cost = CostModel(
                problem.scenario,
                to_go_step=self.params.to_go_step,
                mode=self.params.cost_mode,
                sample_runs=self.params.sample_runs,
                gramian_measure=self.params.gramian_measure,
            )
        except ValueError as exc:
            raise ScenarioError(f"{problem.scenario.source}: planners.{name}: {exc}") from None
        self.tree = Tree(problem, self.cost, self.params)
        self.rng = np.random.default_rng(seed)
        self.progress = progress
        self.time_limit = time_limit
        self.iterations = 0
        self.first_solution_s: float | None = None
        self._first_goal_index = 0
        self.newest = -1  # x_new: the last non-goal node added (−1: none this iteration)
        self._informed = _InformedSampler(problem.scenario, problem.checker)

    # ------------------------------------------------------------------ hooks
    def propose(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Joint targets ``(c, 2, 3)`` and their parents (``None``: the nearest nodes)."""
        raise NotImplementedError

    def choose(self, edges: Edges) -> list[int]:
        """Indices of the candidate edges to add (default: the first)."""
        return [0]

    # ------------------------------------------------------------------ helpers
    def sample_targets(self, n: int) -> np.ndarray:
        """``n`` joint targets: the goals with probability ``goal_bias``, else informed samples."""
        t = self._informed.sample(self.rng, n)
        to_goal = self.rng.uniform(size=n) < self.params.goal_bias
        if to_goal.any():
            t[to_goal] = self._informed.goal_targets(self.rng, int(to_goal.sum()))
        return t

    def forward_targets(self, node: int, n: int) -> np.ndarray:
        """``n`` joint targets one edge ahead of ``node``, time-aware.

        Each vehicle's target lies between half and one full edge length ``r``
        from its position, at an angle ``a`` off the line to its goal with
        ``|a| ≤ spread``, and no wider than its slack allows: the detour
        ``r (1 − cos a)`` may use at most a share ``slack_share × r / remaining``
        of the metres it can still lose before the deadline: the slack is spread
        along the way, and every target stays reachable in time.
        """
        sc = self.problem.scenario
        tree = self.tree
        pos = tree.pose[node, :, :2]
        d = tree.goals - pos
        toward = np.arctan2(d[:, 1], d[:, 0])
        left = np.maximum(np.linalg.norm(d, axis=-1) - sc.goal_tolerance, 0.0)
        slack = sc.speed * (sc.horizon - tree.k[node] * sc.dt) - left  # (2,) [m]
        r = sc.speed * self.params.edge_time * self.rng.uniform(0.5, 1.0, size=(n, 2))
        # Spend the slack in proportion to the way still to go, not all at once.
        share = np.minimum(1.0, self.params.slack_share * r / np.maximum(left, 1.0))
        widest = np.arccos(np.clip(1.0 - share * np.maximum(slack, 0.0) / r, -1.0, 1.0))
        a = toward + np.minimum(widest, self.params.spread) * self.rng.uniform(-1, 1, size=(n, 2))
        q = pos + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
        out = np.empty((n, 2, 3))
        out[..., :2] = q
        out[..., 2] = self._informed.headings(q)
        return out

    def best_goal(self) -> int | None:
        """The goal node to return: the first for ``rrt``, the least predicted error otherwise."""
        goals = self.tree.goal_nodes
        if not goals:
            return None
        if not self.anytime:
            return goals[self._first_goal_index]
        return goals[int(np.argmin(self.tree.goal_scores()))]

    # ------------------------------------------------------------------ OMPL
    def clear(self) -> None:
        """Forget the tree (the random stream continues, as in OMPL's planners)."""
        super().clear()
        self.tree.n = 0
        self.iterations = 0
        self.first_solution_s = None
        self.newest = -1

    def solve(self, ptc: ob.PlannerTerminationCondition) -> ob.PlannerStatus:
        """Grow the tree until ``ptc`` (or, for ``rrt``, a new goal node)."""
        t0 = time.perf_counter()
        if self.tree.n == 0:
            start = self.getPlannerInputStates().nextStart()
            if start is None:
                return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
            x0 = state_to_array(start)
            if not (np.isfinite(x0).all() and self.problem.checker.valid(x0.reshape(2, 3)[:, :2])):
                return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
            self.tree.reset(x0, self.problem.scenario.initial_covariance())
        found = len(self.tree.goal_nodes)
        limit = self.params.max_iterations
        first = self.iterations
        next_report = t0
        while not ptc():
            if limit and self.iterations - first >= limit:
                break
            self.iterations += 1
            self._iterate()
            if len(self.tree.goal_nodes) > found:
                if self.first_solution_s is None:
                    self.first_solution_s = time.perf_counter() - t0
                if not self.anytime:
                    self._first_goal_index = found
                    break
            if self.progress is not None and time.perf_counter() >= next_report:
                next_report += 0.25
                self._report(t0)
        best = self.best_goal()
        if best is None:
            return ob.PlannerStatus(ob.PlannerStatus.TIMEOUT)
        self._add_solution(best)
        return ob.PlannerStatus(ob.PlannerStatus.EXACT_SOLUTION)

    def _iterate(self) -> None:
        targets, parents = self.propose()
        if parents is None:
            parents = self.tree.nearest(targets)
        edges = self.tree.steer(parents, targets)
        self.newest = -1
        if edges is not None:
            for i in self.choose(edges):
                j = self.tree.add(edges, i)
                if not edges.goal[i]:
                    self.newest = j

    def _report(self, t0: float) -> None:
        frac = (time.perf_counter() - t0) / self.time_limit if self.time_limit > 0 else 0.0
        scores = self.tree.goal_scores()
        unit = " (Gramian cost)" if self.cost.mode == "gramian" else " m"
        best = f", best {scores.min():.4g}{unit}" if len(scores) else ""
        self.progress(
            min(frac, 1.0),
            f"{self.getName()}: {self.iterations} iterations, {self.tree.n} nodes, "
            f"{len(scores)} solutions{best}",
        )

    def _add_solution(self, node: int) -> None:
        si = self.getSpaceInformation()
        path = og.PathGeometric(si)
        state = si.allocState()
        for i in self.tree.branch(node):
            array_to_state(self.tree.pose[i].reshape(6), state)
            path.append(state)
        self.getProblemDefinition().addSolutionPath(path, False, 0.0, self.getName())

    # ------------------------------------------------------------------ results
    def result_trajectory(self) -> Trajectory | None:
        """Trajectory of :meth:`best_goal` (``None`` before a solution)."""
        best = self.best_goal()
        return None if best is None else self.tree.trajectory(best, self.getName())

    def result_info(self) -> dict:
        """Extras for :class:`~planner.registry.PlanResult`: tree, cost, counts."""
        info: dict = {
            "iterations": self.iterations,
            "nodes": self.tree.n,
            "solutions": len(self.tree.goal_nodes),
            "time_to_first_solution_s": self.first_solution_s,
        }
        if self.tree.n:
            info["tree"] = self.tree.edge_segments()
        best = self.best_goal()
        if best is not None:
            var = self.tree.arrival_var[best]
            info["predicted_final_rmse"] = np.sqrt(var).tolist()
            info["predicted_cost"] = float(CostModel.score(var))
            if self.cost.mode == "gramian":
                info["gramian_cost"] = float(
                    self.tree.goal_scores()[self.tree.goal_nodes.index(best)]
                )
            info["path"] = [self.tree.samples[i][-1].tolist() for i in self.tree.branch(best)]
        return info


class _InformedSampler:
    """Targets from which each vehicle could still reach its goal by the deadline.

    Each vehicle's target is uniform over the free part of the ellipse with foci
    at its start and goal and ``|q − s| + |q − g| ≤ speed × horizon + tol``; its
    heading points at the goal.
    """

    def __init__(self, scenario: Scenario, checker) -> None:
        self.checker = checker
        self.starts = scenario.start_state.reshape(2, 3)[:, :2]
        self.goals = scenario.goals
        self.tol = scenario.goal_tolerance
        a = 0.5 * (scenario.speed * scenario.horizon + scenario.goal_tolerance)
        half = 0.5 * np.linalg.norm(self.goals - self.starts, axis=-1)
        self.axes = np.stack([np.full(2, a), np.sqrt(np.maximum(a * a - half * half, 1.0))], -1)
        d = self.goals - self.starts
        self.angle = np.arctan2(d[:, 1], d[:, 0])
        self.centre = 0.5 * (self.goals + self.starts)

    def headings(self, q: np.ndarray) -> np.ndarray:
        """Headings for targets at ``q`` (..., 2, 2): at the goal, or along start→goal nearby."""
        d = self.goals - q
        far = np.linalg.norm(d, axis=-1) > self.tol
        return np.where(far, np.arctan2(d[..., 1], d[..., 0]), self.angle)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        out = np.empty((n, 2, 3))
        for i in range(2):
            got = np.empty((0, 2))
            for _ in range(100):
                m = 2 * (n - len(got)) + 4
                r = np.sqrt(rng.uniform(size=m))
                a = rng.uniform(0.0, 2.0 * np.pi, size=m)
                u = np.stack([r * np.cos(a), r * np.sin(a)], -1) * self.axes[i]
                c, s = np.cos(self.angle[i]), np.sin(self.angle[i])
                q = self.centre[i] + u @ np.array([[c, s], [-s, c]])
                got = np.concatenate([got, q[self.checker.in_free_space(q)]])
                if len(got) >= n:
                    break
            else:  # the ellipse is almost all obstacle: fall back to the goal
                got = np.concatenate([got, np.repeat(self.goals[i][None], n, axis=0)])
            out[:, i, :2] = got[:n]
        out[..., 2] = self.headings(out[..., :2])
        return out

    def goal_targets(self, rng: np.random.Generator, n: int) -> np.ndarray:
        r = 0.5 * self.tol * np.sqrt(rng.uniform(size=(n, 2)))
        a = rng.uniform(0.0, 2.0 * np.pi, size=(n, 2))
        q = self.goals + np.stack([r * np.cos(a), r * np.sin(a)], -1)
        out = np.empty((n, 2, 3))
        out[..., :2] = q
        out[..., 2] = self.angle
        return out
