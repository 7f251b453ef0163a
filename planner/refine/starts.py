"""Spread-converge-pass starts: the shape of the best plans known, as a grid of starts.

The best plans of the thesis preset and its obstacle and limited-range variants
share one shape (found by exact-derivative optimisation of the covariance
rollout from many starts): the vehicles turn away from each other at once, spread far apart, fly
nearly straight converging legs, pass each other once, close, late in the leg,
and reach their disks at the deadline.  A local refiner started from straight
lines does not find it (the straight start is a saddle of the predicted error).
This module builds such plans for any team, over a small grid of the shape's
parameters (:class:`PassShape`), rates them all in one batch with the
refiner's own cost and constraints, and returns the best valid ones as starts for
:func:`planner.refine.refine_many` (:func:`pass_starts`).

**Geometry.**  With ``ê`` the unit direction of the team's mean start→goal
vector, ``n̂`` its left normal and ``c`` the mean start, each vehicle's *lane*
is its start's lateral offset ``l_i = (s_i − c)·n̂`` and ``σ_i`` the sign of
``l_i − mean l`` (0 for a middle vehicle).  The leg's along-track span is
``[A₀, A₁]`` (mean start and goal along ``ê``), ``D = A₁ − A₀``.  Vehicle i
steers through two waypoints and then its goal:

* apex at along-track ``A₀ + apex·D``, lateral ``l_i + σ_i spread (1 + skew ρ_i)``;
* pass at along-track ``A₀ + pass_at·D``, lateral ``mean l + gap ρ_i`` (``−gap ρ_i``
  with ``swap``: the neighbours' order across the pass is reversed, their tracks
  cross),

where ``ρ_i = r_i − (N − 1)/2`` is vehicle i's centred rank by lane.

**Motion.**  Each vehicle flies at the scenario speed, steering by pursuit of its
current waypoint, ``ω = clip((ψ − θ)/τ, ±ω_max)`` with ``ψ`` the bearing of the
waypoint and ``τ`` = :data:`PURSUIT_TIME`, switching to the next waypoint once
its along-track coordinate passes the current one's; the turn rates are then
flown by the refiner's kinematics (:func:`planner.refine.controls.fly`: the
unicycle's Euler step, arrival at the first sample in the goal disk, then hold),
so the start is exactly what the refiner would see.  Shapes that arrive late,
leave the workspace, hit an obstacle or come closer than the minimum separation
are dropped (every sample checked, then :func:`~planner.refine.plan_problems`).

**Per vehicle.**  The shape moves the whole team at once (one spread, one
apex, one pass).  The best plans of a team are less regular: on
``team_chain.toml`` the neighbours of each measured link pass each other at
their own times.  After the shape's search, :func:`_vehicle_search` moves each
vehicle's apex and pass on their own (``4N`` coordinates: along-track
fraction and lateral offset of each); on ``team_chain.toml`` this takes the best
start from 6.40 m to 5.86 m in 40 rounds, which the refiner, started from the
shape, cannot do (it stops at 6.34 m, a local optimum).

**Obstacles.**  A leg (start → apex → pass → goal) that crosses an obstacle goes
round it: the first obstacle it crosses, grown by ``DETOUR_MARGIN / 2``, is
passed at the corner of its outline grown by :data:`DETOUR_MARGIN` that makes the
shortest detour (``a → corner`` clear of it), and each new leg is checked in turn
(:data:`DETOUR_DEPTH` levels).  The corner is one more waypoint, switched past by
its along-track coordinate like the others.  On ``obstacles.toml`` 60 of the 80
grid shapes are then valid plans (1 without), the grid's best 10.18 m (11.59 m),
the pattern search's 9.36 m (10.77 m).  Without obstacles nothing changes.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np
import shapely

from estimation import layout
from planner.problem.derived import derive
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory
from planner.refine.controls import Motion, fly
from planner.refine.objective import Objective
from planner.refine.shaping import Shaper, Shaping

#: Name recorded in the starts' trajectories (``plan_info.refine.start_planner``).
NAME = "spread-pass"
#: Time constant ``τ`` of the pursuit steering [s].
PURSUIT_TIME = 1.0
#: Rounds of the pattern search after the grid (each rolls out up to 80 shapes).
PATTERN_ROUNDS = 8
#: First steps of the pattern search: (spread as a fraction of the leg, apex, pass_at, skew).
PATTERN_STEP = (0.0125, 0.1, 0.05, 0.2)
#: Along-track bounds of a plan's waypoints [fractions of the leg]: the apex at
#: ``APEX_MIN`` or later, the pass ``PASS_AFTER_APEX`` after it at least and at
#: ``PASS_MAX`` at the latest (:func:`_along_ok`).
APEX_MIN, PASS_AFTER_APEX, PASS_MAX = 0.05, 0.1, 0.97
#: First steps of the per-vehicle search: (apex along, apex lateral, pass along, pass
#: lateral), the along-track ones as fractions of the leg, the lateral ones too [× leg].
VEHICLE_STEP = (0.05, 0.025, 0.05, 0.025)
#: Lateral step [m] below which the per-vehicle search stops (finer moves are the
#: refiner's work).
VEHICLE_TOLERANCE = 1.0
#: Distance [m] from an obstacle of the corners a leg is routed by when it crosses one
#: (:func:`_detours`); a leg is clear when it keeps half of it.
DETOUR_MARGIN = 60.0
#: Detours inserted per leg, at most (nested: each new leg is checked too).
DETOUR_DEPTH = 3
#: Shortest time limit [s] a caller spends on the grid: it takes 0.2-0.4 s (2-3 vehicles,
#: a loaded 2-core machine) and cannot stop part-way, which a shorter budget cannot spare.
MIN_BUDGET = 1.0


@dataclass(frozen=True)
class PassShape:
    """One spread-converge-pass plan of a team.

    Attributes
    ----------
    spread : float
        How far each outer vehicle leaves its lane at the apex [m].
    apex : float
        Along-track position of the apex, as a fraction of the leg.
    pass_at : float
        Along-track position of the pass, as a fraction of the leg.
    gap : float
        Lateral distance between neighbours at the pass [m].
    swap : bool
        The neighbours' lateral order reversed at the pass (their tracks cross).
    skew : float
        Relative extra spread of the higher-ranked half of the team (unequal legs,
        so that the vehicles reach the pass at different times).
    """

    spread: float
    apex: float
    pass_at: float
    gap: float
    swap: bool
    skew: float = 0.0


def shape_grid(scenario: Scenario) -> tuple[PassShape, ...]:
    """The shapes tried: spreads up to about a quarter of the leg, apex, pass, side, skew.

    The pass gap is ``max(2.5 × min_separation, 50 m)``; the spreads are 0 to
    0.15 of the leg length in five steps (the best thesis plans spread their
    vehicles about 400 m each from their lanes on a 4000 m leg, 0.1).
    """
    starts = np.array([v.start[:2] for v in scenario.vehicles], dtype=float)
    leg = float(np.linalg.norm(np.mean(np.asarray(scenario.goals) - starts, axis=0)))
    gap = max(2.5 * float(scenario.min_separation), 50.0)
    spreads = leg * np.linspace(0.0, 0.15, 5)
    return tuple(
        PassShape(float(s), a, p, gap, w, k)
        for s, a, p, w, k in itertools.product(
            spreads, (0.3, 0.5), (0.8, 0.9), (False, True), (0.0, 0.4)
        )
    )


def pass_motion(scenario: Scenario, shapes: tuple[PassShape, ...]) -> Motion:
    """The plans of ``shapes`` (module docstring) as one batch on the scenario's clock."""
    return waypoint_motion(scenario, shape_waypoints(scenario, shapes))


def shape_waypoints(scenario: Scenario, shapes: tuple[PassShape, ...]) -> np.ndarray:
    """Each vehicle's apex and pass of ``shapes``, (b, N, 4): along₁, lateral₁, along₂, lateral₂.

    The along-track positions as fractions of the leg, the lateral ones [m] from
    the team's axis (module docstring, *Geometry*): the coordinates
    :func:`waypoint_motion` flies and the per-vehicle search moves.
    """
    axes = _axes(scenario)
    lane, n = axes.lane, scenario.n_vehicles
    sign = np.sign(np.round(lane - lane.mean(), 6))
    rank = np.argsort(np.argsort(lane, kind="stable"), kind="stable") - (n - 1) / 2
    high = (rank > 0).astype(float)
    spread = np.array([s.spread for s in shapes])[:, None]
    skew = np.array([s.skew for s in shapes])[:, None]
    side = np.array([-1.0 if s.swap else 1.0 for s in shapes])[:, None]
    gap = np.array([s.gap for s in shapes])[:, None]
    ones = np.ones(n)
    return np.stack(
        [
            np.array([s.apex for s in shapes])[:, None] * ones,
            lane + sign * spread * (1 + skew * high),
            np.array([s.pass_at for s in shapes])[:, None] * ones,
            lane.mean() + side * gap * rank,
        ],
        axis=-1,
    )


@dataclass(frozen=True)
class _Axes:
    """The team's frame: mean start ``centre``, unit axis ``e``, left normal, lanes [m], leg."""

    centre: np.ndarray
    e: np.ndarray
    normal: np.ndarray
    lane: np.ndarray
    leg: float


def _axes(scenario: Scenario) -> _Axes:
    """The frame of the module docstring's *Geometry* for ``scenario``."""
    starts = np.array([v.start[:2] for v in scenario.vehicles], dtype=float)
    goals = np.asarray(scenario.goals, dtype=float)
    centre = starts.mean(axis=0)
    axis = (goals - starts).mean(axis=0)
    e = axis / np.linalg.norm(axis)
    normal = np.array([-e[1], e[0]])
    leg = float((goals.mean(axis=0) - centre) @ e)
    return _Axes(centre, e, normal, (starts - centre) @ normal, leg)


def waypoint_motion(scenario: Scenario, q: np.ndarray) -> Motion:
    """The plans through each vehicle's apex and pass ``q`` (b, N, 4) (:func:`shape_waypoints`)."""
    starts = np.array([v.start for v in scenario.vehicles], dtype=float)  # (N, 3)
    goals = np.asarray(scenario.goals, dtype=float)  # (N, 2)
    n, K, dt = scenario.n_vehicles, scenario.horizon_steps, float(scenario.dt)
    axes = _axes(scenario)
    centre, e = axes.centre, axes.e

    def point(along: np.ndarray, lateral: np.ndarray) -> np.ndarray:
        return centre + along[..., None] * e + lateral[..., None] * axes.normal

    apex_a, pass_a = q[..., 0] * axes.leg, q[..., 2] * axes.leg
    apex, meet = point(apex_a, q[..., 1]), point(pass_a, q[..., 3])  # (b, N, 2)
    targets = np.stack([apex, meet, np.broadcast_to(goals, apex.shape)], axis=2)  # (b,N,3,2)
    target_along = np.stack([apex_a, pass_a, np.full_like(apex_a, np.inf)], axis=2)
    if scenario.obstacles:  # legs through an obstacle go round it (module docstring)
        targets, target_along = _detours(scenario, starts[:, :2], targets, centre, e)

    w = pursuit(starts, targets, target_along, centre, e, scenario)
    b, v, tol = q.shape[0], float(scenario.speed), float(scenario.goal_tolerance)
    controls = layout.join_control(np.stack([np.full((b, K, n), v), w], axis=-1))
    return fly(controls, layout.join_state(starts), scenario.team, goals, tol, dt)


def pursuit(
    starts: np.ndarray,
    targets: np.ndarray,
    target_along: np.ndarray,
    centre: np.ndarray,
    e: np.ndarray,
    scenario: Scenario,
) -> np.ndarray:
    """Turn rates (b, K, N) [rad/s] of pursuit steering through each vehicle's waypoints.

    ``starts`` (N, 3) poses, ``targets`` (b, N, W, 2) waypoints [m] and
    ``target_along`` (b, N, W) their along-track coordinates (``inf``: never
    switched past) on the axis ``e`` through ``centre``.  At each step k of the
    scenario's clock (module docstring)::

        ω_k = clip(wrap(ψ_k − θ_k) / τ, ±ω_max),   ψ_k the bearing of the waypoint,
        p_{k+1} = p_k + v Δt (cos θ_k, sin θ_k),   θ_{k+1} = θ_k + ω_k Δt,

    the unicycle's Euler step, only to steer by (the plan is flown by
    :func:`~planner.refine.controls.fly`).  Positions are complex numbers
    ``x + i y``: ``wrap(ψ − θ) = arg((w − p) e^{−iθ})`` for the waypoint ``w``; a
    vehicle switches to its next waypoint once its along-track coordinate
    ``Re((p − c) ē)`` reaches the current one's (at most one switch per step).
    """
    b, n, last = targets.shape[0], targets.shape[1], targets.shape[2] - 1
    K, dt = scenario.horizon_steps, float(scenario.dt)
    v, limit = float(scenario.speed), float(scenario.max_turn_rate)
    points = targets[..., 0] + 1j * targets[..., 1]  # (b, N, W)
    z = np.broadcast_to(starts[:, 0] + 1j * starts[:, 1], (b, n)).copy()
    th = np.broadcast_to(starts[:, 2], (b, n)).astype(float)
    origin, axis = complex(*centre), complex(e[0], -e[1])  # c and ē
    leg = np.zeros((b, n), dtype=np.int64)
    goal, goal_along = points[:, :, 0].copy(), target_along[:, :, 0].copy()
    w = np.empty((K, b, n))
    for k in range(K):
        passed = ((z - origin) * axis).real >= goal_along
        if passed.any():  # a few switches per vehicle and plan
            leg = np.minimum(leg + passed, last)
            goal = np.take_along_axis(points, leg[..., None], axis=2)[..., 0]
            goal_along = np.take_along_axis(target_along, leg[..., None], axis=2)[..., 0]
        heading = np.exp(1j * th)
        r = (goal - z) * heading.conj()
        wk = w[k]
        np.arctan2(r.imag, r.real, out=wk)
        wk /= PURSUIT_TIME
        np.maximum(wk, -limit, out=wk)
        np.minimum(wk, limit, out=wk)
        z += (v * dt) * heading
        th += wk * dt
    return w.transpose(1, 0, 2)


def _detours(
    scenario: Scenario, starts: np.ndarray, targets: np.ndarray, centre: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each vehicle's waypoints with corners of the obstacles inserted where a leg crosses one.

    ``targets`` (b, N, 3, 2) are the apex, pass and goal; returns the waypoints
    (b, N, W, 2), padded with the goal, and their along-track coordinates
    (b, N, W), ``inf`` for the goal.
    """
    polygons = [shapely.Polygon(p) for p in scenario.obstacles]
    keep = [p.buffer(DETOUR_MARGIN / 2, join_style="mitre") for p in polygons]
    corners = [
        np.asarray(p.buffer(DETOUR_MARGIN, join_style="mitre").exterior.coords[:-1])
        for p in polygons
    ]
    routes = [
        [_route(starts[i], list(targets[j, i]), keep, corners) for i in range(targets.shape[1])]
        for j in range(targets.shape[0])
    ]
    width = max(len(r) for row in routes for r in row)
    out = np.empty(targets.shape[:2] + (width, 2))
    along = np.full(targets.shape[:2] + (width,), np.inf)
    for j, row in enumerate(routes):
        for i, r in enumerate(row):
            out[j, i] = r + [r[-1]] * (width - len(r))
            along[j, i, : len(r) - 1] = (np.asarray(r[:-1]) - centre) @ e
    return out, along


def _route(start: np.ndarray, points: list, keep: list, corners: list) -> list:
    """``points`` after ``start``, with a detour inserted in each leg that crosses an obstacle."""
    out: list = []
    a = start
    for b in points:
        out += _around(a, b, keep, corners, DETOUR_DEPTH)
        a = b
    return out


def _around(a: np.ndarray, b: np.ndarray, keep: list, corners: list, depth: int) -> list:
    """Waypoints from ``a`` (excluded) to ``b`` (included) whose legs miss every obstacle.

    The first obstacle the leg crosses (``keep``: grown by half the margin) is
    passed at the corner of its grown outline (``corners``) that makes the
    shortest detour with ``a`` → corner clear of it; each new leg is checked in
    turn, ``depth`` levels at most.
    """
    leg = shapely.LineString([a, b])
    hit = [m for m, p in enumerate(keep) if leg.intersects(p)]
    if not hit or depth == 0:
        return [np.asarray(b, dtype=float)]
    m = min(hit, key=lambda m: leg.project(keep[m].centroid))  # the first along the leg
    best, via = np.inf, None
    for c in corners[m]:
        if np.hypot(*(c - a)) < 1.0 or shapely.LineString([a, c]).intersects(keep[m]):
            continue  # at the corner already, or not a corner this side of the obstacle
        length = float(np.hypot(*(c - a)) + np.hypot(*(b - c)))
        if length < best:
            best, via = length, c
    if via is None:
        return [np.asarray(b, dtype=float)]
    return _around(a, via, keep, corners, depth - 1) + _around(via, b, keep, corners, depth - 1)


def pass_starts(
    scenario: Scenario,
    count: int = 1,
    deadline: float = np.inf,
    rounds: int = PATTERN_ROUNDS,
    objective: Objective | None = None,
) -> list[Trajectory]:
    """The ``count`` best valid spread-converge-pass plans of ``scenario``, best first.

    :func:`pass_plans` without the broken ones.
    """
    return pass_plans(scenario, count, deadline, rounds, objective)[0]


def pass_plans(
    scenario: Scenario,
    count: int = 1,
    deadline: float = np.inf,
    rounds: int = PATTERN_ROUNDS,
    objective: Objective | None = None,
    broken: int = 0,
    shaping: Shaping | None = None,
    vehicle_rounds: int = 0,
) -> tuple[list[Trajectory], list[Trajectory]]:
    """The ``count`` best valid spread-converge-pass plans, and ``broken`` best broken ones.

    Rates every shape of :func:`shape_grid` in one batch by ``objective``'s exact
    cost (default: the predicted final error,
    :class:`~planner.refine.objective.Objective`), then moves the best by a
    batched pattern search (:func:`_pattern_round`) for up to ``rounds`` rounds,
    then, with ``vehicle_rounds``, moves each vehicle's own apex and pass
    (:func:`_vehicle_search`; the first plan returned, if it improved on the
    shapes); no grid and no round starts after ``deadline`` (a
    ``time.perf_counter()`` time).  May return fewer (none when every shape breaks
    the scenario or the team is not all unicycles).

    The broken plans are grid shapes that break the scenario only by touching
    obstacles (every other rule holds; :func:`~planner.refine.optimize.only_obstacles`),
    best first by their exact cost plus the clearance penalty of ``shaping``
    (:class:`~planner.refine.shaping.Shaper`; shallow crossings first): starts for
    :func:`planner.refine.refine_many`'s ``broken``, which pushes them out.
    """
    from planner.refine.optimize import only_obstacles, plan_problems

    if any(len(v.start) != 3 for v in scenario.vehicles):
        return [], []  # the steering is the unicycle's
    if time.perf_counter() >= deadline:
        return [], []  # no time for the grid
    objective = Objective(scenario) if objective is None else objective
    shapes = shape_grid(scenario)
    motion, costs = _rate(scenario, shapes, objective)
    repairs = []
    if broken > 0 and shaping is not None and scenario.obstacles:
        for j in _broken(scenario, motion, costs, objective, shaping)[: 2 * broken]:
            traj = motion.trajectory(int(j), float(scenario.dt), NAME + "-repair")
            if len(repairs) < broken and only_obstacles(traj, scenario):
                repairs.append(traj)
    if not np.isfinite(costs).any():
        return [], repairs
    step = np.array(PATTERN_STEP) * [_axes(scenario).leg, 1.0, 1.0, 1.0]
    for _ in range(rounds):
        if time.perf_counter() >= deadline:
            break
        best = shapes[int(np.argmin(costs))]
        trial = _pattern_round(best, step)
        m, c = _rate(scenario, trial, objective)
        if c.min() < costs.min():
            shapes, motion, costs = shapes + trial, _join(motion, m), np.concatenate([costs, c])
        else:
            step = step / 2
    moved = _vehicle_search(
        scenario, shapes[int(np.argmin(costs))], float(costs.min()), vehicle_rounds, deadline,
        objective,
    )  # fmt: skip
    out: list[Trajectory] = []
    if moved is not None and not plan_problems(moved, scenario):
        out.append(moved)
    for j in np.argsort(costs, kind="stable"):
        if len(out) == count or not np.isfinite(costs[j]):
            break
        traj = motion.trajectory(int(j), float(scenario.dt), NAME)
        if not plan_problems(traj, scenario):
            out.append(traj)
    return out, repairs


def _vehicle_search(
    scenario: Scenario,
    best: PassShape,
    cost: float,
    rounds: int,
    deadline: float,
    objective: Objective,
) -> Trajectory | None:
    """``best`` (of exact cost ``cost`` [m]) moved vehicle by vehicle, or ``None`` if not improved.

    A pattern search over each vehicle's own apex and pass, the ``4N`` coordinates of
    :func:`shape_waypoints` (where the shape moves every vehicle together): each
    round rates the ``8N`` plans one step from the best (:func:`_vehicle_round`),
    moves to the best of them if it is better, else halves the steps; at most
    ``rounds`` rounds, none after ``deadline``, none once the lateral step is below
    :data:`VEHICLE_TOLERANCE`.
    """
    q, found = shape_waypoints(scenario, (best,))[0], None
    leg = _axes(scenario).leg
    step = np.array(VEHICLE_STEP) * [1.0, leg, 1.0, leg]
    for _ in range(rounds):
        if time.perf_counter() >= deadline or step[1] < VEHICLE_TOLERANCE:
            break
        trial = _vehicle_round(q, step)
        motion, costs = _rate_waypoints(scenario, trial, objective)
        j = int(np.argmin(costs))
        if costs[j] < cost:
            q, cost, found = trial[j], float(costs[j]), (motion, j)
        else:
            step = step / 2
    if found is None:
        return None
    return found[0].trajectory(found[1], float(scenario.dt), NAME)


def _broken(
    scenario: Scenario, motion: Motion, costs: np.ndarray, objective: Objective, shaping: Shaping
) -> np.ndarray:
    """Shapes that only touch obstacles, best first by exact cost + clearance penalty."""
    free = derive(scenario).free
    K = scenario.horizon_steps
    p = motion.positions
    ok = ~np.isfinite(costs) & motion.reached.all(axis=-1) & (motion.steps <= K)
    ok &= free.in_workspace(p).all(axis=(1, 2))
    ok &= (free.separations(p) >= free.min_separation).all(axis=(1, 2))
    idx = np.flatnonzero(ok)
    if not len(idx):
        return idx
    sub = _select(motion, idx)
    exact = objective.merit(sub)[1]
    penalty = Shaper(scenario, shaping).penalty(sub.positions, sub.steps)
    return idx[np.argsort(exact + penalty, kind="stable")]


def _rate(
    scenario: Scenario, shapes: tuple[PassShape, ...], objective: Objective
) -> tuple[Motion, np.ndarray]:
    """The shapes' motion and exact costs [m] (inf where a shape breaks the scenario)."""
    return _rate_waypoints(scenario, shape_waypoints(scenario, shapes), objective)


def _rate_waypoints(
    scenario: Scenario, q: np.ndarray, objective: Objective
) -> tuple[Motion, np.ndarray]:
    """The motion and exact costs [m] of the waypoints ``q`` (b, N, 4) (inf: invalid)."""
    motion = waypoint_motion(scenario, q)
    ok = objective.feasible(motion)
    costs = np.full(len(q), np.inf)
    if ok.any():
        costs[ok] = objective.merit(_select(motion, np.flatnonzero(ok)))[1]
    return motion, costs


def _vehicle_round(q: np.ndarray, step: np.ndarray) -> np.ndarray:
    """The waypoints one step from ``q`` (N, 4) in one coordinate of one vehicle, (b, N, 4).

    ``2 × 4N`` neighbours, kept to the along-track bounds (:func:`_along_ok`).
    """
    out = []
    for i, c, sign in itertools.product(range(q.shape[0]), range(4), (-1.0, 1.0)):
        t = q.copy()
        t[i, c] += sign * step[c]
        if _along_ok(t[i, 0], t[i, 2]):
            out.append(t)
    return np.array(out)


def _along_ok(apex: float, pass_at: float) -> bool:
    """``APEX_MIN ≤ apex`` and ``apex + PASS_AFTER_APEX ≤ pass_at ≤ PASS_MAX`` (leg fractions)."""
    return apex >= APEX_MIN and apex + PASS_AFTER_APEX <= pass_at <= PASS_MAX


def _pattern_round(best: PassShape, step: np.ndarray) -> tuple[PassShape, ...]:
    """The shapes one step from ``best`` in (spread, apex, pass_at, skew), every sign mix.

    ``3⁴ − 1 = 80`` neighbours, kept to ``spread ≥ 0``, the along-track bounds
    (:func:`_along_ok`) and ``skew ≥ 0``; gap and side as ``best``.
    """
    q = np.array([best.spread, best.apex, best.pass_at, best.skew])
    out = []
    for signs in itertools.product((-1, 0, 1), repeat=4):
        if not any(signs):
            continue
        s, a, p, k = q + step * np.array(signs)
        if s < 0 or not _along_ok(a, p) or k < 0:
            continue
        out.append(PassShape(float(s), float(a), float(p), best.gap, best.swap, float(k)))
    return tuple(out)


def _join(a: Motion, b: Motion) -> Motion:
    """Two batches as one."""
    return Motion(
        **{f: np.concatenate([getattr(a, f), getattr(b, f)]) for f in Motion.ARRAYS}, team=a.team
    )


def _select(motion: Motion, index: np.ndarray) -> Motion:
    """The plans ``index`` of a batch."""
    return Motion(**{f: getattr(motion, f)[index] for f in Motion.ARRAYS}, team=motion.team)


__all__ = [
    "MIN_BUDGET",
    "NAME",
    "PassShape",
    "pass_motion",
    "pass_plans",
    "pass_starts",
    "shape_grid",
]
