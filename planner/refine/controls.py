"""Turn-rate perturbations of a plan: the refiner's decision variables and their motion.

A plan's controls are kept as the *base*: each vehicle's speed ``v_i[k]`` and turn
rate ``ω̄_i[k]`` on the shared clock, extended past its arrival by flying straight
on at the scenario speed up to the horizon (so that a perturbed path may take
longer to reach its goal disk).  The refiner moves the turn rate only, by local
*lateral bumps*: coefficient ``c_ij`` [m] of vehicle i is the peak sideways offset
of a cubic B-spline bump ``β_j`` centred at ``(j + 2) T`` with support
``[jT, (j + 4)T]`` inside the vehicle's planned flight ``[0, t_arrival]``.  A
sideways offset ``e(t)`` of a path flown at speed ``v`` needs the heading change
``e'(t)/v`` and the turn rate ``e''(t)/v`` (small angles), so::

    ω_i[k] = clip(ω̄_i[k] + Σ_j c_ij β_j''(t_k) / v, −ω_max, ω_max),   t_k = k dt,
    β_j(t) = (3/2) B₃((t − jT)/T),   B₃ the uniform cubic B-spline (peak 2/3).

``β_j''`` is piecewise linear, so the turn rate stays continuous.  Because a bump
starts and ends with zero offset and zero slope, it leaves the heading and the
end point of a straight segment unchanged to first order: the coefficients are
well scaled (metres, all alike), and a change of one does not swing the whole
rest of the path, unlike a perturbation of the turn rate itself, whose effect on
the end point grows with the time left.  ``c = 0`` is the plan itself (up to the
arrival rule below); the clip keeps the turn-rate limit at every sample; speeds
never change, so every speed stays within ``[0, speed]``.

The motion is the Euler kinematics of thesis eq. 3.11, stepped by the unicycle
model's own ``step`` (:mod:`estimation.models.unicycle`, compiled into ``_fly``).
Arrival and hold follow the model (docs/model.md) and the tree planners: vehicle
i arrives at the first sample inside its goal disk (``‖p_k − g_i‖ ≤ tolerance``)
and holds still from then on (zero speed and turn rate, no odometry noise); a
vehicle that is not in its disk by the horizon has not arrived.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from estimation import layout
from estimation.models.unicycle import step as unicycle_step
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory

#: Finest knot spacing, in steps of the scenario's clock: a bump spans four spacings, so
#: at 5 steps it is 20 samples wide, and the gradient already needs 2 N K / 5
#: rollouts (1120 for the thesis preset); finer knots are refused.
MIN_KNOT_STEPS = 5


def check_knot_times(knot_times: tuple[float, ...], dt: float) -> None:
    """A ValueError unless every knot spacing [s] is at least :data:`MIN_KNOT_STEPS` steps."""
    for T in knot_times:
        if not T >= MIN_KNOT_STEPS * dt * (1 - 1e-9):
            raise ValueError(
                f"expected knot_times of at least {MIN_KNOT_STEPS} steps "
                f"({MIN_KNOT_STEPS * dt:g} s at dt {dt:g} s), got {T:g} s"
            )


@dataclass(frozen=True)
class Motion:
    """A batch of perturbed plans on the fine clock.

    Attributes
    ----------
    positions : ndarray, shape (b, K+1, N, 2)
        Positions [m], held after each vehicle's arrival; ``K`` is the horizon in steps.
    theta : ndarray, shape (b, K+1, N)
        Headings [rad], held after arrival.
    speed, turn_rate : ndarray, shape (b, K, N)
        Controls [m/s], [rad/s]; zero from the arrival step on.
    arrival : ndarray of int, shape (b, N)
        Step of arrival (``K`` where not ``reached``).
    arrival_time : ndarray, shape (b, N)
        Arrival time [s] with the crossing of the disk's edge interpolated between
        samples (a smooth stand-in for ``arrival × dt``, used by the coarse cost).
    reached : ndarray of bool, shape (b, N)
        In the goal disk by the horizon.
    """

    positions: np.ndarray
    theta: np.ndarray
    speed: np.ndarray
    turn_rate: np.ndarray
    arrival: np.ndarray
    arrival_time: np.ndarray
    reached: np.ndarray

    @property
    def steps(self) -> np.ndarray:
        """Steps ``max_i arrival_i`` of each plan, shape (b,)."""
        return self.arrival.max(axis=-1)

    def moving(self) -> np.ndarray:
        """``(b, K, N)`` bool: vehicle under way during step k (before its arrival)."""
        k = np.arange(self.speed.shape[1])[None, :, None]
        return k < self.arrival[:, None, :]

    def trajectory(self, index: int, dt: float, planner: str) -> Trajectory:
        """Plan ``index`` as a :class:`Trajectory`, cut at its last arrival."""
        K = max(int(self.steps[index]), 1)
        poses = np.concatenate(
            [self.positions[index, : K + 1], self.theta[index, : K + 1, :, None]], axis=-1
        )
        controls = np.stack([self.speed[index, :K], self.turn_rate[index, :K]], axis=-1)
        return Trajectory(
            dt=dt,
            states=layout.join_state(poses),
            controls=layout.join_control(controls),
            arrival_step=tuple(int(a) for a in self.arrival[index]),
            planner=planner,
        )


def bump_curvature(u: np.ndarray) -> np.ndarray:
    """Second derivative of the uniform cubic B-spline ``B₃(u)`` on ``[0, 4]`` (0 outside).

    Piecewise linear through ``(0, 0), (1, 1), (2, −2), (3, 1), (4, 0)``:
    ``B₃'' = u, 4 − 3u, 3u − 8, 4 − u`` on the four unit segments.
    """
    u = np.asarray(u, dtype=float)
    out = np.interp(u, [0.0, 1.0, 2.0, 3.0, 4.0], [0.0, 1.0, -2.0, 1.0, 0.0])
    return np.where((u > 0) & (u < 4), out, 0.0)


def _bumps(t: np.ndarray, flight: np.ndarray, T: float, speed: float) -> np.ndarray:
    """``β_j''(t) / v`` of the bumps of spacing ``T`` in each flight, (N, K, J) [rad/s / m]."""
    J = max(int(np.floor(flight.max() / T)) - 4, -1) + 1  # bumps that fit the longest flight
    u = t[None, :, None] / T - np.arange(J)[None, None, :]  # (1, K, J)
    ends = (np.arange(J) + 4) * T  # (J,)
    inside = ends[None, :] <= flight[:, None] + 1e-9  # (N, J)
    curve = bump_curvature(u) * 1.5 / (T**2 * speed)
    return np.where(inside[:, None, :], curve, 0.0)


@numba.njit(cache=True, parallel=True)
def _fly(w, v, start, goals, tol, dt, pos, theta, arrival, arrival_time):  # pragma: no cover
    """Euler kinematics, first entry into the goal disk, then hold; plans in parallel.

    ``arrival`` is ``K + 1`` where a vehicle is not in its disk by step K (then it
    flies on to K and ``arrival_time`` is ``K dt``).
    """
    b, K, n = w.shape
    for r in numba.prange(b):
        s = np.empty(3)  # one vehicle's state [x, y, θ]
        u = np.empty(2)  # its control [v, ω]
        for i in range(n):
            s[0], s[1], s[2] = start[i, 0], start[i, 1], start[i, 2]
            x, y, th = s[0], s[1], s[2]
            a = K + 1
            d_prev = 0.0
            for k in range(K + 1):
                if k < a:
                    d = np.hypot(x - goals[i, 0], y - goals[i, 1])
                    if d <= tol:
                        a = k
                        if k == 0:
                            arrival_time[r, i] = 0.0
                        else:  # the disk's edge crossed between samples k-1 and k
                            f = (d_prev - tol) / max(d_prev - d, 1e-12)
                            arrival_time[r, i] = (k - 1 + min(max(f, 0.0), 1.0)) * dt
                    d_prev = d
                pos[r, k, i, 0] = x
                pos[r, k, i, 1] = y
                theta[r, k, i] = th
                if k < K and k < a:  # under way: the model's Euler step (eq. 3.11)
                    u[0], u[1] = v[r, k, i], w[r, k, i]
                    unicycle_step(s, 0, u, 0, dt, s)
                    x, y, th = s[0], s[1], s[2]
            arrival[r, i] = a
            if a > K:
                arrival_time[r, i] = K * dt


class TurnRatePerturbation:
    """The decision variables of a refinement of ``trajectory`` and the motion they give.

    Parameters
    ----------
    trajectory : Trajectory
        The plan to perturb (its controls are the base).
    scenario : Scenario
        Speed, turn-rate limit, horizon, goals and tolerance.
    knot_time : float
        Knot spacing ``T`` of the bumps [s]; each bump spans ``4T``.

    Attributes
    ----------
    shape : tuple of int
        ``(N, J)``: one coefficient [m] per vehicle and bump (bumps that do not fit
        inside a vehicle's flight have no effect).
    """

    def __init__(
        self, trajectory: Trajectory, scenario: Scenario, knot_time: float | tuple[float, ...]
    ) -> None:
        spacings = tuple(np.atleast_1d(np.asarray(knot_time, dtype=float)))
        if not spacings or not all(np.isfinite(T) and T > 0 for T in spacings):
            raise ValueError(f"expected knot_time as positive numbers [s], got {knot_time!r}")
        n = trajectory.n_vehicles
        if n != scenario.n_vehicles:
            raise ValueError(
                f"expected a trajectory of the scenario's {scenario.n_vehicles} vehicles, got {n}"
            )
        dt = trajectory.dt
        if not np.isclose(dt, scenario.dt, rtol=1e-9, atol=0.0):
            raise ValueError(f"expected a trajectory on the scenario's dt {scenario.dt}, got {dt}")
        check_knot_times(spacings, dt)
        self.dt = dt
        self.n_vehicles = n
        self.max_turn_rate = float(scenario.max_turn_rate)
        self.goals = np.asarray(scenario.goals, dtype=float)  # (N, 2)
        self.tolerance = float(scenario.goal_tolerance)
        K = max(scenario.horizon_steps, trajectory.steps)
        self.horizon_steps = K
        U = layout.split_control(trajectory.controls)  # (K_in, N, 2)
        speed = np.full((K, n), float(scenario.speed))
        turn = np.zeros((K, n))
        moving = trajectory.moving()
        speed[: trajectory.steps] = np.where(moving, U[..., 0], speed[: trajectory.steps])
        turn[: trajectory.steps] = np.where(moving, U[..., 1], 0.0)
        self.base_speed, self.base_turn = speed, turn  # (K, N)
        # a writable copy: _fly is compiled for writable arrays only (warm_up), a
        # read-only view of the frozen trajectory would compile a second specialisation
        self.start = np.array(layout.split_state(trajectory.states[0]))  # (N, 3)
        # Bumps inside each vehicle's planned flight: (N, K, J), zero outside; one
        # block of bumps per knot spacing (several spacings: one multilevel basis).
        t = np.arange(K) * dt
        flight = np.maximum(np.asarray(trajectory.arrival_time), 0.0)  # (N,)
        blocks = [_bumps(t, flight, T, float(scenario.speed)) for T in spacings]
        self.basis = np.concatenate(blocks, axis=-1)  # (N, K, J) [rad/s per m]
        self.shape = (n, self.basis.shape[-1])

    @property
    def size(self) -> int:
        """Number of coefficients ``N J``."""
        return int(np.prod(self.shape))

    def turn_rates(self, coefficients: np.ndarray) -> np.ndarray:
        """``ω`` (b, K, N) [rad/s] for coefficients (b, N·J) [m], clipped to the limit."""
        c = np.asarray(coefficients, dtype=float)
        c = c.reshape((c.shape[0] if c.ndim else 1,) + self.shape)
        delta = np.einsum("ikj,bij->bki", self.basis, c)
        w = self.base_turn[None] + delta
        return np.clip(w, -self.max_turn_rate, self.max_turn_rate)

    def motion(self, coefficients: np.ndarray) -> Motion:
        """The perturbed plans of a batch of coefficient vectors (b, N·J) [m] on the fine clock."""
        w = self.turn_rates(coefficients)  # (b, K, N)
        v = np.broadcast_to(self.base_speed, w.shape)
        return fly(w, v, self.start, self.goals, self.tolerance, self.dt)


def fly(
    turn_rate: np.ndarray,
    speed: np.ndarray,
    start: np.ndarray,
    goals: np.ndarray,
    tolerance: float,
    dt: float,
) -> Motion:
    """The :class:`Motion` of a batch of control histories (b, K, N) [rad/s], [m/s].

    From the poses ``start`` (N, 3) [m, m, rad], by the unicycle's Euler step, each
    vehicle arriving at its first sample within ``tolerance`` [m] of its goal
    (``goals`` (N, 2) [m]) and holding still from then on (module docstring).
    """
    # C-contiguous and writable, the one specialisation warm_up compiles
    w = np.require(turn_rate, float, ("C", "A", "W"))
    v = np.require(np.broadcast_to(speed, w.shape), float, ("C", "A", "W"))
    b, K, n = w.shape
    pos = np.empty((b, K + 1, n, 2))
    theta = np.empty((b, K + 1, n))
    arrival = np.empty((b, n), dtype=np.int64)
    arrival_time = np.empty((b, n))
    start = np.require(start, float, ("C", "A", "W"))
    goals = np.require(goals, float, ("C", "A", "W"))
    _fly(w, v, start, goals, float(tolerance), float(dt), pos, theta, arrival, arrival_time)
    reached = arrival <= K
    arrival = np.minimum(arrival, K)
    k = np.arange(K)[None, :, None]
    moving = k < arrival[:, None, :]
    return Motion(
        positions=pos,
        theta=theta,
        speed=np.where(moving, v, 0.0),
        turn_rate=np.where(moving, w, 0.0),
        arrival=arrival,
        arrival_time=arrival_time,
        reached=reached,
    )


def warm_up() -> None:
    """Compile (or load from numba's cache) the kinematics kernel on a two-step problem."""
    w = np.zeros((1, 2, 1))
    out = np.empty((1, 3, 1, 2)), np.empty((1, 3, 1)), np.empty((1, 1), np.int64), np.empty((1, 1))
    _fly(w, np.ones((1, 2, 1)), np.zeros((1, 3)), np.ones((1, 2)), 0.5, 0.1, *out)
