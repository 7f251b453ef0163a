"""Covariance rollouts of many plans at once, compiled: the refiner's cost engine.

:func:`arrival_variance` gives, for a batch of b nominal plans, each vehicle's
position variance ``Pxx + Pyy`` at its own arrival step: the same quantity as
:func:`estimation.rollout.covariance_rollout` followed by
:func:`estimation.layout.position_var` at the arrival, computed by the Monte
Carlo kernel's helpers (:mod:`estimation.montecarlo.kernel`: the structured
``F P Fᵀ + G Σu Gᵀ``, the sparse-row gain and the expanded Joseph form, the same
covariance floor) with the plans in parallel (``prange``).  For k = 0..K−1::

    P ← F P Fᵀ + G Σu Gᵀ     F, G at (X[k], U[k]); no odometry noise while holding
    P ← Joseph(P, H, R)       rows in range at X[k+1] and not gated there

which is eq. 3.16–3.20 along the nominal states, no noise simulated.  The tests
hold it to the numpy rollout at 1e-9; the numpy rollout stays the reference
(one filter, two implementations checked against each other, as for the Monte
Carlo kernel).
"""

from __future__ import annotations

import numba
import numpy as np

from estimation import layout
from estimation.montecarlo import kernel as mk
from estimation.rollout import FilterConfig

_c = mk.contiguous


@numba.njit(cache=True, parallel=True)
def _arrival_var(
    X,
    U,
    moving,
    measured,
    arrival,
    P0,
    sig_u,
    table,
    cols,
    anchor,
    R,
    dt,
    min_range,
    psd_rtol,
    out,
    before,
):  # pragma: no cover - numba
    n, m = X.shape[2], table.shape[0]
    K = U.shape[1]
    for b in numba.prange(X.shape[0]):
        P = P0.copy()
        x = np.empty(n)
        um = np.empty(U.shape[2])
        sel = np.empty(m, dtype=np.int64)
        hval = np.empty((m, 5))
        B = np.empty((m, n))
        Kg = np.empty((m, n))
        D = np.empty((m, n))
        S = np.empty((m, m))
        SR = np.empty((m, m))
        scale = np.empty(m)
        mv = moving[b]
        ms = measured[b]
        for k in range(K + 1):
            for i in range(arrival.shape[1]):
                if k == arrival[b, i]:
                    out[b, i] = P[3 * i, 3 * i] + P[3 * i + 1, 3 * i + 1]
                if k == max(arrival[b, i] - 1, 0):
                    before[b, i] = P[3 * i, 3 * i] + P[3 * i + 1, 3 * i + 1]
            if k == K:
                break
            for a in range(n):
                x[a] = X[b, k, a]
            for a in range(um.shape[0]):
                um[a] = U[b, k, a]
            mk._predict_cov(P, x, um, mv, k, sig_u, dt)
            for a in range(n):
                x[a] = X[b, k + 1, a]
            t, _ = mk._select(sel, x, ms, k, table, anchor, min_range)
            if t == 0:
                mk._symmetrize(P)
                continue
            for u in range(t):
                mk._jacobian_row(hval, u, x, table, anchor, sel[u])
            mk._gain(P, t, sel, cols, hval, R, B, S, SR, Kg)
            for u in range(t):
                scale[u] = mk._row_variance(P, u, sel[u], cols, hval, True)
            mk._joseph(P, t, Kg, B, D, SR)
            for u in range(t):
                if mk._row_variance(P, u, sel[u], cols, hval, False) < psd_rtol * scale[u]:
                    mk._eigen_floor(P, psd_rtol)
                    break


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
    P0 : ndarray, shape (3N, 3N)
        Covariance at the first state.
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
    X = _c(states, np.float64)
    U = _c(controls, np.float64)
    N = config.vehicles
    n, c = layout.state_dim(N), layout.control_dim(N)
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
    P = _c(np.broadcast_to(P0, (n, n)), np.float64)
    rows = mk.pack_rows(config.sensors, config.dt)
    measured = _c(config.sensors.in_range(X[:, 1:]), np.bool_)
    out, prev = np.empty((b, N)), np.empty((b, N))
    _arrival_var(
        X, U, _c(moving, np.float64), measured, arr, P, _c(np.sqrt(np.diag(Q)), np.float64),
        rows.table, rows.cols, rows.anchor, rows.R, rows.dt, rows.min_range, rows.psd_rtol,
        out, prev,
    )  # fmt: skip
    return (out, prev) if before else out


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`arrival_variance` on a two-step problem."""
    from estimation.sensors import SensorSuite

    config = FilterConfig(dt=0.1, control_cov=np.eye(4) * 1e-2, sensors=SensorSuite.from_names(
        ("range",)))  # fmt: skip
    X = np.zeros((1, 3, 6))
    X[0, :, 0] = [0.0, 3.0, 6.0]
    X[0, :, 4] = 300.0
    U = np.tile([30.0, 0.0, 30.0, 0.0], (1, 2, 1))
    arrival_variance(X, U, np.ones((1, 2, 2), bool), np.array([[2, 2]]), np.eye(6), config)
