"""Covariance rollouts of many plans at once, compiled: the refiner's cost engine.

:func:`arrival_variance` gives, for a batch of b nominal plans, each vehicle's
position variance ``Pxx + Pyy`` at its own arrival step: the same quantity as
:func:`estimation.rollout.covariance_rollout` followed by
:func:`estimation.layout.position_var` at the arrival, computed by the compiled
``rollout_run`` of :mod:`estimation.compiled_kernels` (the same model, sensor and
filter parts as the Monte Carlo kernel) with the plans in parallel.  For k = 0..K−1::

    P ← F P Fᵀ + G Σu Gᵀ     F, G at (X[k], U[k]); no odometry noise while holding
    P ← Joseph(P, H, R)       rows in range at X[k+1] and not gated there

which is eq. 3.16–3.20 along the nominal states, no noise simulated.  The tests
hold it to the numpy rollout at 1e-9; the numpy rollout stays the reference
(one filter, two implementations checked against each other, as for the Monte
Carlo kernel).
"""

from __future__ import annotations

import numpy as np

from estimation import compiled, threads
from estimation.rollout import FilterConfig

_c = compiled.contiguous


def arrival_variance(
    states: np.ndarray,
    controls: np.ndarray,
    moving: np.ndarray,
    arrival: np.ndarray,
    P0: np.ndarray,
    config: FilterConfig,
    before: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Each vehicle's predicted position variance at its arrival, for b plans [m²].

    Parameters
    ----------
    states : ndarray, shape (b, K+1, 3N)
        Nominal joint states.
    controls : ndarray, shape (b, K, 2N)
        Nominal controls.
    moving : ndarray of bool, shape (b, K, N)
        Vehicle under way (odometry noise only then).
    arrival : ndarray of int, shape (b, N)
        Step of each vehicle's arrival, in ``[0, K]``.
    P0 : ndarray, shape (3N, 3N) or (b, 3N, 3N)
        Covariance at the first state, shared or one per plan (e.g. a plan's
        covariance at a later step, :func:`covariance_history`, to roll out only
        the rest of plans that share its beginning).
    config : FilterConfig
        Clock, odometry noise (diagonal) and sensors.
    before : bool
        Also return the variance one step before each arrival (at step 0 for an
        arrival at 0), e.g. to interpolate at a crossing time between the two.

    Returns
    -------
    ndarray, shape (b, N), or two of them when ``before``

    Raises
    ------
    ValueError
        Shapes that do not fit one another or the configuration, arrival steps
        outside ``[0, K]``, or a non-diagonal odometry covariance.
    """
    X, U, mov, arr, P, n = _inputs(states, controls, moving, arrival, P0, config)
    b, N = arr.shape
    out, prev = np.empty((b, N)), np.empty((b, N))
    _run(X, U, mov, arr, P, config, out, prev, np.empty((0, 1, n, n)))
    return (out, prev) if before else out


def covariance_history(
    states: np.ndarray,
    controls: np.ndarray,
    moving: np.ndarray,
    P0: np.ndarray,
    config: FilterConfig,
) -> np.ndarray:
    """The predicted covariance at every step of b plans, shape (b, K+1, 3N, 3N) [state units²].

    The covariances :func:`arrival_variance` reads its variances from (the same
    kernel, in state coordinates): ``P_k`` before step k's prediction.  Rolling a
    plan out from ``P_k`` along its states and controls from step k on gives what
    the whole rollout gives from step k on (bit for bit for the EKF, whose
    covariance is kept in state coordinates).  Arguments as :func:`arrival_variance`.
    """
    K = np.shape(controls)[1] if np.ndim(controls) == 3 else 0
    arrival = np.full((np.shape(states)[0], config.vehicles), K)
    X, U, mov, arr, P, n = _inputs(states, controls, moving, arrival, P0, config)
    b, N = arr.shape
    hist = np.empty((b, U.shape[1] + 1, n, n))
    _run(X, U, mov, arr, P, config, np.empty((b, N)), np.empty((b, N)), hist)
    return hist


def _inputs(states, controls, moving, arrival, P0, config: FilterConfig) -> tuple:
    """The checked, contiguous arrays of a rollout (:func:`arrival_variance`)."""
    X = _c(states, np.float64)
    U = _c(controls, np.float64)
    N = config.vehicles
    n, c = config.team.state_dim, config.team.control_dim
    if X.ndim != 3 or U.ndim != 3 or X.shape[2] != n or U.shape[2] != c:
        raise ValueError(
            f"expected states (b, K+1, {n}) and controls (b, K, {c}), got {X.shape}, {U.shape}"
        )
    b, K = U.shape[0], U.shape[1]
    if X.shape[:2] != (b, K + 1) or np.shape(moving) != (b, K, N):
        raise ValueError(
            f"expected states ({b}, {K + 1}, {n}) and moving ({b}, {K}, {N}), "
            f"got {X.shape} and {np.shape(moving)}"
        )
    arr = _c(arrival, np.int64)
    if arr.shape != (b, N) or (arr.size and (arr.min() < 0 or arr.max() > K)):
        raise ValueError(f"expected arrival steps ({b}, {N}) in [0, {K}], got {arr.shape}")
    Q = config.control_cov
    if np.any(Q != np.diag(np.diag(Q))):
        raise ValueError("expected a diagonal control_cov (independent odometry noise)")
    P0 = np.asarray(P0, dtype=np.float64)
    if P0.shape not in ((n, n), (b, n, n)):
        raise ValueError(f"expected P0 ({n}, {n}) or ({b}, {n}, {n}), got {P0.shape}")
    P = _c(P0[None] if P0.ndim == 2 else P0, np.float64)
    return X, U, _c(moving, np.float64), arr, P, n


def _run(X, U, mov, arr, P, config: FilterConfig, out, prev, hist) -> None:
    """The compiled ``rollout_run`` on checked inputs (:func:`_inputs`)."""
    n = config.team.state_dim
    rows = compiled.pack_rows(config.sensors, config.dt, config.team, config.filter)
    measured = _c(config.sensors.in_range(X[:, 1:], config.team), np.bool_)
    sig = _c(np.sqrt(np.diag(config.control_cov)), np.float64)
    threads.over_range(
        compiled.kernels(config.filter).rollout_run, X.shape[0],
        X, U, mov, measured, arr, P, sig, rows, compiled.pack_team(config.team), out, prev,
        np.empty((0, n, n)), hist,
    )  # fmt: skip


def warm_up(filter_name: str = "ekf") -> None:
    """Compile (or load from numba's cache) :func:`arrival_variance` for a filter, two steps."""
    from estimation.sensors import SensorSuite

    config = FilterConfig(dt=0.1, control_cov=np.eye(4) * 1e-2, sensors=SensorSuite.from_names(
        ("range",)), filter=filter_name)  # fmt: skip
    X = np.zeros((1, 3, 6))
    X[0, :, 0] = [0.0, 3.0, 6.0]
    X[0, :, 4] = 300.0
    U = np.tile([30.0, 0.0, 30.0, 0.0], (1, 2, 1))
    arrival_variance(X, U, np.ones((1, 2, 2), bool), np.array([[2, 2]]), np.eye(6), config)
