"""Trajectory: the one hand-off between every planner and the Monte Carlo evaluator.

A trajectory fixes where each of N vehicles is at every instant on one shared
clock: nominal joint states ``X`` (K+1, 3N) ``[x1, y1, θ1, …, xN, yN, θN]`` and the
commanded controls ``U`` (K, 2N) ``[v1, ω1, …, vN, ωN]`` held over ``[t_k, t_{k+1})``
(the layout of :mod:`estimation.layout`), such that
``X[k+1] = team_step(X[k], U[k], dt)`` exactly (thesis eq. 3.11).  A vehicle that
arrives first holds still (zero speed and turn rate) until the last arrives.

A team with airplanes (``team``, an :class:`estimation.models.Team`) has its
per-vehicle blocks instead: an airplane's state ``[x, y, z, ψ]`` and control
``[v, ω, ż]`` (:mod:`estimation.models.airplane`); its positions are 3-D, and a
ground vehicle's position is then given at its known altitude.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimation import layout
from estimation.models import Team, step_vehicles, team_step
from planner.problem.derived import derive
from planner.problem.geometry import FreeSpace
from planner.problem.scenario import Scenario

#: Relative slack on speed and turn-rate limits for floating-point round-off.
LIMIT_RTOL = 1e-6
#: Largest allowed mismatch between X[k+1] and the Euler step of X[k], U[k] [m or rad].
KINEMATIC_ATOL = 1e-6


def team_positions(states: np.ndarray, team: Team) -> np.ndarray:
    """Positions of joint states ``(..., n)``: ``(..., N, 2)``, or ``(..., N, 3)`` with an airplane.

    In 3-D a ground vehicle sits at its known altitude (``Team.altitudes``) [m].
    """
    states = np.asarray(states, dtype=float)
    if not any(team.has_altitude(i) for i in range(team.size)):
        return np.stack([states[..., list(team.position_idx(i))] for i in range(team.size)], -2)
    out = np.empty(states.shape[:-1] + (team.size, 3))
    for i in range(team.size):
        p = team.position_idx(i)
        out[..., i, :2] = states[..., list(p[:2])]
        out[..., i, 2] = states[..., p[2]] if team.has_altitude(i) else team.altitudes[i]
    return out


def integrate(x0: np.ndarray, U: np.ndarray, dt: float, team: Team) -> np.ndarray:
    """States ``X`` (K+1, n) from ``X[0] = x0`` by ``X[k+1] = team_step(X[k], U[k], dt, team)``.

    :func:`~estimation.models.team_step`'s own composition
    (:func:`~estimation.models.step_vehicles`, each vehicle's ``step`` reading
    ``X[k]`` and writing its block of ``X[k+1]``), called on one row at a time
    without the batching wrappers: the same bits, about 15 times faster on the
    thesis preset's 1400 steps, which every plan's construction re-integrates.
    ``U`` is (K, q) [the team's controls], ``dt`` [s].
    """
    U = np.asarray(U, dtype=float)
    X = np.empty((len(U) + 1, team.state_dim))
    X[0] = x0
    for k in range(len(U)):
        X[k + 1] = X[k]
        step_vehicles(X[k], U[k], dt, team, X[k + 1])
    return X


class TrajectoryError(ValueError):
    """A trajectory violates the scenario (bounds, obstacles, separation, limits)."""


@dataclass(frozen=True)
class Trajectory:
    """Nominal joint motion of the vehicles.

    Attributes
    ----------
    dt : float
        Step [s].
    states : ndarray, shape (K+1, 3N)
        Nominal joint states [m, m, rad, …].
    controls : ndarray, shape (K, 2N)
        Commanded controls [m/s, rad/s, …].
    arrival_step : tuple of int
        Step at which each vehicle reaches its end point (≤ K), N values.
    planner : str
        Name of the planner that produced it.
    team : Team or None
        The vehicles; ``None``: all unicycles (``states`` (K+1, 3N)).
    """

    dt: float
    states: np.ndarray
    controls: np.ndarray
    arrival_step: tuple[int, ...]
    planner: str = ""
    team: Team | None = None

    def __post_init__(self) -> None:
        dt = self.dt
        if isinstance(dt, bool) or not isinstance(dt, int | float | np.floating | np.integer):
            raise TrajectoryError(f"expected dt as a positive finite number [s], got {dt!r}")
        if not (np.isfinite(dt) and dt > 0):
            raise TrajectoryError(f"expected dt as a positive finite number [s], got {dt!r}")
        # Copies: freezing below must not make the caller's arrays read-only.
        X = np.array(self.states, dtype=float)
        U = np.array(self.controls, dtype=float)
        team = self.team
        if team is not None and not isinstance(team, Team):
            raise TrajectoryError(f"expected team as an estimation.models.Team, got {team!r}")
        if team is None:
            per = layout.STATE_PER_VEHICLE
            if X.ndim != 2 or X.shape[1] < per or X.shape[1] % per or X.shape[0] < 2:
                raise TrajectoryError(f"expected states with shape (K+1, 3N), K ≥ 1, got {X.shape}")
            n, nu = layout.vehicles_of(X), layout.control_dim(layout.vehicles_of(X))
        else:
            if X.ndim != 2 or X.shape[1] != team.state_dim or X.shape[0] < 2:
                raise TrajectoryError(
                    f"expected states with shape (K+1, {team.state_dim}), K ≥ 1, got {X.shape}"
                )
            n, nu = team.size, team.control_dim
        if U.shape != (X.shape[0] - 1, nu):
            raise TrajectoryError(
                f"expected controls with shape {(X.shape[0] - 1, nu)}, got {U.shape}"
            )
        arrival = self.arrival_step
        if isinstance(arrival, str | bytes) or not hasattr(arrival, "__len__"):
            raise TrajectoryError(
                f"expected arrival_step as {n} step numbers, one per vehicle, got {arrival!r}"
            )
        if len(arrival) != n:
            raise TrajectoryError(
                f"expected {n} arrival steps, one per vehicle of the states, "
                f"got {len(arrival)}: {tuple(arrival)}"
            )
        whole = [isinstance(a, int | np.integer) and not isinstance(a, bool) for a in arrival]
        if not all(whole):
            raise TrajectoryError(f"expected arrival steps as integers, got {tuple(arrival)}")
        if not (np.isfinite(X).all() and np.isfinite(U).all()):
            raise TrajectoryError("states and controls must be finite")
        if not all(0 <= int(a) <= X.shape[0] - 1 for a in arrival):
            raise TrajectoryError(
                f"expected arrival steps in [0, {X.shape[0] - 1}], got {tuple(arrival)}"
            )
        X.setflags(write=False)
        U.setflags(write=False)
        object.__setattr__(self, "states", X)
        object.__setattr__(self, "controls", U)
        object.__setattr__(self, "dt", float(dt))
        object.__setattr__(self, "arrival_step", tuple(int(a) for a in arrival))

    # ------------------------------------------------------------------ derived
    @property
    def steps(self) -> int:
        """Number of steps K."""
        return self.controls.shape[0]

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles N."""
        return len(self.arrival_step)

    @property
    def t(self) -> np.ndarray:
        """Time stamps ``k dt``, shape (K+1,) [s]."""
        return np.arange(self.steps + 1) * self.dt

    @property
    def arrival_time(self) -> tuple[float, ...]:
        """Arrival time of each vehicle [s]."""
        return tuple(a * self.dt for a in self.arrival_step)

    def moving(self) -> np.ndarray:
        """``(K, N)`` bool: vehicle i is under way during step k (before its arrival)."""
        k = np.arange(self.steps)[:, None]
        return k < np.asarray(self.arrival_step)[None, :]

    def deadline_met(self, scenario: Scenario) -> bool:
        """Every vehicle arrives by the scenario horizon (to within half a step)."""
        return max(self.arrival_time) <= scenario.horizon + 0.5 * self.dt

    @property
    def vehicles(self) -> Team:
        """The team (all unicycles when ``team`` is ``None``)."""
        return Team.uniform(self.n_vehicles) if self.team is None else self.team

    @property
    def is_planar(self) -> bool:
        """Every vehicle's position is 2-D (no airplane)."""
        return not any(self.vehicles.has_altitude(i) for i in range(self.n_vehicles))

    def joint_positions(self) -> np.ndarray:
        """Nominal positions of every vehicle, shape (K+1, N, 2) [m], or (K+1, N, 3) in 3-D.

        In 3-D (a team with an airplane) a ground vehicle's z is its known altitude
        (:func:`team_positions`).
        """
        if self.is_planar:
            return layout.positions(self.states)
        return team_positions(self.states, self.vehicles)

    def positions(self, vehicle: int) -> np.ndarray:
        """Nominal positions of one vehicle, shape (K+1, 2) [m] (3 columns for an airplane)."""
        return self.states[:, list(self.vehicles.position_idx(vehicle))]

    # ------------------------------------------------------------------ build
    @classmethod
    def from_positions(
        cls,
        dt: float,
        paths: tuple[np.ndarray, ...],
        planner: str = "",
        headings: tuple[float, ...] | None = None,
        team: Team | None = None,
    ) -> Trajectory:
        """Build a trajectory from each vehicle's positions at successive steps.

        Each step's heading is the chord direction ``atan2(Δy, Δx)`` and its speed
        ``‖Δp‖ / dt``, so the Euler kinematics pass exactly through the given
        points; the turn rate is the heading change over the step.  The shorter
        paths are padded with a hold (zero controls) up to the longest.  A path of
        one point is a vehicle that has arrived at step 0 and holds still.

        Parameters
        ----------
        dt : float
            Step [s].
        paths : tuple of N ndarray, shapes (n_i+1, 2)
            Positions [m] at steps 0..n_i; vehicle i arrives at step n_i.
        planner : str
            Name recorded in the trajectory.
        headings : tuple of N float, optional
            Start headings [rad]: the heading of a vehicle that never moves
            (default 0); a moving vehicle's headings are its chords'.
        team : Team, optional
            The vehicles (default all unicycles).  An airplane's path has three
            columns ``(x, y, z)``: its speed and heading are those of the
            horizontal chord, its climb rate ``Δz / dt``.
        """
        arrival = tuple(len(p) - 1 for p in paths)
        if min(arrival) < 0 or max(arrival) < 1:
            raise TrajectoryError(
                "expected each vehicle path to have a point and one path two points or more, "
                f"got paths of {[len(p) for p in paths]} points"
            )
        if headings is not None and len(headings) != len(paths):
            raise TrajectoryError(f"expected {len(paths)} start headings, got {len(headings)}")
        K = max(arrival)
        planar = team is None
        team = Team.uniform(len(paths)) if team is None else team
        if team.size != len(paths):
            raise TrajectoryError(f"expected {team.size} paths for the team, got {len(paths)}")
        X = np.zeros((K + 1, team.state_dim))
        U = np.zeros((K, team.control_dim))
        soff, coff = team.state_offsets, team.control_offsets
        speed, turn = coff, coff + 1  # speed and turn rate: every model's first two controls
        for i, p in enumerate(paths):
            p = np.asarray(p, dtype=float)
            dims = len(team.position_idx(i))
            if p.ndim != 2 or p.shape[1] != dims:
                raise TrajectoryError(
                    f"expected vehicle {i + 1}'s path with {dims} columns, got shape {p.shape}"
                )
            n = arrival[i]
            d = np.diff(p[:, :2], axis=0)
            chord = np.hypot(d[:, 0], d[:, 1])
            heading = np.arctan2(d[:, 1], d[:, 0])
            # A zero-length chord has no direction: keep the previous heading (a
            # leading pause takes the first direction of travel).  Filled before
            # unwrapping, so that a pause cannot insert a spurious 2π turn.
            still = chord < 1e-12
            rest = 0.0 if headings is None else float(headings[i])
            first = heading[np.argmax(~still)] if not still.all() else rest
            for k in np.flatnonzero(still):
                heading[k] = heading[k - 1] if k > 0 else first
            heading = np.unwrap(heading)
            # θ_0..θ_n: the last chord's heading held at arrival; at rest from step 0
            theta = np.concatenate([heading, heading[-1:]]) if n else np.array([rest])
            a = int(soff[i])
            pose = slice(a, a + team.models[i].state_dim())
            X[: n + 1, [a + q for q in team.models[i].position]] = p
            X[: n + 1, team.heading_idx(i)] = theta
            X[n + 1 :, pose] = X[n, pose]
            U[:n, speed[i]] = chord / dt
            U[:n, turn[i]] = np.diff(theta) / dt
            if dims == 3:  # the climb rate: the model's third control
                U[:n, coff[i] + 2] = np.diff(p[:, 2]) / dt
        # Re-integrate so X[k+1] = f(X[k], U[k]) holds to round-off exactly.
        return cls(
            dt=dt,
            states=integrate(X[0], U, dt, team),
            controls=U,
            arrival_step=arrival,
            planner=planner,
            team=None if planar else team,
        )

    # ------------------------------------------------------------------ checks
    def check_fits(self, scenario: Scenario) -> None:
        """A ValueError unless the trajectory has the scenario's vehicles and ``dt``."""
        if self.n_vehicles != scenario.n_vehicles:
            raise ValueError(
                f"expected a trajectory of the scenario's {scenario.n_vehicles} vehicles, "
                f"got {self.n_vehicles}"
            )
        if not np.isclose(self.dt, scenario.dt, rtol=1e-9, atol=0.0):
            raise ValueError(
                f"expected a trajectory on the scenario's dt {scenario.dt} s, got {self.dt} s"
            )

    def violations(self, scenario: Scenario) -> list[str]:
        """Every way this trajectory breaks the scenario, as readable lines (empty if none).

        Checks each sample against :class:`~planner.problem.geometry.FreeSpace`
        (workspace, obstacles with their boundary, ``min_separation``), then speed ≤
        scenario speed, |turn rate| ≤ limit, and ``X[k+1]`` equal to the Euler step
        of ``X[k]`` under ``U[k]``.  Whether it ends in the goal disks is
        :meth:`goal_misses`.
        """
        same = self.vehicles == scenario.team
        free = derive(scenario).free if same else FreeSpace(scenario, self.vehicles)
        out = [str(v) for v in free.violations(self.joint_positions())]
        X, U = self.states, self.controls
        team = self.vehicles
        coff = team.control_offsets
        for i in range(self.n_vehicles):
            v = U[:, coff[i]]
            if (v > scenario.speed * (1 + LIMIT_RTOL)).any() or (v < 0).any():
                out.append(f"vehicle {i + 1} speed outside [0, {scenario.speed}] m/s")
            w = np.abs(U[:, coff[i] + 1])
            if (w > scenario.max_turn_rate * (1 + LIMIT_RTOL)).any():
                out.append(
                    f"vehicle {i + 1} turn rate {w.max():.4g} rad/s exceeds "
                    f"{scenario.max_turn_rate} rad/s"
                )
            if team.has_altitude(i):  # |ż| ≤ v sin γ_max, sample by sample (the model's limit)
                climb = np.abs(U[:, coff[i] + 2])
                limit = scenario.control_limits(i, v)[:, 2]
                over = climb > limit * (1 + LIMIT_RTOL) + 1e-12
                if over.any():
                    k = int(np.argmax(over))
                    out.append(
                        f"vehicle {i + 1} climb rate {climb[k]:.4g} m/s at step {k} exceeds "
                        f"speed × sin(max_pitch) = {limit[k]:.4g} m/s"
                    )
        err = np.abs(team_step(X[:-1], U, self.dt, team) - X[1:]).max()
        if err > KINEMATIC_ATOL:
            out.append(f"states inconsistent with the kinematics (max mismatch {err:.3g})")
        return out

    def goal_misses(self, scenario: Scenario) -> list[str]:
        """Vehicles that are not within ``goal_tolerance`` of their goal at their arrival step."""
        goals = scenario.goals if self.is_planar else scenario.goal_points()
        end = self.joint_positions()[np.asarray(self.arrival_step), np.arange(self.n_vehicles)]
        gap = np.linalg.norm(end - goals, axis=-1)
        return [
            f"vehicle {i + 1} arrives {gap[i]:.4g} m from its goal, outside "
            f"goal_tolerance {scenario.goal_tolerance:g} m"
            for i in np.flatnonzero(gap > scenario.goal_tolerance * (1 + LIMIT_RTOL))
        ]

    def validate(self, scenario: Scenario) -> None:
        """Raise :class:`TrajectoryError` listing every violation of ``scenario``."""
        problems = self.violations(scenario)
        if problems:
            raise TrajectoryError(f"{self.planner or 'trajectory'}: " + "; ".join(problems))

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """The ``trajectory.json`` mapping (the output contract, docs/outputs.md)."""
        return {
            "planner": self.planner,
            "dt": self.dt,
            "t": self.t.tolist(),
            "states": self.states.tolist(),
            "controls": self.controls.tolist(),
            "arrival_step": list(self.arrival_step),
        } | (
            {}
            if self.team is None
            else {
                "models": [m.name for m in self.team.models],
                "altitudes": list(self.team.altitudes),
            }
        )

    @classmethod
    def from_dict(cls, data: dict) -> Trajectory:
        """Inverse of :meth:`to_dict`."""
        team = None
        if "models" in data:
            from estimation.models import model_class

            team = Team(
                tuple(model_class(str(m)) for m in data["models"]),
                tuple(data.get("altitudes", [0.0] * len(data["models"]))),
            )
        return cls(
            team=team,
            dt=float(data["dt"]),
            states=np.asarray(data["states"], dtype=float),
            controls=np.asarray(data["controls"], dtype=float),
            arrival_step=tuple(data["arrival_step"]),
            planner=str(data.get("planner", "")),
        )

    def save(self, path: str | Path) -> None:
        """Write ``trajectory.json``."""
        Path(path).write_text(json.dumps(self.to_dict()))

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save`."""
        return cls.from_dict(json.loads(Path(path).read_text()))


def extraction_time(scenario: Scenario) -> float:
    """Seconds [s] to build and check one plan of ``scenario``'s horizon and team, measured once.

    A planner's plan is built by :meth:`Trajectory.from_positions`, which re-integrates
    the controls step by step (:func:`integrate`, a few milliseconds for the thesis
    preset's 1400 steps), then checked (:meth:`Trajectory.violations`,
    :meth:`Trajectory.goal_misses`): a search keeps this much back for each plan it
    still has to build after its search, so that its ``plan`` call ends within its
    limit.  Measured on straight lines from the starts, once per horizon, team and
    number of obstacles (the first measurement also builds the scenario's free space:
    an over-estimate).
    """
    team = scenario.team
    key = (scenario.horizon_steps, team, len(scenario.obstacles))
    if key not in _EXTRACTION:
        K, step = scenario.horizon_steps, scenario.speed * scenario.dt
        paths = []
        for i, v in enumerate(scenario.vehicles):
            line = np.tile([float(v.start[q]) for q in team.models[i].position], (K + 1, 1))
            line[:, 0] += step * np.arange(K + 1)
            paths.append(line)
        t = time.perf_counter()
        plan = Trajectory.from_positions(
            scenario.dt, tuple(paths), team=None if scenario.is_planar else team
        )
        plan.violations(scenario), plan.goal_misses(scenario)
        _EXTRACTION[key] = time.perf_counter() - t
    return _EXTRACTION[key]


_EXTRACTION: dict[tuple, float] = {}
