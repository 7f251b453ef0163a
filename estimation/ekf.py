"""Extended Kalman filter steps for a team of vehicles, batched over a leading axis.

The same pure functions serve one filter, a thousand Monte Carlo runs or a batch
of planner candidates: ``x`` has shape ``(..., 3N)`` and ``P`` ``(..., 3N, 3N)``.
The measurement is a :class:`~estimation.sensors.SensorSuite`.  Everything is
float64; gains are computed by solving with the innovation covariance, never by
inverting it; the covariance update is the Joseph form.
"""

from __future__ import annotations

import numpy as np

from estimation import layout, models, psd
from estimation.sensors import MIN_PREDICTED_RANGE, SensorSuite

__all__ = ["MIN_PREDICTED_RANGE", "gain_and_joseph", "predict", "propagate_cov", "update"]


def _checked(
    x: object, P: object, team: models.Team | None = None
) -> tuple[np.ndarray, np.ndarray, int]:
    """``x`` (..., n) and ``P`` (..., n, n) as float arrays, and N; else a ValueError.

    ``team`` default: all unicycles (n = 3N).
    """
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    n = layout.vehicles_of(x) if team is None else team.size
    d = layout.state_dim(n) if team is None else team.state_dim
    if x.shape[-1:] != (d,):
        raise ValueError(f"expected states (..., {d}) of the team, got {x.shape}")
    if P.ndim < 2 or P.shape[-2:] != (d, d):
        raise ValueError(f"expected a covariance (..., {d}, {d}) for x (..., {d}), got {P.shape}")
    return x, P, n


def symmetrize(P: np.ndarray) -> np.ndarray:
    """``(P + Pᵀ) / 2``: removes round-off asymmetry."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def predict(
    x: np.ndarray,
    P: np.ndarray,
    u: np.ndarray,
    dt: float,
    control_cov: np.ndarray,
    team: models.Team | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction with odometry as the input, thesis eq. 3.11 and 3.16–3.19.

    ``x⁻ = f(x, ũ)`` and ``P⁻ = F P Fᵀ + G Σu Gᵀ`` with ``F, G`` at the prior
    estimate ``x`` and the measured controls ``ũ``.

    Parameters
    ----------
    x : ndarray, shape (..., 3N)
        Prior estimate.
    P : ndarray, shape (..., 3N, 3N)
        Prior covariance.
    u : ndarray, shape (..., 2N)
        Measured controls [m/s, rad/s, …].
    dt : float
        Step [s].
    control_cov : ndarray, shape (..., 2N, 2N)
        Odometry noise covariance Σu for this step.
    team : Team, optional
        The vehicles (default all unicycles; a mixed team has per-vehicle sizes).

    Raises
    ------
    ValueError
        Shapes that do not fit one team of N vehicles ("expected …, got …").
    """
    x, P, n = _checked(x, P, team)
    Q = np.asarray(control_cov, dtype=float)
    c = layout.control_dim(n) if team is None else team.control_dim
    if Q.ndim < 2 or Q.shape[-2:] != (c, c):
        raise ValueError(f"expected control_cov (..., {c}, {c}) for {n} vehicles, got {Q.shape}")
    F, G = models.team_jacobians(x, u, dt, team)
    return models.team_step(x, u, dt, team), propagate_cov(P, F, G, control_cov)


def update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    sensors: SensorSuite,
    active: np.ndarray | bool = True,
    team: models.Team | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """EKF measurement update with a sensor suite, Joseph form.

    ``y = z − h(x⁻)`` (angle rows wrapped), ``S = H P Hᵀ + R``,
    ``K = P Hᵀ S⁻¹`` (by a solve), ``x⁺ = x⁻ + K y`` and
    ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ``.

    Rows that are not ``active``, or whose pair's predicted distance is below
    :data:`MIN_PREDICTED_RANGE` (gated), are left out (their ``H`` row and
    residual are zero, which leaves ``K``'s column zero); runs with no row left
    keep their prior exactly.

    Parameters
    ----------
    x, P : ndarray, shapes (..., 3N) and (..., 3N, 3N)
        Predicted estimate and covariance.
    z : ndarray, shape (..., m)
        Measurement in the suite's row order (e.g. ``[ρ, β12, β21]`` [m, rad, rad]).
    sensors : SensorSuite
        Model, noise ``R`` and wrapping of the rows.
    active : bool or ndarray of bool, broadcastable to (..., m)
        Which rows are measured (e.g. :meth:`SensorSuite.in_range` at the truth);
        a per-run mask of shape (...) must be given as ``mask[..., None]``.

    Returns
    -------
    x, P : updated estimate and covariance
    gated : ndarray of bool, shape (...)
        Runs where an active row was skipped because its pair's predicted
        distance was below the threshold.

    Raises
    ------
    ValueError
        Shapes that do not fit the state, the covariance and the suite's m rows.
    """
    x, P, n = _checked(x, P, team)
    if sensors.vehicles_needed > n:
        raise ValueError(
            f"expected a state of at least {sensors.vehicles_needed} vehicles for the sensors, "
            f"got {n}"
        )
    z = np.asarray(z, dtype=float)
    m = sensors.dim
    if z.ndim < 1 or z.shape[-1] != m:
        raise ValueError(f"expected a measurement (..., {m}) for the suite's rows, got {z.shape}")
    h = sensors.h(x, team)
    mask = np.asarray(active, dtype=bool)
    try:
        on = np.broadcast_to(mask, h.shape)
    except ValueError:
        raise ValueError(
            f"expected active rows broadcastable to {h.shape}, got {mask.shape}"
        ) from None
    close = sensors.gated(x, team)
    use = on & ~close
    H = np.where(use[..., None], sensors.jacobian(x, team), 0.0)
    y = np.where(use, sensors.residual(z, h), 0.0)
    K, P_new = gain_and_joseph(P, H, sensors.covariance())
    P_new = psd.keep_psd(P_new, P, H)  # floor when a row exhausted float64 (estimation.psd)
    x_new = x + (K @ y[..., None])[..., 0]
    ok = use.any(axis=-1)
    x_out = np.where(ok[..., None], x_new, x)
    P_out = np.where(ok[..., None, None], P_new, P)
    return x_out, P_out, (on & close).any(axis=-1)


def propagate_cov(
    P: np.ndarray, F: np.ndarray, G: np.ndarray, control_cov: np.ndarray
) -> np.ndarray:
    """Covariance prediction ``P⁻ = F P Fᵀ + G Σu Gᵀ`` (eq. 3.17–3.18), batched."""
    # P = F P F' + G Σu G', symmetrized against round-off
    return symmetrize(F @ P @ np.swapaxes(F, -1, -2) + G @ control_cov @ np.swapaxes(G, -1, -2))


def gain_and_joseph(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kalman gain and Joseph-form covariance update, batched.

    ``S = H P Hᵀ + R``, ``K = P Hᵀ S⁻¹`` (solved, not inverted) and
    ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ``, symmetrized.  A zero row of ``H`` leaves ``P``
    unchanged, which is how gated runs are carried through a batch.

    Returns
    -------
    K : ndarray, shape (..., 3N, m)
    P : ndarray, shape (..., 3N, 3N)
    """
    PHt = P @ np.swapaxes(H, -1, -2)
    S = H @ PHt + R
    # K = P H' S^-1, computed as K' = S^-1 (H P) since S and P are symmetric
    K = np.swapaxes(np.linalg.solve(S, np.swapaxes(PHt, -1, -2)), -1, -2)
    I_KH = np.eye(P.shape[-1]) - K @ H
    # P = (I-KH) P (I-KH)' + K R K'
    P_new = I_KH @ P @ np.swapaxes(I_KH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
    return K, symmetrize(P_new)
