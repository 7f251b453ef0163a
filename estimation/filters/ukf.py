"""The unscented Kalman filter as a part: scaled sigma points, circular means, wrapped residuals.

Sigma points (van der Merwe's scaled set, as filterpy's
``MerweScaledSigmaPoints(n, alpha, beta, kappa)``; ``fpar = (α, β, κ)``, default
``(1, 2, 0)``)::

    λ = α² (n + κ) − n,   L Lᵀ = (n + λ) P     (lower Cholesky factor, semi-definite)
    χ_0 = x,   χ_{1+j} = x + L[:, j],   χ_{1+n+j} = x − L[:, j]
    W^m_0 = λ / (n + λ),   W^c_0 = W^m_0 + 1 − α² + β,   W^m_i = W^c_i = 1 / (2 (n + λ))

With the defaults ``λ = 0``: no negative weight, so the circular mean below is
well defined.  Prediction (the odometry ``ũ`` known; its noise additive through
the input matrix at the prior, ``Q = B(x) diag(q) B(x)ᵀ``, the EKF's term)::

    χ'_s = f(χ_s, ũ)
    x⁻ = Σ W^m_s χ'_s        (angles: circular mean, below)
    P⁻ = Σ W^c_s r_s r_sᵀ + Q,   r_s = χ'_s − x⁻ (angles wrapped)

Update with the rows taken, sigma points redrawn from ``(x⁻, P⁻)`` (as filterpy
does after its prediction)::

    ζ_s = h(χ_s),   ẑ = Σ W^m_s ζ_s (angle rows: circular mean),   d_s = ζ_s − ẑ (wrapped)
    S = Σ W^c_s d_s d_sᵀ + R,   C = Σ W^c_s (χ_s − x⁻) d_sᵀ,   K = C S⁻¹ (Cholesky solve)
    x⁺ = x⁻ + K wrap(z − ẑ),    P⁺ = P⁻ − K S Kᵀ

The circular mean of angles a_s is taken about the central point a_0, in the
tangent space there: ``a_0 + Σ_{s≥1} W_s wrap(a_s − a_0)`` (the first
Gauss–Newton step of the intrinsic mean on the circle; ``a_0``'s own
difference is 0).  It never wraps the estimate (headings stay continuous, as
the EKF's), is exact for a symmetric spread, and needs no trigonometric call.
The UKF's error coordinates are the state's, ``x̂ − x``.

Cost, without changing a result (beyond round-off, 1e-16 relative).  ``L`` is
lower triangular, so ``χ_{1+j}`` and ``χ_{1+n+j}`` leave every state before
``j`` as it is: a vehicle whose whole block lies before ``j`` gets the
centre's step ``f(χ_0)`` copied, not recomputed (a vehicle's step reads only
its own block), which spares about a quarter of the steps of a pair and half
of a large team's.  Likewise a row reads only the states its gradient fills
(``cols``): where ``L[:, j]`` is zero on all of them, ``h(χ_{1±j})`` is the
centre's value, copied (for a range between two vehicles: the last
vehicle's heading column, 2 of a pair's 13 evaluations; each evaluation of a
part through the dispatch costs about 25 ns, mostly numba's reference
counting of the arrays it binds).  The update draws its points from ``L``
without storing them and takes ``C = W Σ_j L[:, j] (d_{1+j} − d_{1+n+j})ᵀ``
(``χ_s − x⁻ = ±L[:, j]``, the centre's term is 0), over the lower triangle only.
The test oracle is filterpy's ``UnscentedKalmanFilter`` with the same sigma
points, means and residuals (:func:`estimation.testing.filterpy_ukf_run`).
"""

from __future__ import annotations

import numpy as np

from estimation.filters.ekf import begin, export, solve_gain, symmetrize  # noqa: F401
from estimation.jit import inline
from estimation.models import wrap_angle

#: ``(α, β, κ)`` of the scaled sigma points (filterpy's ``MerweScaledSigmaPoints``).
PARAMS = (1.0, 2.0, 0.0)
#: A Cholesky pivot below this fraction of its diagonal entry counts as zero
#: (a semi-definite covariance, e.g. poses known exactly at the start).
PIVOT_RTOL = 1e-10


@inline
def weights(n: int, fpar):
    """``(λ, W^m_0, W^c_0, W_i)`` of the scaled sigma points for ``n`` states."""
    alpha, beta, kappa = fpar[0], fpar[1], fpar[2]
    lam = alpha * alpha * (n + kappa) - n
    wm0 = lam / (n + lam)
    return lam, wm0, wm0 + 1.0 - alpha * alpha + beta, 0.5 / (n + lam)


@inline
def cholesky_semidefinite(P, c: float, L) -> None:
    """``L Lᵀ = c P``, ``L`` lower; a pivot ≤ :data:`PIVOT_RTOL` of its diagonal: a zero column."""
    n = P.shape[0]
    for j in range(n):
        for i in range(j):
            L[i, j] = 0.0
        acc = c * P[j, j]
        for q in range(j):
            acc -= L[j, q] * L[j, q]
        if not acc > PIVOT_RTOL * c * P[j, j]:
            for i in range(j, n):
                L[i, j] = 0.0
            continue
        d = np.sqrt(acc)
        L[j, j] = d
        for i in range(j + 1, n):
            s = c * P[i, j]
            for q in range(j):
                s -= L[i, q] * L[j, q]
            L[i, j] = s / d


@inline
def sigma_points(P, x, sig, L, fpar) -> None:
    """``sig[s, :n]``: the 2n+1 sigma points of ``(x, P)`` (``L`` scratch, n × n)."""
    n = x.shape[0]
    lam = weights(n, fpar)[0]
    cholesky_semidefinite(P, n + lam, L)
    for a in range(n):
        sig[0, a] = x[a]
    for j in range(n):
        for a in range(n):
            sig[1 + j, a] = x[a] + L[a, j]
            sig[1 + n + j, a] = x[a] - L[a, j]


@inline
def angle_difference(d: float) -> float:
    """``d`` wrapped to [−π, π), left bit for bit as it is when already inside."""
    return wrap_angle(d) if (d < -np.pi or d >= np.pi) else d


@inline
def weighted_mean(sig, col: int, angle: bool, n: int, wm0: float, wi: float) -> float:
    """``Σ W^m_s sig[s, col]``; for an angle the circular mean about ``sig[0, col]``.

    ``wm0``, ``wi`` the mean weights (:func:`weights`).  The circular mean is
    taken in the tangent space at the central point,
    ``a_0 + Σ W^m_s wrap(a_s − a_0)``: the first Gauss–Newton step of the
    intrinsic (Karcher) mean on the circle, exact for a symmetric spread, and
    free of the trigonometric calls that would dominate the filter's cost.
    """
    if angle:
        ref = sig[0, col]
        acc = 0.0
        for s in range(1, 2 * n + 1):
            acc += wi * angle_difference(sig[s, col] - ref)
        return ref + acc
    acc = wm0 * sig[0, col]
    for s in range(1, 2 * n + 1):
        acc += wi * sig[s, col]
    return acc


@inline
def predict(
    model_step, model_jacobian, P, x, mean, um, q, dt, vmod, soff, coff, fe, nfe, gp, ngp,
    ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw, fpar,
) -> None:  # fmt: skip
    """The unscented prediction with the odometry ``um``: ``χ' = f(χ, ũ)``, mean, spread, ``+ Q``.

    ``Q = B(x) diag(q) B(x)ᵀ`` with each model's input matrix at the prior ``x``
    (its Jacobian entries ``gv``).  With ``mean`` the estimate becomes ``x⁻``;
    without it ``x`` is left as given (the covariance rollout).
    """
    n = x.shape[0]
    nv = vmod.shape[0]
    _, wm0, wc0, wi = weights(n, fpar)
    for i in range(nv):  # B at the prior, for the noise
        model_jacobian(vmod[i], x, soff[i], um, coff[i], dt, fv1, gv1)
        for e in range(gv1.shape[0]):
            gv[i, e] = gv1[e]
    sigma_points(P, x, sig, Pw, fpar)
    for s in range(2 * n + 1):  # χ' = f(χ, ũ), vehicle by vehicle
        j = s - 1 if s <= n else s - 1 - n  # the column of L that χ_s adds
        for a in range(n):
            xv[a] = sig[s, a]
        for i in range(nv):
            end = soff[i + 1] if i + 1 < nv else n
            if s > 0 and j >= end:  # L[:, j] is 0 on vehicle i's block: the centre's step
                for a in range(soff[i], end):
                    xv[a] = sig[0, a]
            else:
                model_step(vmod[i], xv, soff[i], um, coff[i], dt, xv)
        for a in range(n):
            sig[s, a] = xv[a]
    for a in range(n):
        xv[a] = weighted_mean(sig, a, amask[a], n, wm0, wi)
    for a in range(n):
        for b in range(a, n):
            P[a, b] = 0.0
    for s in range(2 * n + 1):  # r_s = χ'_s − x⁻ in place, P⁻ = Σ W^c r rᵀ (upper triangle)
        w = wc0 if s == 0 else wi
        for a in range(n):
            d = sig[s, a] - xv[a]
            sig[s, a] = angle_difference(d) if amask[a] else d
        for a in range(n):  # point by point: 21 independent sums, not one chain per entry
            ra = w * sig[s, a]
            for b in range(a, n):
                P[a, b] += ra * sig[s, b]
    for a in range(n):  # mirrored
        for b in range(a + 1, n):
            P[b, a] = P[a, b]
    for i in range(vmod.shape[0]):  # + B diag(q) Bᵀ
        for p in range(ngp[i]):
            P[gp[i, p, 0], gp[i, p, 1]] += gv[i, gp[i, p, 2]] * gv[i, gp[i, p, 3]] * q[gp[i, p, 4]]
    if mean:
        for a in range(n):
            x[a] = xv[a]


@inline
def update(
    row_value, row_gradient, P, x, mean, t, sel, z, kinds, idx, par, cols, ncols, wrap, R,
    hval, y, B, S, SR, K, D, scale, sig, xv, Pw, ppos, hidx, psd_rtol, fpar,
) -> None:  # fmt: skip
    """The unscented update with the ``t`` rows taken (``z[sel[u]]`` their measurements).

    ``B`` holds ``Cᵀ`` (one row per row taken), ``scale`` the predicted
    measurement ``ẑ``, ``sig[:, n:n+t]`` the measurement residuals ``d_s``.
    Without ``mean`` only ``P`` (``x`` the nominal state).
    """
    n = x.shape[0]
    lam, wm0, wc0, wi = weights(n, fpar)
    cholesky_semidefinite(P, n + lam, Pw)  # L, the sigma points χ = x, x ± L[:, j]
    for s in range(2 * n + 1):  # ζ_s = h(χ_s)
        j = s - 1 if s <= n else s - 1 - n
        sign = 1.0 if s <= n else -1.0
        for a in range(n):
            xv[a] = x[a] if s == 0 else x[a] + sign * Pw[a, j]
        for u in range(t):
            same = s > 0  # L[:, j] zero on every state the row reads: the centre's value
            for c in range(ncols[sel[u]] if same else 0):
                if Pw[cols[sel[u], c], j] != 0.0:
                    same = False
                    break
            if same:
                sig[s, n + u] = sig[0, n + u]
            else:
                sig[s, n + u] = row_value(kinds[sel[u]], xv, idx, par, sel[u])
    for u in range(t):  # ẑ, then d_s = ζ_s − ẑ in place
        zu = weighted_mean(sig, n + u, wrap[sel[u]], n, wm0, wi)
        scale[u] = zu
        for s in range(2 * n + 1):
            d = sig[s, n + u] - zu
            sig[s, n + u] = angle_difference(d) if wrap[sel[u]] else d
    for u in range(t):  # S = Σ W^c d dᵀ + R
        for v in range(t):
            acc = R[sel[u], sel[v]] + wc0 * sig[0, n + u] * sig[0, n + v]
            for s in range(1, 2 * n + 1):
                acc += wi * sig[s, n + u] * sig[s, n + v]
            S[u, v] = acc
            SR[u, v] = acc
    for u in range(
        t
    ):  # Cᵀ[u, a] = Σ W^c d_su (χ_s − x)_a = W Σ_{j≤a} L[a, j] (d_{1+j} − d_{1+n+j})
        for a in range(n):
            acc = 0.0
            for j in range(a + 1):
                acc += Pw[a, j] * (sig[1 + j, n + u] - sig[1 + n + j, n + u])
            B[u, a] = wi * acc
    solve_gain(t, n, S, B, K)  # Kᵀ = S⁻¹ Cᵀ
    if mean:
        for u in range(t):  # x⁺ = x⁻ + K wrap(z − ẑ)
            yu = z[sel[u]] - scale[u]
            if wrap[sel[u]]:
                yu = wrap_angle(yu)
            for a in range(n):
                x[a] += K[u, a] * yu
    for u in range(t):  # D = S Kᵀ, then P⁺ = P⁻ − K D
        for a in range(n):
            acc = 0.0
            for v in range(t):
                acc += SR[u, v] * K[v, a]
            D[u, a] = acc
    for a in range(n):
        for b in range(a, n):
            acc = 0.0
            for u in range(t):
                acc += K[u, a] * D[u, b]
            P[a, b] -= acc
            P[b, a] = P[a, b]
