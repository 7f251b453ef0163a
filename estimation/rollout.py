"""Covariance-only EKF rollout along nominal trajectories: the planners' cost engine.

Along a planned (noise-free) trajectory the EKF's covariance depends only on the
states where the Jacobians are evaluated.  Evaluating them at the nominal states
gives the filter's predicted covariance without simulating any noise, and the
same code, batched over a leading axis, scores many candidate edges at once.
It reuses :mod:`estimation.ekf`'s covariance steps; there is no second filter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimation import ekf, layout, models


@dataclass(frozen=True)
class FilterConfig:
    """What the filter knows about noise and sensors.

    Attributes
    ----------
    dt : float
        Step [s].
    control_cov : ndarray, shape (4, 4)
        Odometry noise Σu = diag(σv², σω², σv², σω²).
    meas_cov : ndarray, shape (m, m)
        Measurement noise R.
    use_bearing : bool
        Bearings measured besides the range.
    max_range : float
        Measurements only while the (true or nominal) distance ≤ this [m].
    """

    dt: float
    control_cov: np.ndarray
    meas_cov: np.ndarray
    use_bearing: bool = False
    max_range: float = np.inf

    def step_control_cov(self, moving: np.ndarray) -> np.ndarray:
        """Σu for one step with odometry noise only on moving vehicles.

        ``moving`` has shape (..., 2) (bool); the result (..., 4, 4).
        """
        scale = np.repeat(np.asarray(moving, dtype=float), 2, axis=-1)  # (..., 4)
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
    when the nominal distance is within ``max_range`` and above the gating
    threshold.

    Parameters
    ----------
    states : ndarray, shape (..., K+1, 6)
        Nominal joint states.
    controls : ndarray, shape (..., K, 4)
        Nominal controls.
    P0 : ndarray, shape (..., 6, 6)
        Covariance at ``states[..., 0, :]``.
    config : FilterConfig
        Noise and sensors.
    moving : ndarray of bool, shape (..., K, 2), optional
        Which vehicle is under way at each step (no odometry noise while holding);
        all moving when omitted.
    history : bool
        Return every covariance ``(..., K+1, 6, 6)`` instead of the last ``(..., 6, 6)``.
    """
    X = np.asarray(states, dtype=float)
    U = np.asarray(controls, dtype=float)
    K = U.shape[-2]
    if X.shape[-2] != K + 1:
        raise ValueError(f"expected states with {K + 1} rows for {K} controls, got {X.shape[-2]}")
    F, G = models.pair_jacobians(X[..., :-1, :], U, config.dt)
    nxt = X[..., 1:, :]
    rho = models.range_model(nxt)
    active = (rho <= config.max_range) & (rho >= ekf.MIN_PREDICTED_RANGE)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = models.measurement_jacobian(nxt, config.use_bearing)
    H = np.where(active[..., None, None], H, 0.0)
    if moving is None:
        Q = config.control_cov
        Qk = None
    else:
        Qk = config.step_control_cov(moving)
    P = np.broadcast_to(np.asarray(P0, dtype=float), X.shape[:-2] + (6, 6)).copy()
    out = np.empty(X.shape[:-2] + (K + 1, 6, 6)) if history else None
    if history:
        out[..., 0, :, :] = P
    for k in range(K):
        q = Q if Qk is None else Qk[..., k, :, :]
        P = ekf.propagate_cov(P, F[..., k, :, :], G[..., k, :, :], q)
        _, P = ekf.gain_and_joseph(P, H[..., k, :, :], config.meas_cov)
        if history:
            out[..., k + 1, :, :] = P
    return out if history else P


#: Kept for callers not yet on :func:`estimation.layout.position_rmse`.
position_rmse = layout.position_rmse
