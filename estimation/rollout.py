"""Covariance-only EKF rollout along nominal trajectories: the planners' cost engine.

Along a planned (noise-free) trajectory the EKF's covariance depends only on the
states where the Jacobians are evaluated.  Evaluating them at the nominal states
gives the filter's predicted covariance without simulating any noise, and the
same code, batched over a leading axis, scores many candidate edges at once.
It runs the compiled ``rollout_run`` (:mod:`estimation.compiled_kernels`): the
scenario's filter, vehicle models and sensor kinds, the same parts as the Monte
Carlo kernel and the refiner's batch rollout; there is no second filter.  (The
plain-numpy form it is held to is :func:`estimation.testing.numpy_rollout`.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from estimation import compiled, filters, layout, threads
from estimation.models import Team
from estimation.sensors import SensorSuite


@dataclass(frozen=True)
class FilterConfig:
    """What the filter knows about the clock, the odometry noise and the sensors.

    Attributes
    ----------
    dt : float
        Step [s].
    control_cov : ndarray, shape (2N, 2N)
        Odometry noise Σu, e.g. diag(σv², σω², σv², σω²) for two vehicles.
    sensors : SensorSuite
        Measurement rows, their noise and ``max_range``.
    team : Team, optional
        The vehicle models; default all unicycles (N from ``control_cov``).
    filter : str
        The registered filter (:mod:`estimation.filters`) every engine runs;
        default ``"ekf"``.
    """

    dt: float
    control_cov: np.ndarray
    sensors: SensorSuite
    team: Team | None = None
    filter: str = filters.DEFAULT

    def __post_init__(self) -> None:
        if isinstance(self.dt, bool) or not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"expected dt as a positive finite number [s], got {self.dt!r}")
        Q = np.asarray(self.control_cov, dtype=float)
        if Q.ndim != 2 or Q.shape[0] != Q.shape[1]:
            raise ValueError(f"expected control_cov with shape (2N, 2N), got {Q.shape}")
        if self.team is None:
            n = layout.vehicles_in_control(Q.shape[0])
        else:
            n = self.team.size if isinstance(self.team, Team) else 0
        if not isinstance(self.sensors, SensorSuite):
            raise ValueError(
                f"expected sensors as a SensorSuite, got {type(self.sensors).__name__}"
            )
        if self.sensors.vehicles_needed > n:
            raise ValueError(
                f"the sensors measure vehicle {self.sensors.vehicles_needed - 1}, "
                f"but control_cov is for {n} vehicles"
            )
        object.__setattr__(self, "control_cov", Q)
        team = Team.uniform(n) if self.team is None else self.team
        if not isinstance(team, Team) or team.control_dim != Q.shape[0]:
            raise ValueError(
                f"expected a team whose controls match control_cov {Q.shape}, got {self.team!r}"
            )
        object.__setattr__(self, "team", team)
        filters.get(self.filter).check_team(team)  # a ValueError naming the choices

    @property
    def vehicles(self) -> int:
        """Team size N."""
        return self.team.size

    @property
    def meas_cov(self) -> np.ndarray:
        """Measurement noise R of the suite, shape (m, m)."""
        return self.sensors.covariance()

    @property
    def measurement_dim(self) -> int:
        """Rows m of one measurement."""
        return self.sensors.dim

    @property
    def use_bearing(self) -> bool:
        """Bearings measured (a :class:`~estimation.sensors.Bearing` in the suite)."""
        return self.sensors.use_bearing

    @property
    def max_range(self) -> float:
        """Rows are measured only while their pair's distance is ≤ this [m]."""
        return self.sensors.max_range

    def on_clock(self, step: float) -> FilterConfig:
        """The same filter on a coarser clock ``step`` [s] with the same information per second.

        Odometry noise is scaled by ``dt / step`` (the accumulated dead-reckoning
        variance per second is kept) and measurement noise by ``step / dt`` (the
        information per second of one update per step is kept).
        """
        return replace(
            self,
            dt=step,
            control_cov=self.control_cov * (self.dt / step),
            sensors=self.sensors.scaled(step / self.dt),
        )

    def step_control_cov(self, moving: np.ndarray) -> np.ndarray:
        """Σu for one step with odometry noise only on moving vehicles.

        ``moving`` has shape (..., N) (bool); the result (..., q, q) (q = 2N for unicycles).
        """
        per = [m.control_dim() for m in self.team.models]
        scale = np.repeat(np.asarray(moving, dtype=float), per, axis=-1)
        return self.control_cov * (scale[..., :, None] * scale[..., None, :])


def covariance_rollout(
    states: np.ndarray,
    controls: np.ndarray,
    P0: np.ndarray,
    config: FilterConfig,
    moving: np.ndarray | None = None,
    history: bool = False,
) -> np.ndarray:
    """Propagate the EKF covariance along nominal trajectories with updates at each step.

    For k = 0..K−1: ``P ← F P Fᵀ + G Σu Gᵀ`` with ``F, G`` at ``(X[k], U[k])``
    (eq. 3.16–3.18), then a Joseph update with ``H`` at ``X[k+1]`` (eq. 3.20)
    on the rows whose nominal pair distance is within ``max_range`` and above
    the gating threshold (:meth:`~estimation.sensors.SensorSuite.usable`).

    Parameters
    ----------
    states : ndarray, shape (..., K+1, 3N)
        Nominal joint states.
    controls : ndarray, shape (..., K, 2N)
        Nominal controls.
    P0 : ndarray, shape (..., 3N, 3N)
        Covariance at ``states[..., 0, :]``.
    config : FilterConfig
        Noise and sensors.
    moving : ndarray of bool, shape (..., K, N), optional
        Which vehicle is under way at each step (no odometry noise while holding);
        all moving when omitted.
    history : bool
        Return every covariance ``(..., K+1, 3N, 3N)`` instead of the last ``(..., 3N, 3N)``.

    Raises
    ------
    ValueError
        Shapes that do not fit one another or the configuration's N vehicles.
    """
    X = np.asarray(states, dtype=float)
    U = np.asarray(controls, dtype=float)
    N = config.vehicles
    n, c = config.team.state_dim, config.team.control_dim
    if X.ndim < 2 or U.ndim < 2 or X.shape[-1] != n or U.shape[-1] != c:
        raise ValueError(
            f"expected states (..., K+1, {n}) and controls (..., K, {c}) for the "
            f"configuration's {N} vehicles, got {X.shape} and {U.shape}"
        )
    K = U.shape[-2]
    if X.shape[-2] != K + 1:
        raise ValueError(f"expected states with {K + 1} rows for {K} controls, got {X.shape[-2]}")
    if np.ndim(P0) < 2 or np.shape(P0)[-2:] != (n, n):
        raise ValueError(f"expected P0 (..., {n}, {n}), got {np.shape(P0)}")
    if moving is not None and np.shape(moving)[-2:] != (K, N):
        raise ValueError(f"expected moving (..., {K}, {N}), got {np.shape(moving)}")
    mlead = () if moving is None else np.shape(moving)[:-2]
    lead = np.broadcast_shapes(X.shape[:-2], U.shape[:-2], np.shape(P0)[:-2], mlead)
    b = int(np.prod(lead, dtype=np.int64))
    mov = np.ones((K, N)) if moving is None else moving
    c_ = compiled.contiguous
    Xb = c_(np.broadcast_to(X, lead + X.shape[-2:]).reshape(b, K + 1, n), np.float64)
    Ub = c_(np.broadcast_to(U, lead + U.shape[-2:]).reshape(b, K, c), np.float64)
    Mb = c_(np.broadcast_to(mov, lead + (K, N)).reshape(b, K, N), np.float64)
    Pb = np.broadcast_to(np.asarray(P0, dtype=float), lead + (n, n)).reshape(b, n, n)
    Pb = c_(Pb, np.float64)
    Q = config.control_cov
    if np.any(Q != np.diag(np.diag(Q))):
        raise ValueError("expected a diagonal control_cov (independent odometry noise)")
    measured = c_(config.sensors.in_range(Xb[:, 1:], config.team), np.bool_)
    final = np.empty((b, n, n))
    hist = np.empty((b, K + 1, n, n)) if history else np.empty((0, 1, n, n))
    scratch = np.zeros((b, N))
    threads.over_range(
        compiled.kernels(config.filter).rollout_run, b,
        Xb, Ub, Mb, measured, np.zeros((b, N), np.int64), Pb,
        c_(np.sqrt(np.diag(Q)), np.float64),
        compiled.pack_rows(config.sensors, config.dt, config.team, config.filter),
        compiled.pack_team(config.team), scratch, scratch.copy(), final, hist,
    )  # fmt: skip
    if history:
        return hist.reshape(lead + (K + 1, n, n))
    return final.reshape(lead + (n, n))


def warm_up(filter_name: str = filters.DEFAULT) -> None:
    """Compile (first run after install) or load a filter's rollout kernel, on a two-step problem.

    Call before a planning clock starts: every cost rolls out the covariance.
    """
    config = FilterConfig(dt=0.1, control_cov=np.eye(4) * 1e-2, sensors=SensorSuite.from_names(
        ("range",)), filter=filter_name)  # fmt: skip
    X = np.zeros((3, 6))
    X[:, 0] = [0.0, 3.0, 6.0]
    X[:, 4] = 300.0
    U = np.tile([30.0, 0.0, 30.0, 0.0], (2, 1))
    covariance_rollout(X, U, np.eye(6), config, history=True)
