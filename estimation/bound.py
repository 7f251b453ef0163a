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

Limit of that form: the expectations are taken at the one true trajectory,
not over the initial state's spread, so it holds for estimators unbiased to
first order only; with a large initial heading error (σθ₀ ≥ 0.1 rad on the
thesis preset, ``examples/filter_sweep.py``) the filters' RMS error falls
below it.  :func:`sampled_posterior_crb` takes the expectations over sampled
true trajectories instead.

With a spread: the noise-parameterised bound
---------------------------------------------
Over random truths the state-space terms above are no use here: ``Q`` is
singular (the Euler step moves a pose along its heading only), the transition
density is degenerate, and ``E[Q⁻¹]``, ``E[Fᵀ Q⁻¹ F]`` are infinite once the
heading — and with it ``Q``'s null space — varies between truths.  So the
bound is taken over the parameters the truth is a smooth function of,
``θ = (x_0, w_0, …, w_{K−1})`` with the prior ``x_0 ~ N(m, P0)``,
``w_k ~ N(0, Σu_k)`` (the odometry noise) and ``x_k = g_k(θ)`` the Euler
steps ``x_{k+1} = f(x_k, ũ_k + w_k)``.  The Bayesian information of θ from
the prior and the rows up to step k (H. L. Van Trees, *Detection, Estimation
and Modulation Theory* I, 1968, §2.4; the multivariate form and the bound for
a function of θ in Van Trees and Bell, *Bayesian Bounds for Parameter
Estimation and Nonlinear Filtering/Tracking*, Wiley–IEEE 2007, introduction)::

    J_k = blockdiag(P0⁻¹, Σu_0⁻¹, …) + Σ_{j≤k} E[G_jᵀ H_jᵀ R⁻¹ H_j G_j],   G_j = ∂x_j/∂θ

bounds every estimator of ``x_k`` from those rows::

    E[(x̂_k − x_k)(x̂_k − x_k)ᵀ] ⪰ E[G_k] J_k⁻¹ E[G_k]ᵀ

The expectations are sample means over ``M`` truths ``x^(r)`` drawn from that
model (``x_0^(r) ~ N(X[0], P0)``, ``w^(r)`` drawn, flown with the controls).
Along truth r, ``G_{j+1} = F_j^(r) G_j + Γ_j^(r) E_j`` (``E_j`` picks ``w_j``),
so ``(1/M) Σ_r G^(r)ᵀ Hᵀ R⁻¹ H G^(r)`` is the information of M linear
systems that share θ — the same ``x_0`` and the same noise ``w`` — each
measured with ``M R``.  The Kalman filter of their stacked state
``s = (x^(1), …, x^(M))`` (dimension Mn) computes ``G J⁻¹ Gᵀ`` exactly, so the
bound is the average of its blocks::

    s_0 ~ N(1 ⊗ m, (1 1ᵀ) ⊗ P0)
    s⁻ = blockdiag(F^(r)) s + (Γ^(1); …; Γ^(M)) w,   w ~ N(0, Σu)
    rows of copy r: H^(r) x^(r) + v,   v ~ N(0, M R)
    B_k = (1/M²) Σ_{r,q} P_k[r, q]       (= E[G_k] J_k⁻¹ E[G_k]ᵀ)

With ``M = 1`` and the truth itself as the sample this is the recursion
above.  What remains approximate: the expectations are means over M sampled
truths (Monte Carlo error of the bound itself, of order 1/√M); a row's
presence (its range limit, the gate) is taken at each sampled truth and not
differentiated; and the truths are random about the nominal trajectory,
whereas the Monte Carlo of :mod:`estimation.montecarlo` flies the nominal
trajectory every run and draws the initial *estimate* — the two have the same
error statistics to the extent the problem is invariant under moving the
truth (a rigid motion of the whole team leaves range and bearing rows
unchanged; moving one vehicle alone does not).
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
    B = np.array(P0, dtype=float)
    _check(X, U, B, config)
    K, n = U.shape[0], X.shape[1]
    mov = np.ones((K, config.team.size), dtype=bool) if moving is None else np.asarray(moving)
    F, G = models.team_jacobians(X[:-1], U, config.dt, config.team)  # at the truth
    Q = G @ config.step_control_cov(mov) @ np.swapaxes(G, -1, -2)
    suite, R = config.sensors, config.sensors.covariance()
    rows = suite.usable(X[1:], config.team)
    H = suite.jacobian(X[1:], config.team)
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


def _check(X: np.ndarray, U: np.ndarray, P0: np.ndarray, config: FilterConfig) -> None:
    """``ValueError`` unless states (K+1, n), controls (K, q) and P0 (n, n) fit the team."""
    K = U.shape[0] if U.ndim == 2 else -1
    n = config.team.state_dim
    if X.ndim != 2 or U.ndim != 2 or X.shape != (K + 1, n) or U.shape[1] != config.team.control_dim:
        raise ValueError(
            f"expected states (K+1, {n}) and controls (K, {config.team.control_dim}), "
            f"got {X.shape} and {U.shape}"
        )
    if P0.shape != (n, n):
        raise ValueError(f"expected P0 ({n}, {n}), got {P0.shape}")


def final_position_bound(bound: np.ndarray, arrival: tuple[int, ...], team: models.Team) -> list:
    """``√(tr B_pp)`` of each vehicle at its arrival: the smallest reachable position RMSE [m]."""
    return [
        float(np.sqrt(sum(bound[a, p, p] for p in team.position_idx(i))))
        for i, a in enumerate(arrival)
    ]


def _psd_sqrt(P: np.ndarray) -> np.ndarray:
    """``L`` with ``L Lᵀ = P``, ``P`` symmetric positive semi-definite (eigenvalues clipped)."""
    w, V = np.linalg.eigh(0.5 * (P + P.T))
    return V * np.sqrt(np.clip(w, 0.0, None))


def sample_truths(
    states: np.ndarray,
    controls: np.ndarray,
    P0: np.ndarray,
    config: FilterConfig,
    moving: np.ndarray,
    samples: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """``samples`` true trajectories about the nominal one, and the controls they flew.

    ``x_0 ~ N(X[0], P0)``, ``x_{k+1} = f(x_k, U_k + w_k)`` with ``w_k ~ N(0, Σu)``
    on the vehicles under way (the Bayesian model the sampled bound is taken
    over).  Shapes (M, K+1, n) and (M, K, q).
    """
    X = np.asarray(states, dtype=float)
    U = np.asarray(controls, dtype=float)
    n, K = X.shape[1], U.shape[0]
    x = X[0] + rng.standard_normal((samples, n)) @ _psd_sqrt(P0).T
    Lu = _psd_sqrt(config.control_cov)
    per = [m.control_dim() for m in config.team.models]
    scale = np.repeat(np.asarray(moving, dtype=float), per, axis=-1)  # (K, q)
    out = np.empty((samples, K + 1, n))
    flown = np.empty((samples, K, U.shape[1]))
    out[:, 0] = x
    for k in range(K):
        flown[:, k] = U[k] + (rng.standard_normal((samples, U.shape[1])) @ Lu.T) * scale[k]
        x = models.team_step(x, flown[:, k], config.dt, config.team)
        out[:, k + 1] = x
    return out, flown


def sampled_posterior_crb(
    states: np.ndarray,
    controls: np.ndarray,
    P0: np.ndarray,
    config: FilterConfig,
    moving: np.ndarray | None = None,
    samples: int = 50,
    seed: int = 0,
    truths: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """The bound ``E[G_k] J_k⁻¹ E[G_k]ᵀ`` over ``samples`` sampled truths, shape (K+1, n, n).

    Arguments as :func:`posterior_crb`; ``states`` and ``controls`` are the
    nominal trajectory the truths are drawn about (:func:`sample_truths`, seeded
    by ``seed``), or ``truths = (states (M, K+1, n), controls (M, K, q))`` gives
    them (``samples`` is then M).  The stacked Kalman filter of the module
    docstring, about ``K (Mn)² M m`` operations.

    Raises
    ------
    ValueError
        Shapes that do not fit the configuration, or ``samples < 1``.
    """
    X = np.asarray(states, dtype=float)
    U = np.asarray(controls, dtype=float)
    P0 = np.asarray(P0, dtype=float)
    _check(X, U, P0, config)
    K, q = U.shape
    mov = np.ones((K, config.team.size), dtype=bool) if moving is None else np.asarray(moving)
    if truths is None:
        if int(samples) < 1:
            raise ValueError(f"samples: expected at least 1, got {samples}")
        truths, flown = sample_truths(X, U, P0, config, mov, int(samples),
                                      np.random.default_rng(seed))  # fmt: skip
    else:
        truths, flown = (np.asarray(a, dtype=float) for a in truths)
        if (
            truths.ndim != 3
            or truths.shape[1:] != X.shape
            or flown.shape != (len(truths),) + U.shape
        ):
            raise ValueError(f"truths: expected (M, {K + 1}, {X.shape[1]}) and (M, {K}, {q}), "
                             f"got {truths.shape} and {flown.shape}")  # fmt: skip
    M, n = truths.shape[0], X.shape[1]
    suite, R = config.sensors, config.sensors.covariance()
    m = suite.dim
    L = np.tile(_psd_sqrt(P0), (M, 1))  # s_0's covariance (1 1ᵀ) ⊗ P0 = L Lᵀ
    P = L @ L.T
    RM = np.kron(np.eye(M), M * R)
    Sig = config.step_control_cov(mov)  # (K, q, q)
    out = np.empty((K + 1, n, n))
    out[0] = P.reshape(M, n, M, n).mean(axis=(0, 2))
    for k in range(K):
        F, G = models.team_jacobians(truths[:, k], flown[:, k], config.dt, config.team)
        # P ← blockdiag(F) P blockdiag(F)ᵀ + Γ Σu Γᵀ, Γ the copies' input matrices stacked
        P = (F @ P.reshape(M, n, M * n)).reshape(M * n, M * n)
        P = (F @ P.T.reshape(M, n, M * n)).reshape(M * n, M * n).T
        Gs = G.reshape(M * n, q)
        P += Gs @ Sig[k] @ Gs.T
        rows = suite.usable(truths[:, k + 1], config.team)  # (M, m)
        if rows.any():  # a row not taken at its copy's truth: zero H, no information
            H = np.where(rows[..., None], suite.jacobian(truths[:, k + 1], config.team), 0.0)
            HP = (H @ P.reshape(M, n, M * n)).reshape(M * m, M * n)  # copy r's rows
            S = np.einsum("aqb,qjb->aqj", HP.reshape(M * m, M, n), H).reshape(M * m, M * m)
            P = P - HP.T @ np.linalg.solve(S + RM, HP)
        P = 0.5 * (P + P.T)
        out[k + 1] = P.reshape(M, n, M, n).mean(axis=(0, 2))
    return out
