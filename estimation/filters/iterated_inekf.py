"""The iterated right-invariant EKF on SE(2)ᴺ as a part: Gauss–Newton updates in ``ξ``.

The prediction, the error coordinates and the covariance conversions are the
``inekf``'s (:mod:`estimation.filters.inekf`: ``ξ = log(X̂ X⁻¹)`` per vehicle,
``x̂ − x ≈ A(x̂) ξ``).  Only the update differs: the range, bearing and beacon
rows are not invariant, and the ``inekf`` linearises them once, at the
prediction.  Where the prediction is far from the truth (a heading error of
0.1 rad carried over kilometres puts the relative positions off by hundreds of
metres) that linearisation is poor, so here the update is iterated, as the
iterated EKF does (B. M. Bell and F. W. Cathey, "The iterated Kalman filter
update as a Gauss–Newton method", IEEE TAC 38(2), 1993), with the iterates
kept on the group and the rows linearised in the right-invariant error at each
iterate (Bell and Cathey's iteration written in the coordinates of Barrau and
Bonnabel, IEEE TAC 62(4), 2017; that combination is this module's, not taken
from a paper)::

    ξ_0 = 0,   X_i = exp(ξ_i) X̂⁻
    H_i = H(X_i) A(X_i)               (the rows' Jacobian in ξ at X_i)
    K_i = P⁻ H_iᵀ (H_i P⁻ H_iᵀ + R)⁻¹
    ξ_{i+1} = K_i (wrap(z − h(X_i)) + H_i ξ_i)

for ``i = 0 … I−1`` (``I = fpar[0]``, :data:`ITERATIONS`), then
``X̂⁺ = exp(ξ_I) X̂⁻`` and the Joseph form ``P⁺ = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ``
with the last ``H = H_{I−1}``, ``K = K_{I−1}`` (and the EKF's PSD floor).  It
is Gauss–Newton on ``½‖ξ‖²_{P⁻⁻¹} + ½‖z − h(exp(ξ) X̂⁻)‖²_{R⁻¹}`` with the
derivative of ``h(exp(ξ) X̂⁻)`` at ``ξ_i`` taken as ``H(X_i) A(X_i)``, i.e.
``exp(ξ_i + δ) ≈ exp(δ) exp(ξ_i)`` (first order in ``ξ_i``, the left Jacobian
of SE(2) dropped).  With ``I = 1`` it is the ``inekf`` exactly.

Each iteration is computed as the ``inekf`` computes its one: ``P_s = A(X_i) P Aᵀ``
in state coordinates with the sensors' own ``H``; the gain ``K_s`` and
``ξ_{i+1} = A(X_i)⁻¹ K_s (y + H A(X_i) ξ_i)``.  Along nominal states (the
planners' covariance rollouts, no ``mean``) nothing is iterated: the rows are
linearised at the nominal state, as the ``inekf`` does, so the predicted
covariance and the planning cost are the ``inekf``'s (= the EKF's).

Oracle: :func:`estimation.testing.numpy_inekf_run` with ``iterations`` (dense
numpy, ``exp`` by scipy's ``expm``), run by run at 1e-9.
"""

from __future__ import annotations

from estimation.filters import ekf, inekf
from estimation.filters.inekf import begin, export, predict, symmetrize  # noqa: F401
from estimation.jit import inline

#: Gauss–Newton iterations per update (``fpar[0]``).  On the thesis preset at
#: σθ₀ = 0.1 and 0.3 rad the second already gives the final error and ANEES of
#: the fifth to 0.2 % (measured while building it, 300 runs).
ITERATIONS = 2
PARAMS = (float(ITERATIONS),)


@inline
def update(
    row_value, row_gradient, P, x, mean, t, sel, z, kinds, idx, par, cols, ncols, wrap, R,
    hval, y, B, S, SR, K, D, scale, sig, xv, Pw, ppos, hidx, psd_rtol, fpar,
) -> None:  # fmt: skip
    """The iterated invariant update with the ``t`` rows taken (``z[sel[u]]`` their measurements).

    Scratch: ``sig[0, :n]`` the prediction ``x̂⁻``, ``sig[1, :n]`` the iterate
    ``ξ_i``, ``sig[2, :n]`` ``A(X_i) ξ_i`` then ``K_s y``; ``xv`` the iterate
    ``X_i`` in state coordinates; ``Pw`` the covariance at ``X_i``.  Without
    ``mean`` the ``inekf``'s update (``x`` the nominal state, nothing iterated):
    one pass of the loop with ``ξ = 0``, which leaves ``x`` as it was.
    """
    n = P.shape[0]
    # without ``mean`` one pass of the loop is the inekf's update at the nominal state
    # (ξ stays 0, so x comes back as it was); one code path, compiled once per kernel
    iterations = int(fpar[0]) if mean else 1
    for a in range(n):
        sig[0, a] = x[a]
        sig[1, a] = 0.0
        xv[a] = x[a]
    for it in range(iterations):
        if it > 0:  # X_i = exp(ξ_i) X̂⁻
            for a in range(n):
                xv[a] = sig[0, a]
            for i in range(hidx.shape[0]):
                h, px, py = hidx[i], ppos[i, 0], ppos[i, 1]
                inekf.exp_left(xv, px, py, h, sig[1, px], sig[1, py], sig[1, h])
        ekf.innovations(row_value, row_gradient, xv, mean, t, sel, z, kinds, idx, par, wrap,
                        hval, y)  # fmt: skip
        for i in range(hidx.shape[0]):  # A(X_i) ξ_i
            h, px, py = hidx[i], ppos[i, 0], ppos[i, 1]
            sig[2, px] = sig[1, px] - xv[py] * sig[1, h]
            sig[2, py] = sig[1, py] + xv[px] * sig[1, h]
            sig[2, h] = sig[1, h]
        for u in range(t):  # y ← wrap(z − h(X_i)) + H A(X_i) ξ_i
            j = sel[u]
            acc = y[j]
            for q in range(ncols[j]):
                acc += hval[u, q] * sig[2, cols[j, q]]
            y[j] = acc
        if it < iterations - 1:  # ξ_{i+1} = A(X_i)⁻¹ K_s y, P not touched
            for a in range(n):
                for b in range(n):
                    Pw[a, b] = P[a, b]
            inekf.frame(Pw, xv, ppos, hidx, 1.0, n)
            ekf.gain(Pw, t, sel, cols, ncols, hval, R, B, S, SR, K)
            for a in range(n):
                acc = 0.0
                for u in range(t):
                    acc += K[u, a] * y[sel[u]]
                sig[2, a] = acc
        else:  # the last: the inekf's Joseph update at X_i, K_s y gathered in x
            inekf.frame(P, xv, ppos, hidx, 1.0, n)
            for a in range(n):
                x[a] = 0.0
            ekf.joseph_update(P, x, mean, t, sel, cols, ncols, hval, R, y, B, S, SR, K, D, scale,
                              psd_rtol)  # fmt: skip
            inekf.frame(P, xv, ppos, hidx, -1.0, n)
            for a in range(n):
                sig[2, a] = x[a]
        for i in range(hidx.shape[0]):  # ξ_{i+1} = A(X_i)⁻¹ (K_s y)
            h, px, py = hidx[i], ppos[i, 0], ppos[i, 1]
            sig[1, px] = sig[2, px] + xv[py] * sig[2, h]
            sig[1, py] = sig[2, py] - xv[px] * sig[2, h]
            sig[1, h] = sig[2, h]
    for a in range(n):  # X̂⁺ = exp(ξ_I) X̂⁻
        x[a] = sig[0, a]
    for i in range(hidx.shape[0]):
        h, px, py = hidx[i], ppos[i, 0], ppos[i, 1]
        inekf.exp_left(x, px, py, h, sig[1, px], sig[1, py], sig[1, h])
