"""The rollout cost: predicted final navigation error from :mod:`estimation.rollout`.

Along a nominal (noise-free) path the EKF covariance depends only on where the
vehicles are, so it can be propagated without simulating noise.  Tree nodes
keep the covariance at their time stamp; extending a node rolls the filter over
the new edge only (:meth:`RolloutCost.edge_rollout`, batched over candidates).

Candidates end at different times, so their covariances are not comparable as
they stand: a later node has had more time to drift but has less drift ahead.
The score of a candidate is therefore the **predicted final error**: each
vehicle's position RMSE ``sqrt(Pxx + Pyy)`` at its own arrival, where a vehicle
not yet arrived is carried on by :meth:`RolloutCost.to_go` along the straight
line to its goal at the scenario speed, on a coarse clock, with range updates.
That continuation is the cheapest path the vehicle can still take, so the
score is what the candidate would cost if the rest of the way were flown
straight; it is exact for vehicles that have arrived.  The scalar score is the
mean over the vehicles (or, with ``reduce = "max"``, the worst vehicle's:
:func:`~planner.costs.base.team_rmse`).

The continuation uses the same rollout on a coarse step ``Δ``: odometry noise
scaled by ``dt / Δ`` and range noise by ``Δ / dt`` keep the accumulated
dead-reckoning variance and the range information per second equal to the
fine clock's.

A whole plan is rated by :meth:`RolloutCost.evaluate`: the same score from the
compiled batch rollout along the flown trajectory (:func:`plan_variance`), which
is what the refiner and ``trajopt`` minimise and what the goal score of a tree
branch equals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np

from estimation.batch_rollout import arrival_variance
from estimation.layout import position_var
from estimation.rollout import FilterConfig, covariance_rollout
from planner.costs.base import COST_REDUCTIONS, Candidates, register_cost, team_rmse
from planner.costs.chord import chord_states
from planner.problem.derived import derive
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory


def plan_variance(trajectory: Trajectory, scenario: Scenario) -> np.ndarray:
    """Each vehicle's predicted position variance at its arrival, shape (N,) [m²].

    The compiled batch rollout (:func:`estimation.batch_rollout.arrival_variance`,
    about 0.5 ms for the thesis preset), which the tests hold to
    :func:`planner.evaluation.metrics.predicted_final_rmse` (the numpy rollout that
    metrics.json reports) at 1e-9.

    Raises
    ------
    ValueError
        A trajectory for another team size or clock than ``scenario``'s.
    """
    trajectory.check_fits(scenario)
    return arrival_variance(
        trajectory.states[None],
        trajectory.controls[None],
        trajectory.moving()[None],
        np.asarray(trajectory.arrival_step)[None],
        scenario.initial_covariance(),
        derive(scenario).config,
    )[0]


@dataclass(frozen=True)
class RolloutParams:
    """``[planners.<name>.cost]`` with ``mode = "rollout"`` (also under ``sampled``, ``gramian``).

    Attributes
    ----------
    to_go_step : float
        Coarse step of the straight-line continuation [s] (≥ the scenario's ``dt``).
    reduce : str
        How the vehicles' predicted final errors make one score: ``"mean"`` over
        the vehicles (the default, the thesis's) or ``"max"`` (the worst vehicle).
    """

    to_go_step: float = 2.0
    reduce: str = field(default="mean", metadata={"choices": COST_REDUCTIONS})

    def __post_init__(self) -> None:
        if not math.isfinite(self.to_go_step):
            raise ValueError(f"expected a finite to_go_step, got {self.to_go_step!r}")
        team_rmse(np.ones(1), self.reduce)  # the one check of ``reduce``


@register_cost("rollout")
@dataclass(frozen=True, eq=False)
class RolloutCost:
    """Covariance rollouts and the predicted final error for one scenario.

    Parameters
    ----------
    scenario : Scenario
        Noise, sensors, speed, goals and tolerance.
    to_go_step : float
        Coarse step Δ of the straight-line continuation [s] (≥ ``dt``).
    goals : ndarray, shape (N, 2), optional
        Where the continuation flies (default: the scenario's goals) [m].
    tolerance : float, optional
        Radius of the goal disks for the continuation (default: ``goal_tolerance``) [m].
    reduce : str
        How the vehicles' predicted final RMSEs make one score: ``"mean"`` or
        ``"max"`` (:data:`~planner.costs.base.COST_REDUCTIONS`).
    """

    name: ClassVar[str]
    unit: ClassVar[str] = " m"
    result_key: ClassVar[str | None] = None
    Params: ClassVar[type] = RolloutParams

    scenario: Scenario
    to_go_step: float = 2.0
    goals: np.ndarray | None = field(default=None, repr=False)
    tolerance: float | None = None
    reduce: str = "mean"

    def __post_init__(self) -> None:
        if not self.to_go_step >= self.scenario.dt:
            raise ValueError(f"expected to_go_step ≥ dt, got {self.to_go_step!r}")
        self.params()  # its checks
        if self.goals is None:
            object.__setattr__(self, "goals", np.asarray(self.scenario.goals, dtype=float))
        if self.tolerance is None:
            object.__setattr__(self, "tolerance", float(self.scenario.goal_tolerance))

    @classmethod
    def from_params(cls, scenario: Scenario, params: RolloutParams) -> RolloutCost:
        """Built from its parameters."""
        return cls(scenario, to_go_step=params.to_go_step, reduce=params.reduce)

    def params(self) -> RolloutParams:
        """Its parameters (the inverse of :meth:`from_params`)."""
        return RolloutParams(to_go_step=self.to_go_step, reduce=self.reduce)

    def evaluate(self, trajectory: Trajectory) -> float:
        """Predicted final RMSE of a plan, :attr:`reduce` over vehicles [m].

        Raises
        ------
        ValueError
            A trajectory for another team size or clock than the scenario's.
        """
        return float(self.score_variances(plan_variance(trajectory, self.scenario)))

    def score_variances(self, final_var: np.ndarray) -> np.ndarray:
        """The score of predicted arrival variances ``(..., N)`` [m²]: :attr:`reduce` of √."""
        return team_rmse(final_var, self.reduce)

    def with_goals(self, goals: np.ndarray, tolerance: float) -> RolloutCost:
        """The same cost with the continuation aimed at ``goals`` within ``tolerance``."""
        return replace(self, goals=np.asarray(goals, dtype=float), tolerance=float(tolerance))

    @property
    def config(self) -> FilterConfig:
        """The fine-clock filter configuration."""
        return derive(self.scenario).config

    # ------------------------------------------------------------------ the tree's protocol
    def edge_rollout(self, P0: np.ndarray, positions: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Covariance at every sample of candidate edges, batched.

        Parameters
        ----------
        P0 : ndarray, shape (c, 3N, 3N)
            Covariance at each edge's first sample (the parent node).
        positions : ndarray, shape (c, m+1, N, 2), or (c, m+1, N, 3) in 3-D
            Sampled positions; edges shorter than ``m`` are padded with holds.
        moving : ndarray of bool, shape (c, m, N)

        Returns
        -------
        ndarray, shape (c, m+1, 3N, 3N)
        """
        states, controls = chord_states(positions, moving, self.scenario.dt, self.scenario.team)
        return covariance_rollout(states, controls, P0, self.config, moving, history=True)

    def root_state(self, positions: np.ndarray) -> None:
        """No statistic along the branch."""
        return None

    def edge_state(self, parent_state: None, positions: np.ndarray, steps: np.ndarray) -> None:
        """No statistic along the branch."""
        return None

    def final_var(
        self, candidates: Candidates, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Each vehicle's predicted position variance at its arrival, shape (c, N) [m²]."""
        c = candidates
        return self.predicted_final_var(c.end_positions(), c.cov, c.arrived, c.arrival_var)

    def candidate_scores(
        self, candidates: Candidates, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Predicted final RMSE, :attr:`reduce` over vehicles [m], shape (c,)."""
        return self.score_variances(self.final_var(candidates, rng))

    def goal_scores(self, arrival_var: np.ndarray, state: np.ndarray | None) -> np.ndarray:
        """Predicted final RMSE of goal branches, :attr:`reduce` over vehicles [m], shape (g,)."""
        return self.score_variances(arrival_var)

    # ------------------------------------------------------------------ the continuation
    def straight_on(
        self, positions: np.ndarray, arrived: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Coarse straight-line continuation of every vehicle to its goal disk.

        Returns ``path`` (c, n+1, N, 2) [m], ``moving`` (c, n, N) and the coarse
        step of each vehicle's arrival (c, N), or ``None`` when all have arrived.
        In 3-D (positions and goals ``(…, N, 3)``) the vehicles fly the straight
        line to the goal point at the horizontal speed, ``remaining`` being the
        horizontal way into the goal disk (the climb rate is not bounded here).
        """
        delta = self.goals[None] - positions  # (c, N, 2 or 3)
        dist = np.linalg.norm(delta[..., :2], axis=-1)  # horizontal
        remaining = np.where(arrived, 0.0, np.maximum(dist - self.tolerance, 0.0))
        direction = delta / np.maximum(dist, 1e-9)[..., None]
        travel = self.scenario.speed * self.to_go_step
        n = int(np.ceil(remaining.max() / travel)) if remaining.size else 0
        if n == 0:
            return None
        s = np.minimum(np.arange(n + 1)[None, :, None] * travel, remaining[:, None, :])
        path = positions[:, None] + s[..., None] * direction[:, None]  # (c, n+1, N, 2 or 3)
        moving = np.arange(n)[None, :, None] * travel < remaining[:, None, :]
        k = np.ceil(remaining / travel - 1e-9).astype(int)  # (c, N): step of arrival
        return path, moving, k

    def to_go(self, positions: np.ndarray, P: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """Predicted position variance of each vehicle at its arrival, flying straight on.

        Parameters
        ----------
        positions : ndarray, shape (c, N, 2), or (c, N, 3) in 3-D
            Current positions [m].
        P : ndarray, shape (c, 3N, 3N)
            Current covariance.
        arrived : ndarray of bool, shape (c, N)
            Vehicles already at their goal (their variance is not wanted; returned NaN).

        Returns
        -------
        ndarray, shape (c, N)
            ``Pxx + Pyy`` (``+ Pzz`` for an airplane) at each vehicle's arrival [m²];
            NaN where ``arrived``.
        """
        team = self.scenario.team
        var_of = position_var if positions.shape[-1] == 2 else team.position_var
        straight = self.straight_on(positions, arrived)
        if straight is None:
            return np.where(arrived, np.nan, var_of(P))
        path, moving, k = straight
        states, controls = chord_states(path, moving, self.to_go_step, team)
        hist = covariance_rollout(
            states, controls, P, self.config.on_clock(self.to_go_step), moving, history=True
        )
        var = var_of(hist)  # (c, n+1, N)
        out = np.take_along_axis(var, k[:, None, :], axis=1)[:, 0, :]
        return np.where(arrived, np.nan, out)

    def predicted_final_var(
        self,
        positions: np.ndarray,
        P: np.ndarray,
        arrived: np.ndarray,
        arrival_var: np.ndarray,
    ) -> np.ndarray:
        """Each vehicle's predicted position variance at its arrival, shape (c, N) [m²].

        Vehicles that have arrived contribute ``arrival_var``; the others are carried
        on by :meth:`to_go`.
        """
        if arrived.all():
            return np.asarray(arrival_var, dtype=float)
        return np.where(arrived, arrival_var, self.to_go(positions, P, arrived))
