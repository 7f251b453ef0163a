"""The posterior Cramér–Rao bound along the true trajectory (Tichavský, Muravchik, Nehorai 1998).

P. Tichavský, C. H. Muravchik and A. Nehorai, "Posterior Cramér–Rao bounds for
discrete-time nonlinear filtering", IEEE Trans. Signal Processing 46(5), 1998:
for ``x_{k+1} = f(x_k, w_k)``, ``z_{k+1} = h(x_{k+1}) + v``, the information
``J_k`` of any estimator's error (``E[(x̂ − x)(x̂ − x)ᵀ] ⪰ J_k⁻¹``) follows::

    J_{k+1} = D22 − D21 (J_k + D11)⁻¹ D12,       J_0 = P0⁻¹

    D11 = E[Fᵀ Q⁻¹ F],   D12 = D21ᵀ = −E[Fᵀ] Q⁻¹,   D22 = Q⁻¹ + E[Hᵀ R⁻¹ H]

Derivation for this model.  The odometry noise enters the Euler step additively
through the input, ``x_{k+1} = f(x_k, ũ_k) − Γ_k w_k`` to first order, so the
process noise is Gaussian with ``Q_k = Γ_k Σu Γ_kᵀ`` (0 for a vehicle that
holds), and the measurement noise is additive Gaussian ``R``.  The truth is
the nominal trajectory (DESIGN.md: every run flies it), so the expectations
are the Jacobians at the true states ``X[k]``.  Substituting and applying the
matrix inversion lemma::

    J_{k+1} = Q⁻¹ + HᵀR⁻¹H − Q⁻¹F (J_k + FᵀQ⁻¹F)⁻¹ FᵀQ⁻¹
            = (Q + F J_k⁻¹ Fᵀ)⁻¹ + Hᵀ R⁻¹ H

``Q`` is singular (two odometry controls drive three pose entries; a vehicle
that holds has none) and ``J_0`` infinite where the start is known exactly, so
the module carries the bound ``B_k = J_k⁻¹`` in covariance form, which needs
neither inverse::

    B⁻ = F B Fᵀ + Q,      B = B⁻ − B⁻ Hᵀ (H B⁻ Hᵀ + R)⁻¹ H B⁻

with ``F``, ``Γ`` from the models at ``(X[k], U[k])`` and ``H`` from the sensors
at ``X[k+1]`` on the rows measured there.  This is the Riccati recursion of a
Kalman filter linearised at the truth: for a linear model the bound is the
Kalman filter's covariance, and any filter's Monte Carlo error covariance lies
above it (up to Monte Carlo error).  The bound is in state coordinates; its
position part is coordinate-free.

Limit: the expectations are taken at the one true trajectory, not over the
initial state's spread, so the bound holds for estimators unbiased to first
order; with a large initial heading error (σθ₀ ≥ 0.1 rad on the thesis
preset, ``examples/filter_sweep.py``) the filters' RMS error falls below it.
"""

from __future__ import annotations

import numpy as np

from estimation import models
from estimation.rollout import FilterConfig


def posterior_crb(
    states: np.ndarray,
    controls: np.ndarray,
    P0: np.ndarray,
    config: FilterConfig,
    moving: np.ndarray | None = None,
) -> np.ndarray:
    """The bound ``B_k = J_k⁻¹`` at every step along the true trajectory, shape (K+1, n, n).

    Parameters
    ----------
    states : ndarray, shape (K+1, n)
        True (= nominal) joint states [m, m, rad, …].
    controls : ndarray, shape (K, c)
        True controls.
    P0 : ndarray, shape (n, n)
        Covariance of the initial estimate (``J_0⁻¹``; zeros: the start known).
    config : FilterConfig
        Clock, odometry noise Σu, sensors (their ``max_range`` decides the rows).
    moving : ndarray of bool, shape (K, N), optional
        Vehicles under way (odometry noise only then); all when omitted.

    Raises
    ------
    ValueError
        Shapes that do not fit the configuration.
    """
    X = np.asarray(states, dtype=float)
    U = np.asarray(controls, dtype=float)
    K = U.shape[0] if U.ndim == 2 else -1
    n = config.team.state_dim
    if X.ndim != 2 or U.ndim != 2 or X.shape != (K + 1, n) or U.shape[1] != config.team.control_dim:
        raise ValueError(
            f"expected states (K+1, {n}) and controls (K, {config.team.control_dim}), "
            f"got {X.shape} and {U.shape}"
        )
    B = np.array(P0, dtype=float)
    if B.shape != (n, n):
        raise ValueError(f"expected P0 ({n}, {n}), got {B.shape}")
    mov = np.ones((K, config.team.size), dtype=bool) if moving is None else np.asarray(moving)
    F, G = models.team_jacobians(X[:-1], U, config.dt, config.team)  # at the truth
    Q = G @ config.step_control_cov(mov) @ np.swapaxes(G, -1, -2)
    suite, R = config.sensors, config.sensors.covariance()
    rows = suite.usable(X[1:])
    H = suite.jacobian(X[1:])
    out = np.empty((K + 1, n, n))
    out[0] = B
    for k in range(K):
        B = F[k] @ B @ F[k].T + Q[k]  # B⁻ = F B Fᵀ + Q
        r = np.flatnonzero(rows[k])
        if r.size:
            Hk = H[k, r]
            BH = B @ Hk.T
            S = Hk @ BH + R[np.ix_(r, r)]
            B = B - BH @ np.linalg.solve(S, BH.T)  # B = B⁻ − B⁻Hᵀ S⁻¹ H B⁻
        B = 0.5 * (B + B.T)
        out[k + 1] = B
    return out


def final_position_bound(bound: np.ndarray, arrival: tuple[int, ...], team: models.Team) -> list:
    """``√(tr B_pp)`` of each vehicle at its arrival: the smallest reachable position RMSE [m]."""
    return [
        float(np.sqrt(sum(bound[a, p, p] for p in team.position_idx(i))))
        for i, a in enumerate(arrival)
    ]
