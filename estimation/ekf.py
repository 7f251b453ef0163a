"""Extended Kalman filter steps for the vehicle pair, batched over a leading axis.

The same pure functions serve one filter, a thousand Monte Carlo runs or a batch
of planner candidates: ``x`` has shape ``(..., 6)`` and ``P`` ``(..., 6, 6)``.
Everything is float64; gains are computed by solving with the innovation
covariance, never by inverting it; the covariance update is the Joseph form.
"""

from __future__ import annotations

import numpy as np

from estimation import models

#: Updates whose predicted range is below this are skipped (ρ = 0 makes H undefined) [m].
MIN_PREDICTED_RANGE = 1e-6


def symmetrize(P: np.ndarray) -> np.ndarray:
    """``(P + Pᵀ) / 2``: removes round-off asymmetry."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def predict(
    x: np.ndarray, P: np.ndarray, u: np.ndarray, dt: float, control_cov: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction with odometry as the input, thesis eq. 3.11 and 3.16–3.19.

    ``x⁻ = f(x, ũ)`` and ``P⁻ = F P Fᵀ + G Σu Gᵀ`` with ``F, G`` at the prior
    estimate ``x`` and the measured controls ``ũ``.

    Parameters
    ----------
    x : ndarray, shape (..., 6)
        Prior estimate.
    P : ndarray, shape (..., 6, 6)
        Prior covariance.
    u : ndarray, shape (..., 4)
        Measured controls [m/s, rad/s, m/s, rad/s].
    dt : float
        Step [s].
    control_cov : ndarray, shape (..., 4, 4)
        Odometry noise covariance Σu for this step.
    """
    F, G = models.pair_jacobians(x, u, dt)
    return models.pair_step(x, u, dt), propagate_cov(P, F, G, control_cov)


def update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    R: np.ndarray,
    use_bearing: bool,
    active: np.ndarray | bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """EKF measurement update with range (and optionally bearings), Joseph form.

    ``y = z − h(x⁻)`` (bearing residuals wrapped), ``S = H P Hᵀ + R``,
    ``K = P Hᵀ S⁻¹`` (by a solve), ``x⁺ = x⁻ + K y`` and
    ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ``.

    Runs where ``active`` is false, or whose predicted range is below
    :data:`MIN_PREDICTED_RANGE`, keep their prior.

    Parameters
    ----------
    x, P : ndarray, shapes (..., 6) and (..., 6, 6)
        Predicted estimate and covariance.
    z : ndarray, shape (..., m)
        Measurement ``[ρ]`` or ``[ρ, β1, β2]`` [m, rad, rad].
    R : ndarray, shape (m, m)
        Measurement noise covariance.
    use_bearing : bool
        Whether ``z`` includes the two bearings.
    active : bool or ndarray of bool, shape (...)
        Which runs take this measurement (e.g. within ``max_range``).

    Returns
    -------
    x, P : updated estimate and covariance
    gated : ndarray of bool, shape (...)
        Runs skipped because the predicted range was below the threshold.
    """
    h = models.measurement_model(x, use_bearing)
    gated = models.range_model(x) < MIN_PREDICTED_RANGE
    ok = np.asarray(active) & ~gated
    with np.errstate(divide="ignore", invalid="ignore"):
        H = models.measurement_jacobian(x, use_bearing)
    H = np.where(ok[..., None, None], H, 0.0)
    y = z - h
    if use_bearing:
        y[..., 1:] = models.wrap_angle(y[..., 1:])
    K, P_new = gain_and_joseph(P, H, R)
    x_new = x + (K @ y[..., None])[..., 0]
    x_out = np.where(ok[..., None], x_new, x)
    P_out = np.where(ok[..., None, None], P_new, P)
    return x_out, P_out, np.asarray(gated & np.asarray(active))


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
    K : ndarray, shape (..., 6, m)
    P : ndarray, shape (..., 6, 6)
    """
    PHt = P @ np.swapaxes(H, -1, -2)
    S = H @ PHt + R
    # K = P H' S^-1, computed as K' = S^-1 (H P) since S and P are symmetric
    K = np.swapaxes(np.linalg.solve(S, np.swapaxes(PHt, -1, -2)), -1, -2)
    I_KH = np.eye(P.shape[-1]) - K @ H
    # P = (I-KH) P (I-KH)' + K R K'
    P_new = I_KH @ P @ np.swapaxes(I_KH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
    return K, symmetrize(P_new)
