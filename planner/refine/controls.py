"""Control perturbations of a plan: the refiner's decision variables and their motion.

A plan's controls are kept as the *base*: each vehicle's controls on the shared
clock (its model's, :mod:`estimation.models`: the speed ``v_i[k]``, the turn rate
``ω̄_i[k]`` and, for an airplane, the climb rate ``ż̄_i[k]``), extended past its
arrival by flying straight and level on at the scenario speed up to the horizon
(so that a perturbed path may take longer to reach its goal).  The refiner moves
each vehicle's *steering* controls (``VehicleModel.steering``), by local bumps:
coefficient ``c_ij`` [m] of a channel (a vehicle and one steering control) is
the peak offset of a cubic B-spline bump ``β_j`` centred at ``(j + 2) T`` with
support ``[jT, (j + 4)T]`` inside the vehicle's planned flight
``[0, t_arrival]``.  A **lateral** (sideways) offset ``e(t)`` of a path flown at
speed ``v`` needs the heading change ``e'(t)/v`` and the turn rate ``e''(t)/v``
(small angles); a **vertical** offset needs the climb rate ``e'(t)``.  So::

    ω_i[k] = clip(ω̄_i[k] + Σ_j c_ij β_j''(t_k) / v, −ω_max, ω_max),
    ż_i[k] = clip(ż̄_i[k] + Σ_j d_ij β_j'(t_k),  −v_i[k] sin γ_max, v_i[k] sin γ_max),
    β_j(t) = (3/2) B₃((t − jT)/T),   t_k = k dt,   B₃ the uniform cubic B-spline (peak 2/3),

with the limits from the model (``VehicleModel.control_limits``, through
:meth:`~planner.problem.scenario.Scenario.control_limits`).  ``β_j''`` is
piecewise linear, so the turn rate stays continuous; ``β_j'`` piecewise
quadratic, so the climb rate does too.  Because a bump starts and ends with zero
offset and zero slope, a lateral bump leaves the heading and the end point of a
straight segment unchanged to first order, and a vertical one leaves the height
at its end exactly unchanged (``∫β_j' = 0``, unless clipped): the coefficients
are well scaled (metres, all alike), and a change of one does not swing the
whole rest of the path, unlike a perturbation of the control itself, whose
effect on the end point grows with the time left.  ``c = 0`` is the plan itself
(up to the arrival rule below); the clip keeps the limits at every sample;
speeds never change, so every speed stays within ``[0, speed]``.

The motion is each vehicle's Euler step, its model's own ``step`` (for the
unicycle thesis eq. 3.11), compiled (:func:`estimation.compiled.kernels`,
``fly_run``).  Arrival and hold follow the model (docs/model.md) and the tree
planners: vehicle i arrives at the first sample inside its goal disk (a sphere
for a team with an airplane, ``‖p_k − g_i‖ ≤ tolerance``) and holds still from
then on (zero controls, no odometry noise); a vehicle that is not there by the
horizon has not arrived.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from estimation import compiled, threads
from estimation.models import Team
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory, team_positions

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
    states : ndarray, shape (b, K+1, n)
        Joint states (the team's blocks), held after each vehicle's arrival; ``K``
        is the horizon in steps.
    controls : ndarray, shape (b, K, q)
        Joint controls; a vehicle's are zero from its arrival step on.
    arrival : ndarray of int, shape (b, N)
        Step of arrival (``K`` where not ``reached``).
    arrival_time : ndarray, shape (b, N)
        Arrival time [s] with the crossing of the goal's edge interpolated between
        samples (a smooth stand-in for ``arrival × dt``, used by the coarse cost).
    reached : ndarray of bool, shape (b, N)
        In the goal disk (sphere) by the horizon.
    team : Team
        The vehicles (not an array: :data:`ARRAYS` are the batched fields).
    """

    states: np.ndarray
    controls: np.ndarray
    arrival: np.ndarray
    arrival_time: np.ndarray
    reached: np.ndarray
    team: Team

    #: The batched fields (leading axis: the plan).
    ARRAYS = ("states", "controls", "arrival", "arrival_time", "reached")

    @property
    def planar(self) -> bool:
        """Every vehicle is planar (positions ``(x, y)``)."""
        return not any(self.team.has_altitude(i) for i in range(self.team.size))

    @cached_property
    def positions(self) -> np.ndarray:
        """Positions (b, K+1, N, 2) [m], or (b, K+1, N, 3) with an airplane (`team_positions`)."""
        return team_positions(self.states, self.team)

    @property
    def theta(self) -> np.ndarray:
        """Headings (b, K+1, N) [rad]."""
        return self.states[..., [self.team.heading_idx(i) for i in range(self.team.size)]]

    @property
    def speed(self) -> np.ndarray:
        """Speeds (b, K, N) [m/s] (every model's first control)."""
        return self.controls[..., self.team.control_offsets]

    @property
    def turn_rate(self) -> np.ndarray:
        """Turn rates (b, K, N) [rad/s] (every model's second control)."""
        return self.controls[..., self.team.control_offsets + 1]

    @property
    def steps(self) -> np.ndarray:
        """Steps ``max_i arrival_i`` of each plan, shape (b,)."""
        return self.arrival.max(axis=-1)

    def moving(self) -> np.ndarray:
        """``(b, K, N)`` bool: vehicle under way during step k (before its arrival)."""
        k = np.arange(self.controls.shape[1])[None, :, None]
        return k < self.arrival[:, None, :]

    def trajectory(self, index: int, dt: float, planner: str) -> Trajectory:
        """Plan ``index`` as a :class:`Trajectory`, cut at its last arrival."""
        K = max(int(self.steps[index]), 1)
        return Trajectory(
            dt=dt,
            states=self.states[index, : K + 1],
            controls=self.controls[index, :K],
            arrival_step=tuple(int(a) for a in self.arrival[index]),
            planner=planner,
            team=None if self.planar else self.team,
        )


def bump_curvature(u: np.ndarray) -> np.ndarray:
    """Second derivative of the uniform cubic B-spline ``B₃(u)`` on ``[0, 4]`` (0 outside).

    Piecewise linear through ``(0, 0), (1, 1), (2, −2), (3, 1), (4, 0)``:
    ``B₃'' = u, 4 − 3u, 3u − 8, 4 − u`` on the four unit segments.
    """
    u = np.asarray(u, dtype=float)
    out = np.interp(u, [0.0, 1.0, 2.0, 3.0, 4.0], [0.0, 1.0, -2.0, 1.0, 0.0])
    return np.where((u > 0) & (u < 4), out, 0.0)


def bump_slope(u: np.ndarray) -> np.ndarray:
    """First derivative of the uniform cubic B-spline ``B₃(u)`` on ``[0, 4]`` (0 outside).

    ``B₃' = u²/2, (−3u² + 8u − 4)/2, (3u² − 16u + 20)/2, −(4 − u)²/2`` on the four
    unit segments (the integrals of :func:`bump_curvature`, zero at both ends).
    """
    u = np.asarray(u, dtype=float)
    pieces = [
        u**2 / 2,
        (-3 * u**2 + 8 * u - 4) / 2,
        (3 * u**2 - 16 * u + 20) / 2,
        -((4 - u) ** 2) / 2,
    ]
    seg = np.clip(np.floor(u), 0, 3).astype(int)
    out = np.choose(seg, pieces)
    return np.where((u > 0) & (u < 4), out, 0.0)


def _bumps(t: np.ndarray, flight: np.ndarray, T: float, J: int, kind: str, speed: float):
    """``β_j''(t) / v`` (lateral) or ``β_j'(t)`` (vertical) of ``J`` bumps of spacing ``T``.

    Shape (K, J) [rad/s per m] or [m/s per m], zero for bumps that end after
    ``flight`` [s].
    """
    u = t[:, None] / T - np.arange(J)[None, :]  # (K, J)
    inside = (np.arange(J) + 4) * T <= flight + 1e-9  # (J,)
    if kind == "lateral":
        curve = bump_curvature(u) * 1.5 / (T**2 * speed)
    elif kind == "vertical":
        curve = bump_slope(u) * 1.5 / T
    else:
        raise ValueError(f"expected a steering kind 'lateral' or 'vertical', got {kind!r}")
    return np.where(inside[None, :], curve, 0.0)


class SteeringPerturbation:
    """The decision variables of a refinement of ``trajectory`` and the motion they give.

    The channels are each vehicle's steering controls (``VehicleModel.steering``):
    the turn rate of every vehicle and, for an airplane, its climb rate too
    (module docstring).

    Parameters
    ----------
    trajectory : Trajectory
        The plan to perturb (its controls are the base).
    scenario : Scenario
        Speed, control limits, horizon, goals and tolerance.
    knot_time : float
        Knot spacing ``T`` of the bumps [s]; each bump spans ``4T``.

    Attributes
    ----------
    shape : tuple of int
        ``(C, J)``: one coefficient [m] per channel and bump (bumps that do not fit
        inside a vehicle's flight have no effect); ``C = N`` for a planar team.
    channels : tuple of (int, int, str)
        ``(vehicle, joint control column, kind)`` of each channel, vehicle by vehicle.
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
        team = scenario.team
        self.team = team
        self.dt = dt
        self.n_vehicles = n
        self.goals = np.asarray(scenario.goals if scenario.is_planar else scenario.goal_points())
        self.tolerance = float(scenario.goal_tolerance)
        K = max(scenario.horizon_steps, trajectory.steps)
        self.horizon_steps = K
        coff = team.control_offsets
        # The base: the plan's controls while under way; straight and level on at
        # the scenario speed after its arrival (and past its end).
        base = np.zeros((K, team.control_dim))
        base[:, coff] = float(scenario.speed)
        cveh = np.repeat(np.arange(n), [m.control_dim() for m in team.models])
        moving = trajectory.moving()[:, cveh]  # (K_in, q)
        steps = trajectory.steps
        base[:steps] = np.where(moving, trajectory.controls, base[:steps])
        self.base = base  # (K, q)
        self.start = np.array(trajectory.states[0], dtype=float)  # (n,), writable
        self.channels = tuple(
            (i, int(coff[i]) + j, kind) for i, m in enumerate(team.models) for j, kind in m.steering
        )
        self.columns = np.array([c for _, c, _ in self.channels], dtype=np.int64)
        # The limits at every step, from each vehicle's model: (K, C).
        v = base[:, coff]  # (K, N)
        limits = [scenario.control_limits(i, v[:, i]) for i in range(n)]
        self.limit = np.stack([limits[i][:, c - coff[i]] for i, c, _ in self.channels], axis=-1)
        # Bumps inside each vehicle's planned flight: (C, K, J), zero outside; one
        # block of bumps per knot spacing (several spacings: one multilevel basis).
        t = np.arange(K) * dt
        flight = np.maximum(np.asarray(trajectory.arrival_time), 0.0)  # (N,)
        blocks = []
        for T in spacings:
            J = max(int(np.floor(flight.max() / T)) - 4, -1) + 1  # bumps in the longest flight
            blocks.append(
                np.stack(
                    [_bumps(t, flight[i], T, J, kind, float(scenario.speed))
                     for i, _, kind in self.channels]
                )
            )  # fmt: skip
        self.basis = np.concatenate(blocks, axis=-1)  # (C, K, J)
        self.shape = (len(self.channels), self.basis.shape[-1])

    @property
    def size(self) -> int:
        """Number of coefficients ``C J``."""
        return int(np.prod(self.shape))

    def controls(self, coefficients: np.ndarray, start: int = 0) -> np.ndarray:
        """Joint controls (b, K − start, q) from step ``start`` on, for coefficients (b, C·J) [m].

        Each channel within its limit.
        """
        c = np.asarray(coefficients, dtype=float)
        c = c.reshape((c.shape[0] if c.ndim else 1,) + self.shape)
        delta = np.einsum("ikj,bij->bki", self.basis[:, start:], c)  # (b, K − start, C)
        base = self.base[start:]
        u = np.repeat(base[None], c.shape[0], axis=0)
        u[..., self.columns] = np.clip(
            base[None, :, self.columns] + delta, -self.limit[start:], self.limit[start:]
        )
        return u

    @cached_property
    def first_steps(self) -> np.ndarray:
        """(C·J,) int: the first step whose control each coefficient's bump changes (K: none).

        Plans that differ from one another only in coefficients whose first steps are
        ``s`` or later share their states up to step ``s`` (:meth:`motion_from`).
        """
        touched = self.basis != 0  # (C, K, J)
        first = np.where(touched.any(axis=1), touched.argmax(axis=1), self.horizon_steps)
        return first.reshape(-1)

    def turn_rates(self, coefficients: np.ndarray) -> np.ndarray:
        """``ω`` (b, K, N) [rad/s] for coefficients (b, C·J) [m], clipped to the limit."""
        return self.controls(coefficients)[..., self.team.control_offsets + 1]

    def motion(self, coefficients: np.ndarray) -> Motion:
        """The perturbed plans of a batch of coefficient vectors (b, C·J) [m] on the fine clock."""
        u = self.controls(coefficients)
        return fly(u, self.start, self.team, self.goals, self.tolerance, self.dt)

    def motion_from(self, coefficients: np.ndarray, start: int, state: np.ndarray) -> Motion:
        """The rest of the perturbed plans from step ``start`` on, flown from ``state`` (n,).

        For plans whose joint state at ``start`` is ``state`` and that have not arrived
        by then (e.g. plans that differ from the one at ``state`` only in coefficients
        whose :attr:`first_steps` are ``start`` or later): the :class:`Motion` of steps
        ``start … K``, its steps and arrivals counted from ``start``.
        """
        u = self.controls(coefficients, start)
        return fly(u, state, self.team, self.goals, self.tolerance, self.dt)


def fly(
    controls: np.ndarray,
    start: np.ndarray,
    team: Team,
    goals: np.ndarray,
    tolerance: float,
    dt: float,
) -> Motion:
    """The :class:`Motion` of a batch of joint control histories (b, K, q).

    From the joint state ``start`` (n,), by each vehicle's model's Euler step
    (compiled ``fly_run``), each vehicle arriving at its first sample within
    ``tolerance`` [m] of its goal (``goals`` (N, 2), or (N, 3) with an airplane
    [m]) and holding still from then on (module docstring).
    """
    u = np.require(controls, float, ("C", "A", "W"))
    b, K, _ = u.shape
    X = np.empty((b, K + 1, team.state_dim))
    X[:, 0] = start
    threads.over_range(compiled.kernels().fly_run, b, X, u, float(dt), compiled.pack_team(team))
    # arrival: the first sample in the goal (the edge's crossing interpolated), then hold
    p = team_positions(X, team)
    g = np.asarray(goals, dtype=float)
    if p.shape[-1] == 2:
        d = np.hypot(p[..., 0] - g[:, 0], p[..., 1] - g[:, 1])  # (b, K+1, N)
    else:
        d = np.linalg.norm(p - g, axis=-1)
    inside = d <= tolerance
    reached = inside.any(axis=1)
    arrival = np.where(reached, np.argmax(inside, axis=1), K)  # (b, N)
    rows, cols = np.indices(arrival.shape)
    d_at = d[rows, arrival, cols]
    d_prev = d[rows, np.maximum(arrival - 1, 0), cols]
    f = (d_prev - tolerance) / np.maximum(d_prev - d_at, 1e-12)
    arrival_time = np.where(arrival > 0, (arrival - 1 + np.clip(f, 0.0, 1.0)) * dt, 0.0)
    arrival_time = np.where(reached, arrival_time, K * dt)
    sveh = np.repeat(np.arange(team.size), [m.state_dim() for m in team.models])
    cveh = np.repeat(np.arange(team.size), [m.control_dim() for m in team.models])
    held = np.minimum(np.arange(K + 1)[None, :, None], arrival[:, None, sveh])  # (b, K+1, n)
    states = np.take_along_axis(X, held, axis=1)
    moving = np.arange(K)[None, :, None] < arrival[:, None, cveh]  # (b, K, q)
    return Motion(
        states=states,
        controls=np.where(moving, u, 0.0),
        arrival=arrival,
        arrival_time=arrival_time,
        reached=reached,
        team=team,
    )


def warm_up() -> None:
    """Compile (or load from numba's cache) the flight kernel on a two-step problem."""
    team = Team.uniform(1)
    fly(np.ones((1, 2, 2)), np.zeros(3), team, np.ones((1, 2)), 0.5, 0.1)
