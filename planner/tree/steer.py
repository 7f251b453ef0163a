"""Joint steering: the candidate edges from tree nodes toward targets, in five steps.

The range needs all vehicles at the same instant, so an edge moves **every**
vehicle for the same number of steps at the scenario speed:

1. :func:`_sample_curves` — each vehicle follows the first ``speed × steps × dt``
   metres of its shortest Dubins curve toward its target (straight on past the
   target), sampled every ``dt``; in 3-D an airplane also climbs or descends
   toward its target's height at its largest climb per step,
   ``z_j = z_0 + sign(Δz) min(|Δz|, j h)`` with ``h = speed dt sin γ_max (1 − CLIMB_MARGIN)``,
   then holds that height (the horizontal curve is the planar one: the airplane
   flies it at the horizontal speed; a ground vehicle keeps its altitude);
2. :func:`_arrive_and_hold` — a vehicle arrives at the first sample the goal says
   it has reached, and holds still from then on;
3. :func:`_cut_before_first_invalid` — every sample is checked with the
   problem's validity checker and an edge is cut before its first invalid
   sample (arrivals after the cut do not count);
4. :func:`_meets_deadline` — an edge is kept only if it ends within the horizon
   and the straight-line time to the goals still fits before it
   (``k dt + max_i (‖g_i − p_i‖ − tol) / v ≤ horizon``);
5. :func:`_rollout` — the EKF covariance (and the cost's statistic) along the
   edges that are kept.

All of it is numpy over candidates ``c`` and samples ``M + 1``.  Poses are tree
poses (:mod:`planner.space.state_space`): ``[x, y, θ]``, or ``[x, y, θ, z]`` for
a team with an airplane.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planner.costs.base import Candidates
from planner.space import dubins
from planner.space.state_space import pose_positions

if TYPE_CHECKING:
    from planner.tree.tree import Tree


@dataclass
class Edges(Candidates):
    """Candidate edges from :func:`steer`: what a cost sees, plus where they attach.

    Attributes
    ----------
    parent : ndarray of int, shape (c,)
        Node each edge starts from.
    pose : ndarray, shape (c, N, 3 or 4)
        Tree pose of each vehicle at the edge's end.
    """

    parent: np.ndarray
    pose: np.ndarray


@dataclass
class _Curves:
    """Samples of candidate edges while :func:`steer` works on them (``c`` candidates)."""

    parents: np.ndarray  # (c,) parent nodes
    pose0: np.ndarray  # (c, N, 3|4) parent poses
    arr0: np.ndarray  # (c, N) arrived at the parent
    m: np.ndarray  # (c,) steps wanted
    j: np.ndarray  # (M+1,) sample index
    poses: np.ndarray  # (c, N, M+1, 3|4) Dubins samples (held only where arrived at the parent)
    samples: np.ndarray | None = None  # (c, M+1, N, 3|4) with every arrival held
    first: np.ndarray | None = None  # (c, N) sample of arrival on the edge (M+1: none)
    has: np.ndarray | None = None  # (c, N) arrives on the edge

    @property
    def M(self) -> int:  # noqa: N802 - the samples' index bound
        """Most steps of any candidate."""
        return len(self.j) - 1


def steer(tree: Tree, parents: np.ndarray, targets: np.ndarray) -> Edges | None:
    """Edges from ``parents`` toward joint ``targets`` ``(c, N, 3 or 4)``; only the valid ones.

    ``parents`` −1 are skipped.  Returns ``None`` when no edge is kept.
    """
    keep = parents >= 0
    parents, targets = parents[keep], targets[keep]
    if len(parents) == 0:
        return None
    curves = _sample_curves(tree, parents, targets)
    _arrive_and_hold(tree, curves)
    end, done, ok = _cut_before_first_invalid(tree, curves)
    ok &= _meets_deadline(tree, curves, end, done)
    if not ok.any():
        return None
    return _rollout(tree, curves, np.flatnonzero(ok), end, done)


def _sample_curves(tree: Tree, parents: np.ndarray, targets: np.ndarray) -> _Curves:
    """Step 1: Dubins samples every ``speed dt`` metres for as many steps as the worse needs."""
    c = len(parents)
    pose0 = tree.pose[parents]
    arr0 = tree.arrived[parents]
    word, seg = dubins.shortest_paths(pose0[..., :3], targets[..., :3], tree.radius)
    length = seg.sum(axis=-1)
    if tree.spatial:  # the climb needs |Δz| / h steps: as long as that many steps' flight
        dz = np.where(tree.flying, targets[..., 3] - pose0[..., 3], 0.0)
        length = np.maximum(length, np.abs(dz) / tree.climb_step * tree.step_len)
    length = np.where(arr0, 0.0, length).max(axis=-1)
    # steps m = ⌈length / (v dt)⌉ within [min_steps, max_steps] and the horizon
    m = np.clip(np.ceil(length / tree.step_len - 1e-9), tree.min_steps, tree.max_steps)
    m = np.minimum(m.astype(int), tree.horizon_steps - tree.k[parents])
    M = int(max(m.max(), 1))
    j = np.arange(M + 1)
    s = np.broadcast_to(j * tree.step_len, (c, tree.n_vehicles, M + 1))
    poses = dubins.sample(pose0[..., :3], word, seg, tree.radius, s)  # (c, N, M+1, 3)
    if tree.spatial:
        rise = np.minimum(np.abs(dz)[..., None], j * tree.climb_step)  # (c, N, M+1)
        z = pose0[..., 3, None] + np.sign(dz)[..., None] * rise
        poses = np.concatenate([poses, z[..., None]], axis=-1)  # (c, N, M+1, 4)
    poses = np.where(arr0[:, :, None, None], pose0[:, :, None, :], poses)
    return _Curves(parents, pose0, arr0, m, j, poses)


def _arrive_and_hold(tree: Tree, curves: _Curves) -> None:
    """Step 2: first sample the goal says each vehicle reached; it holds from there."""
    M, m = curves.M, curves.m
    samples = np.swapaxes(curves.poses, 1, 2).copy()  # (c, M+1, N, 3)
    J = curves.j[None, :, None]
    ask = (J >= 1) & (J <= m[:, None, None]) & ~curves.arr0[:, None, :]
    inside = tree.goal.reached(samples, ask)
    has = inside.any(axis=1)
    first = np.where(has, np.argmax(inside, axis=1), M + 1)  # (c, N)
    held = np.take_along_axis(samples, np.minimum(first, M)[:, None, :, None], axis=1)
    curves.samples = np.where((J > first[:, None, :])[..., None], held, samples)
    curves.first, curves.has = first, has


def _cut_before_first_invalid(
    tree: Tree, curves: _Curves
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 3: end each edge before its first invalid sample, or at a joint arrival.

    Returns the end step ``(c,)``, which vehicles are done there ``(c, N)`` and
    whether the edge is long enough to keep ``(c,)``.
    """
    M, m, j, arr0 = curves.M, curves.m, curves.j, curves.arr0
    bad = tree.invalid(curves.samples, (j[None] >= 1) & (j[None] <= m[:, None]))
    cut = np.where(bad.any(axis=1), np.argmax(bad, axis=1) - 1, m)
    curves.has &= curves.first <= cut[:, None]
    curves.first = np.where(curves.has, curves.first, M + 1)
    done = arr0 | curves.has
    goal = done.all(axis=-1)
    end = np.where(goal, np.where(arr0, 0, curves.first).max(axis=-1), cut)
    ok = (end >= 1) & (goal | (end >= np.minimum(m, tree.min_steps)))
    return end, done, ok


def _meets_deadline(tree: Tree, curves: _Curves, end: np.ndarray, done: np.ndarray) -> np.ndarray:
    """Step 4: the straight-line time to the goals still fits before the horizon, (c,)."""
    end_pos = pose_positions(curves.samples[np.arange(len(end)), end])
    k_end = tree.k[curves.parents] + end
    return k_end + tree.remaining_steps(end_pos, done) <= tree.horizon_steps + 1e-9


def _rollout(
    tree: Tree, curves: _Curves, sel: np.ndarray, end: np.ndarray, done: np.ndarray
) -> Edges:
    """Step 5: the kept edges ``sel`` with their covariance history and end states."""
    M, j = curves.M, curves.j
    parents, pose0, arr0 = curves.parents[sel], curves.pose0[sel], curves.arr0[sel]
    first, has, poses = curves.first[sel], curves.has[sel], curves.poses[sel]
    end, done = end[sel], done[sel]
    pos = pose_positions(curves.samples[sel])
    rows = np.arange(len(sel))
    # Past its end an edge repeats its last sample (no motion, no noise).
    pos = np.where((j[None, :] > end[:, None])[..., None, None], pos[rows, end][:, None], pos)
    step_j = j[None, :-1, None]
    moving = (~arr0[:, None, :]) & (step_j < first[:, None, :]) & (step_j < end[:, None, None])
    parent_cov = tree.cov[parents]
    hist = tree.cost.edge_rollout(parent_cov, pos, moving)
    at = np.minimum(np.where(has, first, end[:, None]), M)  # (c, N): sample of the end pose
    var_at = np.take_along_axis(tree.position_var(hist), at[:, None, :], axis=1)[:, 0]
    arrival_var = np.where(arr0, tree.arrival_var[parents], np.where(has, var_at, np.nan))
    end_pose = np.take_along_axis(poses, at[:, :, None, None], axis=2)[:, :, 0]
    end_pose = np.where(arr0[..., None], pose0, end_pose)
    parent_state = None if tree.cost_state is None else tree.cost_state[parents]
    return Edges(
        positions=pos,
        moving=moving,
        steps=end,
        cov=hist[rows, end],
        arrived=done,
        arrival_var=arrival_var,
        arrival_local=np.where(has, first, -1),
        parent_cov=parent_cov,
        parent_arrived=arr0,
        cost_state=tree.cost.edge_state(parent_state, pos, end),
        parent=parents,
        pose=end_pose,
    )
