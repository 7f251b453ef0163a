"""The extended Kalman filter as a part: Joseph-form update with a PSD floor (thesis §3.1.3).

The compiled steps below are the filter's only implementation of its algebra;
the Monte Carlo kernel, the planners' and the refiner's covariance rollouts and
the numpy front (:func:`estimation.filters.predict` / :func:`~estimation.filters.update`)
all call them through :mod:`estimation.compiled`.  They take the model's and the
sensors' derivatives already evaluated (the kernel evaluates the parts), so the
filter never contains a model:

* prediction (eq. 3.16–3.18): ``P⁻ = F P Fᵀ + G Σu Gᵀ`` with ``F = I + Σ_e fv_e E_e``
  given by the model's sparse entries (``(F − I)² = 0``, so the row and column
  passes work in place) and ``G = B Δt`` by its input-matrix entries, ``Σu``
  diagonal: every vehicle's rows (:func:`predict_rows`), then every vehicle's
  columns and noise (:func:`predict_columns`);
* update (eq. 3.20–3.22): ``S = H P Hᵀ + R``, ``K = P Hᵀ S⁻¹`` (Cholesky, never
  an inverse), ``x⁺ = x⁻ + K y`` and the Joseph form
  ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ`` as rank-m corrections on the rows
  taken, each row of ``H`` sparse (its kind's columns);
* floor: when a row's posterior variance falls below round-off the covariance is
  clipped to ``V max(Λ, τ) Vᵀ`` (:mod:`estimation.psd`).

Every helper takes plain arrays and indices, never tuples or slices: numba
reference-counts every array taken out of a tuple or sliced, and doing that in
the inner loops made the kernel two to three times slower.
"""

from __future__ import annotations

import numpy as np
from numba.extending import register_jitable

from estimation.filters.common import team_step
from estimation.jit import inline
from estimation.models import wrap_angle


@inline
def predict_rows(P, fv, fe, nfe, i: int) -> None:
    """In place, vehicle ``i``'s rows: ``P ← Φ_i P`` (eq. 3.17, first half).

    ``fe[i, e] = (r, c)`` (joint indices) carry ``fv[i, e]`` of ``Φ_i − I``; no
    entry reads a row another writes (``(Φ_i − I)² = 0``), so the axpys work in
    place.  The kernels apply every vehicle's rows, then every vehicle's columns
    (:func:`predict_columns`): ``F P Fᵀ`` in the order the thesis writes it.
    """
    n = P.shape[0]
    for e in range(nfe[i]):
        r = fe[i, e, 0]
        c = fe[i, e, 1]
        f = fv[i, e]
        for j in range(n):
            P[r, j] += f * P[c, j]


@inline
def predict_columns(P, fv, gv, fe, nfe, gp, ngp, i: int, q) -> None:
    """In place, vehicle ``i``'s columns and noise: ``P ← P Φ_iᵀ + B_i diag(q) B_iᵀ``.

    After :func:`predict_rows` of every vehicle this completes eq. 3.17–3.18,
    ``P⁻ = F P Fᵀ + G Σu Gᵀ``.  The nonzero entries of ``B_i diag(q) B_iᵀ`` are
    listed in ``gp[i, p] = (r1, r2, e1, e2, c)``: ``gv[i, e1] gv[i, e2] q[c]`` at
    ``(r1, r2)``, one per pair of entries of the input matrix ``B_i`` in the same
    control column c (:func:`estimation.compiled.pack_team`); ``q[c] = (σ_c Δt)²``
    is the odometry variance of control c over this step (0 while holding), so
    ``B diag(q) Bᵀ = Γ Σu Γᵀ`` with ``Γ = B Δt``.
    """
    n = P.shape[0]
    for e in range(nfe[i]):
        r = fe[i, e, 0]
        c = fe[i, e, 1]
        f = fv[i, e]
        for j in range(n):
            P[j, r] += f * P[j, c]
    for p in range(ngp[i]):
        P[gp[i, p, 0], gp[i, p, 1]] += gv[i, gp[i, p, 2]] * gv[i, gp[i, p, 3]] * q[gp[i, p, 4]]


@inline
def solve_gain(t: int, n: int, S, B, K) -> None:
    """``K = B S⁻¹`` on ``t`` rows, ``S`` (t × t, positive definite) by its Cholesky factor.

    ``B`` and ``K`` are stored transposed (one row per measurement row); ``S`` is
    overwritten by its lower Cholesky factor.  Never an inverse.  The EKF's and
    the UKF's gains both solve here.
    """
    if t == 1:
        for a in range(n):
            K[0, a] = B[0, a] / S[0, 0]
        return
    # S = L Lᵀ in place (lower triangle), then L Lᵀ K = B row by row, all states at once
    for u in range(t):
        for v in range(u + 1):
            acc = S[u, v]
            for q in range(v):
                acc -= S[u, q] * S[v, q]
            S[u, v] = np.sqrt(acc) if u == v else acc / S[v, v]
    for u in range(t):  # forward: L y = b
        for a in range(n):
            K[u, a] = B[u, a]
        for q in range(u):
            s = S[u, q]
            for a in range(n):
                K[u, a] -= s * K[q, a]
        d = S[u, u]
        for a in range(n):
            K[u, a] /= d
    for u in range(t - 1, -1, -1):  # backward: Lᵀ k = y
        for q in range(u + 1, t):
            s = S[q, u]
            for a in range(n):
                K[u, a] -= s * K[q, a]
        d = S[u, u]
        for a in range(n):
            K[u, a] /= d


@inline
def gain(P, t: int, sel, cols, ncols, hval, R, B, S, SR, K) -> None:
    """``B = P Hᵀ``, ``S = H P Hᵀ + R`` and ``K = B S⁻¹`` on the ``t`` rows taken.

    ``B`` and ``K`` are stored transposed, one row per measurement row (``B[u]``
    is column u of ``P Hᵀ``), so the loops over the state run along contiguous
    memory.  Row ``u`` of ``H`` has ``ncols[sel[u]]`` nonzero entries ``hval[u, q]``
    at the columns ``cols[sel[u], q]``; ``S`` is solved by its Cholesky factor
    (it is symmetric positive definite), never inverted; a copy ``SR = S`` is
    kept for the Joseph form.
    """
    n = P.shape[0]
    for u in range(t):  # B[u] = (P Hᵀ)[:, u]
        j = sel[u]
        for a in range(n):
            acc = 0.0
            for q in range(ncols[j]):
                acc += P[a, cols[j, q]] * hval[u, q]
            B[u, a] = acc
    for u in range(t):  # S = H B + R
        j = sel[u]
        for v in range(t):
            acc = R[j, sel[v]]
            for q in range(ncols[j]):
                acc += hval[u, q] * B[v, cols[j, q]]
            S[u, v] = acc
            SR[u, v] = acc
    solve_gain(t, n, S, B, K)


@inline
def correct(x, t: int, sel, K, y) -> None:
    """``x⁺ = x⁻ + K y`` on the ``t`` rows taken (``y`` the innovations, angle rows wrapped)."""
    for u in range(t):
        yj = y[sel[u]]
        for a in range(x.shape[0]):
            x[a] += K[u, a] * yj


@inline
def joseph(P, t: int, K, B, D, SR) -> None:
    """In place: ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ`` on the ``t`` rows taken.

    Expanded, with ``B = P Hᵀ`` and ``S = H P Hᵀ + R`` (``SR``), the Joseph form is
    ``P⁺ = P − K Bᵀ − B Kᵀ + K S Kᵀ = P − K Bᵀ + D Kᵀ`` with ``D = K S − B``: an
    identity for *any* gain (no ``K = B S⁻¹`` used), so it keeps the Joseph
    form's first-order insensitivity to gain errors.  ``P⁺`` is symmetric, so
    only the upper triangle is computed, then mirrored.
    """
    n = P.shape[0]
    for u in range(t):  # D[u] = (K S − B)[:, u]
        for a in range(n):
            D[u, a] = -B[u, a]
        for v in range(t):
            s = SR[v, u]
            for a in range(n):
                D[u, a] += s * K[v, a]
    for u in range(t):  # P ← P − K Bᵀ + D Kᵀ, upper triangle
        for a in range(n):
            da = D[u, a]
            ka = K[u, a]
            for b in range(a, n):
                P[a, b] += da * K[u, b] - ka * B[u, b]
    for a in range(n):  # mirror
        for b in range(a + 1, n):
            P[b, a] = P[a, b]


@inline
def row_variance(P, u: int, j: int, cols, ncols, hval) -> float:
    """``h_u P h_uᵀ`` on the row's columns."""
    acc = 0.0
    for q in range(ncols[j]):
        for p in range(ncols[j]):
            acc += hval[u, q] * hval[u, p] * P[cols[j, q], cols[j, p]]
    return acc


@inline
def row_scale(P, u: int, j: int, cols, ncols, hval) -> float:
    """``|h_u| |P| |h_u|ᵀ`` on the row's columns: the round-off scale of :func:`row_variance`."""
    acc = 0.0
    for q in range(ncols[j]):
        for p in range(ncols[j]):
            acc += abs(hval[u, q] * hval[u, p] * P[cols[j, q], cols[j, p]])
    return acc


@register_jitable
def eigen_floor(P, rtol: float) -> None:
    """In place: ``P ← V max(Λ, τ) Vᵀ``, ``τ = rtol · max diag P`` (:mod:`estimation.psd`)."""
    n = P.shape[0]
    top = 0.0
    for a in range(n):
        top = max(top, P[a, a])
    w, V = np.linalg.eigh(P)
    for a in range(n):
        w[a] = max(w[a], rtol * top)
    for a in range(n):
        for b in range(a, n):
            acc = 0.0
            for c in range(n):
                acc += V[a, c] * w[c] * V[b, c]
            P[a, b] = acc
            P[b, a] = acc


@inline
def symmetrize(P) -> None:
    """In place: ``P ← (P + Pᵀ) / 2`` against round-off asymmetry."""
    n = P.shape[0]
    for a in range(n):
        for b in range(a + 1, n):
            v = 0.5 * (P[a, b] + P[b, a])
            P[a, b] = v
            P[b, a] = v


@inline
def begin(P, x, ppos, hidx) -> None:
    """The initial covariance, given in state coordinates, is already the EKF's (nothing to do)."""
    return


@inline
def export(P, x, Pw, ppos, hidx):
    """The covariance in state coordinates ``x̂ − x``: the EKF's own ``P`` (no copy)."""
    return P


@inline
def predict(
    model_step, model_jacobian, P, x, mean, um, q, dt, vmod, soff, coff, fe, nfe, gp, ngp,
    ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw, fpar,
) -> None:  # fmt: skip
    """The EKF prediction at the prior ``x`` with the odometry ``um`` (eq. 3.11, 3.16–3.18).

    Each model's Jacobian entries at the prior (``fv1``/``gv1`` one vehicle's,
    gathered into ``fv``/``gv`` per vehicle), then every vehicle's rows
    (:func:`predict_rows`), then every vehicle's columns and noise
    (:func:`predict_columns`), ``q[c] = moving · (σ_c Δt)²``: ``P⁻ = F P Fᵀ + G Σu Gᵀ``.
    With ``mean`` the estimate is stepped too, ``x⁻ = f(x, ũ)``; without it
    (the covariance rollout along nominal states) ``x`` is left as it is.
    """
    for i in range(vmod.shape[0]):  # vehicle i's rows need only its own Jacobian
        model_jacobian(vmod[i], x, soff[i], um, coff[i], dt, fv1, gv1)
        for e in range(nfe[i]):
            fv[i, e] = fv1[e]
        for e in range(gv1.shape[0]):
            gv[i, e] = gv1[e]
        predict_rows(P, fv, fe, nfe, i)
    for i in range(vmod.shape[0]):
        predict_columns(P, fv, gv, fe, nfe, gp, ngp, i, q)
    if mean:
        team_step(model_step, x, um, dt, vmod, soff, coff)


@inline
def innovations(
    row_value, row_gradient, x, mean, t, sel, z, kinds, idx, par, wrap, hval, y
) -> None:
    """Each taken row's innovation ``y_j = z_j − h_j(x)`` (angle rows wrapped) and its gradient.

    ``z`` is indexed by row (``z[sel[u]]``), ``y`` likewise; ``hval[u]`` gets row
    ``u``'s nonzero ``H`` entries at ``x``.  Without ``mean`` only the gradients.
    """
    for u in range(t):
        j = sel[u]
        if mean:
            yj = z[j] - row_value(kinds[j], x, idx, par, j)
            if wrap[j]:
                yj = wrap_angle(yj)  # angle residuals wrapped (h and z both unwrapped)
            y[j] = yj
        row_gradient(kinds[j], x, idx, par, j, hval, u)


@inline
def joseph_update(P, x, mean, t, sel, cols, ncols, hval, R, y, B, S, SR, K, D, scale, psd_rtol):
    """Gain, correction ``x⁺ = x⁻ + K y`` (with ``mean``), Joseph form, PSD floor.

    The floor acts when a row's posterior variance ``h P⁺ hᵀ`` fell below
    ``psd_rtol`` times its round-off scale ``|h| |P⁻| |h|ᵀ``.
    """
    gain(P, t, sel, cols, ncols, hval, R, B, S, SR, K)
    if mean:
        correct(x, t, sel, K, y)
    for u in range(t):
        scale[u] = row_scale(P, u, sel[u], cols, ncols, hval)
    joseph(P, t, K, B, D, SR)
    for u in range(t):
        # (an infinite scale: P is no longer finite, and eigh would raise; leave it)
        if row_variance(P, u, sel[u], cols, ncols, hval) < psd_rtol * scale[u] < np.inf:
            eigen_floor(P, psd_rtol)
            break


@inline
def update(
    row_value, row_gradient, P, x, mean, t, sel, z, kinds, idx, par, cols, ncols, wrap, R,
    hval, y, B, S, SR, K, D, scale, sig, xv, Pw, ppos, hidx, psd_rtol, fpar,
) -> None:  # fmt: skip
    """The EKF update with the ``t`` rows taken, ``z`` their measurements (eq. 3.20–3.22).

    Innovations and gradients at the prediction ``x`` (:func:`innovations`), then
    :func:`joseph_update`.  Without ``mean`` (the covariance rollout) ``z`` is
    not read and ``x`` is the nominal state, where ``H`` is taken.
    """
    innovations(row_value, row_gradient, x, mean, t, sel, z, kinds, idx, par, wrap, hval, y)
    joseph_update(P, x, mean, t, sel, cols, ncols, hval, R, y, B, S, SR, K, D, scale, psd_rtol)
