"""Empirical local observability Gramian of the initial positions (thesis §3.3).

As in the thesis's E-uniform analysis the input, and with it every heading over
time, is given; the unknowns are the initial positions ``p0`` (2N values).  With
``p_i(t_k) = p_io + Σ v cosθ Δt`` (eq. 3.32–3.35) the headings do not depend on
``p0`` and ``∂p_i(t_k)/∂p_io = I``, so ``J_k = ∂h(x_k)/∂p0`` is the position
columns of ``H`` (eq. 3.20).  ``W = Σ_k J_kᵀ R⁻¹ J_k``.
"""

from __future__ import annotations

import numpy as np

from estimation import layout, models
from estimation.observability.checks import (
    MIN_RANGE,
    Measurement,
    check_controls,
    check_dt,
    check_states,
    meas_cov_inverse,
    sensor_suite,
)
from estimation.sensors import SensorSuite


def translation_basis(vehicles: int) -> np.ndarray:
    """Orthonormal basis (columns) of the two translations in ``p0`` space, shape (2N, 2)."""
    return np.tile(np.eye(2), (vehicles, 1)) / np.sqrt(float(vehicles))


def relative_basis(vehicles: int) -> np.ndarray:
    """Orthonormal basis (columns) of the complement of the translations, shape (2N, 2N−2).

    Column pair k (k = 1..N−1) moves vehicle k+1 against the mean of vehicles
    1..k (a Helmert contrast), along x then y; for two vehicles these are the
    displacements of vehicle 2 relative to vehicle 1, ``[−1, 0, 1, 0]/√2`` and
    ``[0, −1, 0, 1]/√2``.
    """
    if vehicles < 2:
        raise ValueError(f"relative positions need at least 2 vehicles, got {vehicles}")
    Hm = np.zeros((vehicles, vehicles - 1))
    for k in range(1, vehicles):
        Hm[:k, k - 1] = -1.0 / np.sqrt(k * (k + 1.0))
        Hm[k, k - 1] = k / np.sqrt(k * (k + 1.0))
    return np.kron(Hm, np.eye(2))


#: The two-vehicle bases: relative displacement of vehicle 2, and the translations.
RELATIVE_BASIS = relative_basis(2)
TRANSLATION_BASIS = translation_basis(2)


def position_jacobians(states: np.ndarray, measurement: Measurement = "range") -> np.ndarray:
    """``J_k = ∂h(x_k)/∂p0`` along given states, shape (..., K+1, m, 2N).

    With the headings fixed by the input, ``∂p_i(t_k)/∂p_io = I`` (eq. 3.32–3.35),
    so ``J_k`` is the position columns of ``H(x_k)`` (eq. 3.20): for a range
    ``[−u_k, u_k]`` with ``u_k`` the unit line of sight; for each bearing
    ``[n_k, −n_k]/ρ`` with ``n_k = (Δy, −Δx)/ρ``.  Rows of pairs that coincide
    (< :data:`MIN_RANGE`) are zero: no measurement is taken there, as in the EKF.
    """
    X = check_states(states)
    suite = sensor_suite(measurement)
    cols = layout.position_columns(layout.vehicles_of(X))
    J = suite.jacobian(X)[..., cols]
    return np.where(suite.gated(X)[..., None], 0.0, J)


def _simulated_outputs(
    states: np.ndarray, controls: np.ndarray, dt: float, p0_shift: np.ndarray, suite: SensorSuite
) -> np.ndarray:
    """Outputs along trajectories re-simulated (eq. 3.11) from shifted initial positions."""
    cols = layout.position_columns(layout.vehicles_of(states))
    x = np.broadcast_to(states[0], p0_shift.shape[:-1] + states.shape[-1:]).copy()
    x[..., cols] += p0_shift
    out = [x]
    for k in range(controls.shape[0]):
        x = models.team_step(x, controls[k], dt)
        out.append(x)
    return suite.h(np.stack(out, axis=-2))


def _fd_position_jacobians(
    X: np.ndarray, controls: object, dt: object, eps: float, suite: SensorSuite
) -> np.ndarray:
    if X.ndim != 2:
        raise ValueError(f"method 'fd' takes one trajectory (K+1, 3N), got states {X.shape}")
    if controls is None or dt is None:
        raise ValueError("method 'fd' needs controls and dt")
    U = check_controls(controls, X.shape)
    dt = check_dt(dt)
    if not (np.isfinite(eps) and eps > 0):
        raise ValueError(f"expected a positive finite eps [m], got {eps!r}")
    p = 2 * layout.vehicles_of(X)
    shifts = np.concatenate([np.eye(p), -np.eye(p)]) * eps  # (2p, p)
    Y = _simulated_outputs(X, U, dt, shifts, suite)  # (2p, K+1, m)
    diff = suite.wrap(Y[:p] - Y[p:])  # bearings are angles
    return np.moveaxis(diff / (2.0 * eps), 0, -1)  # (K+1, m, p)


def observability_gramian(
    states: np.ndarray,
    measurement: Measurement = "range",
    meas_cov: np.ndarray | None = None,
    max_range: float = np.inf,
    method: str = "analytic",
    controls: np.ndarray | None = None,
    dt: float | None = None,
    eps: float = 1e-2,
) -> np.ndarray:
    """Empirical local observability Gramian of the initial positions, shape (..., 2N, 2N).

    ``W = Σ_k J_kᵀ R⁻¹ J_k`` over the samples ``k = 0..K``, each row counted while
    its pair's distance is within ``max_range`` (and at least :data:`MIN_RANGE`,
    where the EKF gates too), with ``J_k = ∂h(x_k)/∂p0`` and the headings given by
    the input (thesis §3.3).  ``W`` is the Fisher information of the initial
    positions from the whole measurement record; its null space is the local
    counterpart of the thesis's space of unobservability.

    Parameters
    ----------
    states : ndarray, shape (..., K+1, 3N)
        Nominal joint states, batched over leading axes.
    measurement : SensorSuite or {'range', 'bearing', 'range+bearing'}
        Measurement set.
    meas_cov : ndarray, shape (m, m), optional
        Measurement covariance R; identity when omitted (then ``W = Σ J_kᵀ J_k``).
    max_range : float
        Rows with a longer line of sight carry no measurement [m] (the suite's own
        per-row limits, :meth:`~estimation.sensors.SensorSuite.row_max_range`, apply as well).
    method : {'analytic', 'fd'}
        ``'analytic'`` uses :func:`position_jacobians`; ``'fd'`` re-simulates the
        trajectory from initial positions shifted by ±``eps`` and differentiates
        the outputs centrally (needs ``controls``, ``dt``; one trajectory only).
    controls : ndarray, shape (K, 2N), optional
        Commanded controls (``'fd'`` only).
    dt : float, optional
        Step [s] (``'fd'`` only).
    eps : float
        Finite-difference step [m] (``'fd'`` only).
    """
    X = check_states(states)
    suite = sensor_suite(measurement)
    Rinv = meas_cov_inverse(meas_cov, suite.dim)
    if not (max_range > 0):
        raise ValueError(f"expected a positive max_range [m], got {max_range!r}")
    if method == "analytic":
        J = position_jacobians(X, suite)
    elif method == "fd":
        J = _fd_position_jacobians(X, controls, dt, eps, suite)
    else:
        raise ValueError(f"unknown method {method!r}; expected 'analytic' or 'fd'")
    d = suite.row_distance(X)
    close = (d < MIN_RANGE) & suite.gated_rows()
    active = (d <= np.minimum(max_range, suite.row_max_range())) & ~close
    J = np.where(active[..., None], J, 0.0)
    # W = Σ_k J_kᵀ R⁻¹ J_k
    return np.einsum("...kai,ab,...kbj->...ij", J, Rinv, J)
