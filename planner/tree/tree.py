"""The one tree the RRT variants share: time-stamped nodes, nearest-node search, results.

A node is a joint pose of all vehicles at one time step ``k`` (time ``k dt``),
its parent, the EKF covariance there, which vehicles have arrived (and their
position variance at arrival), and the cost's statistic along the branch, if
the cost carries one.  Edges come from :func:`planner.tree.steer.steer`; a node
where every vehicle has arrived is a goal node.

Nearest-node search is time-aware: among the tree's nodes closest to a target
it picks, by Dubins length, one that can reach the target and then the goals by
the deadline (``k dt + max_i (‖g_i − p_i‖ − tol) / v ≤ horizon``).

All of it is numpy over arrays of nodes; OMPL sees only the final path and, on
request, the tree as ``ob.PlannerData`` (:meth:`Tree.planner_data`).  Node
poses are tree poses (:mod:`planner.space.state_space`): ``[x, y, θ]``, or
``[x, y, θ, z]`` for every vehicle of a team with an airplane; nearest-node
search then stays horizontal (the climb is part of the steering's step count).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from ompl import base as ob

from estimation import layout
from planner.costs.base import Incremental
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory
from planner.space import dubins
from planner.space.state_space import (
    array_to_state,
    joint_row,
    pose_positions,
    pose_width,
    steering_radius,
    tree_poses,
)
from planner.space.validity import SampleChecker
from planner.tree import steer as steering
from planner.tree.goals import TreeGoal
from planner.tree.params import TreeParams

#: The largest climb per step sits this fraction below ``speed dt sin γ_max``: the
#: trajectory's speed is the horizontal chord, a little shorter than the arc on a
#: turn (by ``(speed dt / r)² / 24``, 6e-6 for ``air_pair``), so without a margin
#: the climb rate could exceed ``v sin γ_max`` on a climbing turn.
CLIMB_MARGIN = 1e-3


def climb_slope(sc: Scenario) -> float:
    """Largest climb per horizontal metre of the team's airplanes (``sin γ_max``) [m/m].

    Read from each airplane's model's control limits (:meth:`Scenario.control_limits`,
    the one source every plan is checked against): its climb-rate limit at a
    horizontal speed of 1 m/s.  0 for a team without an airplane (no climb to bound).
    """
    flying = [i for i in range(sc.n_vehicles) if sc.team.has_altitude(i)]
    return min((float(sc.control_limits(i, np.ones(()))[2]) for i in flying), default=0.0)


class Tree:
    """Time-stamped joint tree with cached covariances (arrays grow by doubling).

    Parameters
    ----------
    scenario : Scenario
        Clock, speed, horizon and the number of vehicles.
    cost : Incremental
        Covariance rollouts and scores (the incremental form of a cost).
    params : TreeParams
        Edge lengths and the nearest-node pool.

    Attributes
    ----------
    goal : TreeGoal
        The problem's goal (set by :meth:`reset`).
    invalid : SampleChecker
        The problem's validity checker, batched (set by :meth:`reset`).
    """

    def __init__(self, scenario: Scenario, cost: Incremental, params: TreeParams) -> None:
        sc = scenario
        self.scenario = sc
        self.cost = cost
        self.params = params
        self.n_vehicles = len(sc.vehicles)
        self.team = sc.team
        self.width = pose_width(self.team)
        #: The team has an airplane: tree poses carry z (see :mod:`planner.tree.steer`).
        self.spatial = self.width == 4
        self.flying = np.array([self.team.has_altitude(i) for i in range(self.n_vehicles)])
        self.radius = steering_radius(sc)
        self.step_len = sc.speed * sc.dt
        #: Largest climb per step [m]: ``speed dt sin γ_max (1 − CLIMB_MARGIN)``.
        self.climb_step = self.step_len * climb_slope(sc) * (1.0 - CLIMB_MARGIN)
        #: Each vehicle's position variance ``(..., n, n)`` → ``(..., N)`` [m²].
        self.position_var = self.team.position_var if self.spatial else layout.position_var
        self.min_steps = max(1, int(round(params.min_edge_time / sc.dt)))
        self.max_steps = max(self.min_steps, int(round(params.edge_time / sc.dt)))
        self.horizon_steps = sc.horizon_steps
        self.n = 0

    # ------------------------------------------------------------------ storage
    def reset(
        self, start: np.ndarray, P0: np.ndarray, goal: TreeGoal, invalid: SampleChecker
    ) -> None:
        """Empty the tree and add the root at joint state ``start`` (the team's row) with ``P0``.

        The cost's continuation is aimed at ``goal``; edges are checked by ``invalid``.
        """
        V, cap = self.n_vehicles, 1024
        self.goal = goal
        self.invalid = invalid
        self.cost = self.cost.with_goals(goal.goals, goal.tolerance)
        self.pose = np.zeros((cap, V, self.width))
        self.k = np.zeros(cap, dtype=int)
        self.parent = np.full(cap, -1, dtype=int)
        self.cov = np.zeros((cap,) + np.shape(P0))
        self.arrived = np.zeros((cap, V), dtype=bool)
        self.arrival_var = np.full((cap, V), np.nan)
        self.arrival_k = np.full((cap, V), -1, dtype=int)
        self.samples: list[np.ndarray] = []
        self.goal_nodes: list[int] = []
        self.pose[0] = tree_poses(start, self.team)
        self.cov[0] = P0
        self.arrived[0] = goal.reached(self.pose[:1], np.ones((1, V), dtype=bool))[0]
        self.arrival_var[0] = np.where(self.arrived[0], self.position_var(P0), np.nan)
        self.arrival_k[0] = np.where(self.arrived[0], 0, -1)
        if self.arrived[0].all():  # every vehicle starts in its disk: the root is the plan
            self.goal_nodes.append(0)
        self.samples.append(pose_positions(self.pose[0])[None].copy())
        root = self.cost.root_state(pose_positions(self.pose[0]))
        self.cost_state = None if root is None else np.zeros((cap,) + root.shape)
        if root is not None:
            self.cost_state[0] = root
        self.n = 1

    _ARRAYS = ("pose", "k", "parent", "cov", "arrived", "arrival_var", "arrival_k", "cost_state")

    def _grow(self) -> None:
        for name in self._ARRAYS:
            a = getattr(self, name)
            if a is not None:
                setattr(self, name, np.concatenate([a, np.empty_like(a)]))

    def add(self, edges: steering.Edges, i: int) -> int:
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
        if edges.cost_state is not None:
            self.cost_state[j] = edges.cost_state[i]
        local = edges.arrival_local[i]
        self.arrival_k[j] = np.where(local >= 0, self.k[p] + local, self.arrival_k[p])
        self.samples.append(edges.positions[i, : m + 1].copy())
        self.n += 1
        if self.arrived[j].all():
            self.goal_nodes.append(j)
        return j

    # ------------------------------------------------------------------ search
    def remaining_steps(self, positions: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """Straight-line lower bound on the steps still needed to the goals, ``(..., N, 2)``."""
        return self.goal.distance_left(positions, arrived) / self.step_len

    def nearest(self, targets: np.ndarray) -> np.ndarray:
        """Time-aware nearest node to each joint target ``(c, N, 3 or 4)``; −1 where none fits.

        Of the ``nearest_pool`` nodes closest in the plane (the worse vehicle's
        distance), the one with the least Dubins length (again the worse
        vehicle's: all move together) among those that can reach the target and
        then the goals by the deadline.  Goal nodes are never extended.
        """
        n = self.n
        pos = self.pose[:n, :, :2]
        arrived = self.arrived[:n]
        planar = np.linalg.norm(pos[None] - targets[:, None, :, :2], axis=-1)  # (c, n, N)
        planar = np.where(arrived[None], 0.0, planar).max(axis=-1)
        planar[:, arrived.all(axis=-1)] = np.inf
        pool = min(self.params.nearest_pool, n)
        idx = np.argpartition(planar, pool - 1, axis=1)[:, :pool]  # (c, pool)
        _, seg = dubins.shortest_paths(
            self.pose[idx][..., :3], targets[:, None, :, :3], self.radius
        )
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

    def steer(self, parents: np.ndarray, targets: np.ndarray) -> steering.Edges | None:
        """Valid edges from ``parents`` toward ``targets`` (:func:`planner.tree.steer.steer`)."""
        return steering.steer(self, parents, targets)

    def scores(self, edges: steering.Edges, rng: np.random.Generator | None = None) -> np.ndarray:
        """The cost of each candidate edge (lower is better), shape (c,)."""
        return self.cost.candidate_scores(edges, rng)

    # ------------------------------------------------------------------ results
    def branch(self, node: int) -> list[int]:
        """Node indices from the root to ``node``."""
        out = []
        while node >= 0:
            out.append(node)
            node = int(self.parent[node])
        return out[::-1]

    def branch_positions(self, node: int) -> np.ndarray:
        """Positions at every step from the root to ``node``, shape (k+1, N, 2) (3 in 3-D)."""
        nodes = self.branch(node)
        parts = [self.samples[nodes[0]]] + [self.samples[i][1:] for i in nodes[1:]]
        return np.concatenate(parts, axis=0)

    def trajectory(self, node: int, planner: str) -> Trajectory:
        """The :class:`Trajectory` of the branch to goal node ``node``.

        A vehicle that starts inside its goal disk arrives at step 0 and holds
        still at its start pose (docs/model.md: its final error is taken at its
        arrival).  When every vehicle does, the plan is the start held for one step.
        """
        pos = self.branch_positions(node)
        arrival = tuple(int(a) for a in self.arrival_k[node])
        headings = tuple(float(h) for h in tree_poses(self.scenario.start_state, self.team)[:, 2])
        team = self.team if self.spatial else None
        cols = [3 if f else 2 for f in self.flying]  # a ground vehicle's path is planar
        if len(pos) < 2:  # the root itself: every vehicle started in its disk
            paths = tuple(np.concatenate([pos, pos])[:, i, : cols[i]] for i in range(len(arrival)))
            traj = Trajectory.from_positions(self.scenario.dt, paths, planner, headings, team)
            return replace(traj, arrival_step=arrival)
        paths = tuple(pos[: a + 1, i, : cols[i]] for i, a in enumerate(arrival))
        return Trajectory.from_positions(self.scenario.dt, paths, planner, headings, team)

    def goal_scores(self) -> np.ndarray:
        """Cost of every goal node (in :attr:`goal_nodes` order), as :meth:`scores` rates it."""
        if not self.goal_nodes:
            return np.zeros(0)
        state = None if self.cost_state is None else self.cost_state[self.goal_nodes]
        return self.cost.goal_scores(self.arrival_var[self.goal_nodes], state)

    def edge_segments(self) -> np.ndarray:
        """Edges for the tree figure: ``(E, N vehicles, 2 endpoints, 2)`` [m]."""
        child = np.arange(1, self.n)
        a = self.pose[self.parent[child], :, :2]
        b = self.pose[child, :, :2]
        return np.stack([a, b], axis=2)

    def planner_data(self, si: ob.SpaceInformation) -> ob.PlannerData:
        """The tree as ``ob.PlannerData``: one vertex per node, one edge per parent link.

        The root is the start vertex and goal nodes are goal vertices; vertex ``i``
        is node ``i``.  The states are copied into the result
        (``decoupleFromPlanner``), so it outlives the tree.
        """
        data = ob.PlannerData(si)
        goals = set(self.goal_nodes)
        states = []  # alive until decoupled: PlannerData keeps pointers until then
        for i in range(self.n):
            state = array_to_state(joint_row(self.pose[i], self.team), si.allocState(), self.team)
            states.append(state)
            vertex = ob.PlannerDataVertex(state, 0)
            if i == 0:
                data.addStartVertex(vertex)
            elif i in goals:
                data.addGoalVertex(vertex)
            else:
                data.addVertex(vertex)
        for child in range(1, self.n):
            data.addEdge(int(self.parent[child]), child)
        data.decoupleFromPlanner()
        return data
