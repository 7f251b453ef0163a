"""The planners' cost: predicted final navigation error, built on :mod:`estimation.rollout`.

Along a nominal (noise-free) path the EKF covariance depends only on where the
vehicles are, so it can be propagated without simulating noise.  Tree nodes
keep the covariance at their time stamp; extending a node rolls the filter over
the new edge only (:meth:`CostModel.edge_rollout`, batched over candidates).

Candidates end at different times, so their covariances are not comparable as
they stand: a later node has had more time to drift but has less drift ahead.
The score of a candidate is therefore the **predicted final error**: each
vehicle's position RMSE ``sqrt(Pxx + Pyy)`` at its own arrival, where a vehicle
not yet arrived is carried on by :meth:`CostModel.to_go` along the straight
line to its goal at the scenario speed, on a coarse clock, with range updates.
That continuation is the cheapest path the vehicle can still take, so the
score is what the candidate would cost if the rest of the way were flown
straight; it is exact for vehicles that have arrived.  The scalar score is the
mean over the two vehicles.

The continuation uses the same rollout on a coarse step ``Δ``: odometry noise
scaled by ``dt / Δ`` and range noise by ``Δ / dt`` keep the accumulated
dead-reckoning variance and the range information per second equal to the
fine clock's.

In ``"gramian"`` mode (thesis chapter 3 as a planning signal) candidates are
scored instead by the observability of the initial positions along the whole
path: nodes accumulate the continuous-time Gramian ``W = Δt Σ_k J_kᵀ R⁻¹ J_k``
of :func:`estimation.observability.observability_gramian` along their branch,
a candidate adds its edge's samples and the same straight-line continuation to
the goals, and the score is :func:`estimation.observability.cost_from_gramian`
(``−λ_min`` or ``−λ_min/λ_max`` of the Gramian beyond the two translations;
lower is more observable).  The covariance is still rolled out, so the plan's
predicted error is reported in every mode.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from estimation.rollout import FilterConfig, covariance_rollout
from planner.problem.filtering import filter_config
from planner.problem.scenario import Scenario

COST_MODES = ("rollout", "sampled", "gramian")
GRAMIAN_MEASURES = ("min_eig", "inv_cond")


def position_var(P: np.ndarray) -> np.ndarray:
    """Position variance ``Pxx + Pyy`` of each vehicle, ``(..., 6, 6)`` → ``(..., 2)`` [m²]."""
    return np.stack([P[..., 0, 0] + P[..., 1, 1], P[..., 3, 3] + P[..., 4, 4]], axis=-1)


def chord_states(positions: np.ndarray, moving: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """Nominal states and controls through sampled positions, as :class:`Trajectory` builds them.

    Each step's heading is its chord direction, its speed the chord length over
    ``dt`` and its turn rate the heading change to the next step (see
    :meth:`planner.problem.trajectory.Trajectory.from_positions`), so the covariance
    rolled out here is the one the evaluator predicts along the final
    trajectory, and the states follow the Euler kinematics exactly.  While a
    vehicle holds it keeps its last heading.

    Parameters
    ----------
    positions : ndarray, shape (..., m+1, 2, 2)
        Positions of both vehicles at successive steps [m].
    moving : ndarray of bool, shape (..., m, 2)
        Vehicle under way during the step.
    dt : float
        Step [s].

    Returns
    -------
    states : ndarray, shape (..., m+1, 6)
    controls : ndarray, shape (..., m, 4)
    """
    d = np.diff(positions, axis=-3)  # (..., m, 2, 2)
    chord = np.hypot(d[..., 0], d[..., 1])
    heading = np.arctan2(d[..., 1], d[..., 0])
    # Holds keep the last heading under way: forward-fill over non-moving steps.
    steps = np.arange(moving.shape[-2])[:, None]
    last = np.maximum.accumulate(np.where(moving, steps, 0), axis=-2)
    heading = np.unwrap(np.take_along_axis(heading, last, axis=-2), axis=-2)
    theta = np.concatenate([heading, heading[..., -1:, :]], axis=-2)  # (..., m+1, 2)
    shape = positions.shape[:-2]
    states = np.zeros(shape + (6,))
    controls = np.zeros(shape[:-1] + (shape[-1] - 1, 4))
    for i in range(2):
        states[..., 3 * i : 3 * i + 2] = positions[..., i, :]
        states[..., 3 * i + 2] = theta[..., i]
        controls[..., 2 * i] = np.where(moving[..., i], chord[..., i] / dt, 0.0)
        controls[..., 2 * i + 1] = np.diff(theta[..., i], axis=-1) / dt
    return states, controls


@dataclass(frozen=True)
class CostModel:
    """Covariance rollouts and predicted final error for one scenario.

    Parameters
    ----------
    scenario : Scenario
        Noise, sensors, speed, goals and tolerance.
    to_go_step : float
        Coarse step Δ of the straight-line continuation [s].
    mode : str
        ``"rollout"``: the covariance rollout scores candidates.  ``"sampled"``:
        as in the thesis, simulated noisy EKF runs over each candidate edge
        (:meth:`sampled_var`) replace the predicted variance at the edge's end;
        the straight-line continuation is still the rollout's.  ``"gramian"``:
        the observability Gramian along the path scores them (:meth:`gramian_score`).
    sample_runs : int
        Monte Carlo runs per candidate in ``"sampled"`` mode.
    gramian_measure : str
        ``"min_eig"`` or ``"inv_cond"`` in ``"gramian"`` mode.
    """

    scenario: Scenario
    to_go_step: float = 2.0
    mode: str = "rollout"
    sample_runs: int = 20
    gramian_measure: str = "min_eig"

    def __post_init__(self) -> None:
        if self.mode not in COST_MODES:
            raise ValueError(f"expected cost mode in {COST_MODES}, got {self.mode!r}")
        if self.gramian_measure not in GRAMIAN_MEASURES:
            raise ValueError(
                f"expected gramian_measure in {GRAMIAN_MEASURES}, got {self.gramian_measure!r}"
            )
        if self.sample_runs < 2:
            raise ValueError(f"expected sample_runs ≥ 2, got {self.sample_runs!r}")
        if not self.to_go_step >= self.scenario.dt:
            raise ValueError(f"expected to_go_step ≥ dt, got {self.to_go_step!r}")

    @property
    def config(self) -> FilterConfig:
        """The fine-clock filter configuration."""
        return filter_config(self.scenario)

    def edge_rollout(self, P0: np.ndarray, positions: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Covariance at every sample of candidate edges, batched.

        Parameters
        ----------
        P0 : ndarray, shape (c, 6, 6)
            Covariance at each edge's first sample (the parent node).
        positions : ndarray, shape (c, m+1, 2, 2)
            Sampled positions; edges shorter than ``m`` are padded with holds.
        moving : ndarray of bool, shape (c, m, 2)

        Returns
        -------
        ndarray, shape (c, m+1, 6, 6)
        """
        states, controls = chord_states(positions, moving, self.scenario.dt)
        return covariance_rollout(states, controls, P0, self.config, moving, history=True)

    def sampled_var(
        self,
        P0: np.ndarray,
        positions: np.ndarray,
        moving: np.ndarray,
        at: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """Mean squared position error of simulated EKF runs over candidate edges.

        Each run starts from an estimate drawn from ``N(x, P0)`` at the edge's
        first sample and runs :func:`estimation.montecarlo.simulate` (truth,
        noisy odometry and ranges, the EKF) along the edge.

        Parameters
        ----------
        P0 : ndarray, shape (c, 6, 6)
        positions : ndarray, shape (c, M+1, 2, 2)
        moving : ndarray of bool, shape (c, M, 2)
        at : ndarray of int, shape (c, 2)
            Sample at which each vehicle's error is wanted (its arrival or the end).
        rng : numpy Generator

        Returns
        -------
        ndarray, shape (c, 2)
            Mean over ``sample_runs`` runs of ``‖p̂i − pi‖²`` at ``at`` [m²].
        """
        from estimation import montecarlo

        config = self.config
        m = 3 if config.use_bearing else 1
        out = np.empty(at.shape)
        for i in range(len(P0)):
            steps = int(at[i].max())
            states, controls = chord_states(positions[i, : steps + 1], moving[i, :steps], config.dt)
            draws = montecarlo.draw_noise(rng, self.sample_runs, steps, m)
            # P0 may be singular early on (4 noise inputs, 6 states): jitter for chol.
            jitter = 1e-9 * np.eye(6)
            res = montecarlo.simulate(
                states, controls, moving[i, :steps], (steps, steps), config, draws, P0[i] + jitter
            )
            out[i] = res.sq_error[:, at[i], [0, 1]].mean(axis=0)
        return out

    def _straight_on(
        self, positions: np.ndarray, arrived: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Coarse straight-line continuation of every vehicle to its goal disk.

        Returns ``path`` (c, n+1, 2, 2) [m], ``moving`` (c, n, 2) and the coarse
        step of each vehicle's arrival (c, 2), or ``None`` when all have arrived.
        """
        sc = self.scenario
        delta = sc.goals[None] - positions  # (c, 2, 2)
        dist = np.linalg.norm(delta, axis=-1)
        remaining = np.where(arrived, 0.0, np.maximum(dist - sc.goal_tolerance, 0.0))
        direction = delta / np.maximum(dist, 1e-9)[..., None]
        travel = sc.speed * self.to_go_step
        n = int(np.ceil(remaining.max() / travel)) if remaining.size else 0
        if n == 0:
            return None
        s = np.minimum(np.arange(n + 1)[None, :, None] * travel, remaining[:, None, :])
        path = positions[:, None] + s[..., None] * direction[:, None]  # (c, n+1, 2, 2)
        moving = np.arange(n)[None, :, None] * travel < remaining[:, None, :]
        k = np.ceil(remaining / travel - 1e-9).astype(int)  # (c, 2): step of arrival
        return path, moving, k

    def to_go(self, positions: np.ndarray, P: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """Predicted position variance of each vehicle at its arrival, flying straight on.

        Parameters
        ----------
        positions : ndarray, shape (c, 2, 2)
            Current positions [m].
        P : ndarray, shape (c, 6, 6)
            Current covariance.
        arrived : ndarray of bool, shape (c, 2)
            Vehicles already at their goal (their variance is not wanted; returned NaN).

        Returns
        -------
        ndarray, shape (c, 2)
            ``Pxx + Pyy`` at each vehicle's arrival [m²]; NaN where ``arrived``.
        """
        sc = self.scenario
        straight = self._straight_on(positions, arrived)
        if straight is None:
            return np.where(arrived, np.nan, position_var(P))
        path, moving, k = straight
        step = self.to_go_step
        coarse = replace(
            self.config,
            dt=step,
            control_cov=self.config.control_cov * (sc.dt / step),
            meas_cov=self.config.meas_cov * (step / sc.dt),
        )
        states, controls = chord_states(path, moving, step)
        hist = covariance_rollout(states, controls, P, coarse, moving, history=True)
        var = position_var(hist)  # (c, n+1, 2)
        out = np.take_along_axis(var, k[:, None, :], axis=1)[:, 0, :]
        return np.where(arrived, np.nan, out)

    # ------------------------------------------------------------------ gramian mode
    def sample_gramians(self, positions: np.ndarray, dt: float) -> np.ndarray:
        """Information ``dt · J_kᵀ R⁻¹ J_k`` of each sample, ``(..., 2, 2)`` → ``(..., 4, 4)``.

        ``J_k`` is the measurement's derivative with respect to the initial
        positions (:func:`estimation.observability.observability_gramian` of one
        sample); samples beyond ``max_range`` or with coincident vehicles add nothing.
        """
        from estimation.observability import observability_gramian

        X = np.zeros(positions.shape[:-2] + (1, 6))
        X[..., 0, [0, 1]] = positions[..., 0, :]
        X[..., 0, [3, 4]] = positions[..., 1, :]
        cfg = self.config
        return dt * observability_gramian(
            X,
            "range+bearing" if cfg.use_bearing else "range",
            meas_cov=cfg.meas_cov,
            max_range=cfg.max_range,
        )

    def edge_gramian(self, positions: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Gramian added by candidate edges: samples ``1..steps`` of each, ``(c, 4, 4)``."""
        W = self.sample_gramians(positions[:, 1:], self.scenario.dt)  # (c, M, 4, 4)
        use = np.arange(1, positions.shape[1])[None, :] <= steps[:, None]
        return np.einsum("cm,cmij->cij", use.astype(float), W)

    def gramian_score(
        self, W: np.ndarray, positions: np.ndarray, arrived: np.ndarray
    ) -> np.ndarray:
        """Gramian cost of candidates with accumulated ``W`` (c, 4, 4), flying straight on.

        The continuation's samples (coarse step, each vehicle holding once in its
        goal disk) are added before :func:`~estimation.observability.cost_from_gramian`.
        """
        from estimation.observability import cost_from_gramian

        straight = self._straight_on(positions, arrived)
        if straight is not None:
            W = W + self.sample_gramians(straight[0][:, 1:], self.to_go_step).sum(axis=1)
        return cost_from_gramian(W, self.gramian_measure)

    def predicted_final_var(
        self,
        positions: np.ndarray,
        P: np.ndarray,
        arrived: np.ndarray,
        arrival_var: np.ndarray,
    ) -> np.ndarray:
        """Each vehicle's predicted position variance at its arrival, shape (c, 2) [m²].

        Vehicles that have arrived contribute ``arrival_var``; the others are carried
        on by :meth:`to_go`.
        """
        if arrived.all():
            return np.asarray(arrival_var, dtype=float)
        return np.where(arrived, arrival_var, self.to_go(positions, P, arrived))

    @staticmethod
    def score(final_var: np.ndarray) -> np.ndarray:
        """Scalar cost: mean over vehicles of the predicted final RMSE [m], ``(c, 2)`` → (c,)."""
        return np.sqrt(final_var).mean(axis=-1)
