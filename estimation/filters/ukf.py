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

Cost, without changing a result beyond round-off (sums taken in another
order, 1e-16 relative per step; filterpy's oracle still agrees at 1e-9).
``L`` is lower triangular, so ``χ_{1+j}`` and ``χ_{1+n+j}`` leave every state
before ``j`` as it is: the vehicles whose whole block lies before ``j`` keep
the centre's step ``f(χ_0)`` (a vehicle's step reads only its own block), not
recomputed, which spares about a quarter of the steps of a pair and half of a
large team's.  Likewise a row reads only the states its gradient fills
(``cols``): it is evaluated at the centre and at the pairs ``j`` up to its
last state, the others give the centre's value (for a range between two
vehicles: 11 of 13 evaluations).  The points are drawn from ``L`` as they are
stepped or measured, never stored as such (one call site each for the model
and the rows: a second one costs seconds of compile), and kept by state row,
``r[a, s]`` (:func:`points_by_row`), so every sum over the points runs along
contiguous memory.

They are kept as **offsets from the centre's**, ``d_s = χ'_s − χ'_0`` (a row:
``ζ_s − ζ_0``; 0 where the centre's value is kept), so that no pass centres
them on the mean::

    x⁻ = χ'_0 + μ,   μ = Σ_{s≥1} W_s d_s        (an angle: d_s wrapped, the circular mean above)
    P⁻ = Σ_s W^c_s (d_s − μ)(d_s − μ)ᵀ + Q = W Σ_{s≥1} d_s d_sᵀ + (β − α²) μ μᵀ + Q

(``d_0 = 0``, ``Σ_{s≥1} W_s d_s = μ``, ``Σ_s W^c_s = 2 − α² + β``); ``ẑ``
and ``S`` likewise, and ``C = W Σ_j L[:, j] (d_{1+j} − d_{1+n+j})ᵀ``
(``χ_s − x⁻ = ±L[:, j]``, the centre's term 0, ``μ`` cancels), over the lower
triangle only.  An angle's residual is ``d_s − μ``, filterpy's
``wrap(ζ_s − ẑ)``: the same unless it leaves [−π, π), a point half a turn
from the mean.  :func:`spread` sums the ``+L`` and ``−L`` points in two
independent chains instead of adding each point's outer product into ``P`` in
turn.  ``Q``'s input matrix is evaluated after ``P⁻`` (``x`` is still the
prior) and added from the model's own entries.

Three things numba and LLVM do that cost time here, and how this module
avoids them: a wrap inside a loop over the points lets LLVM vectorise the
loop and speculate ``frem`` (a call to ``fmod``) on every point, where a
heading needs one almost never, so :func:`mean_offset` sums in a plain pass
and wraps in a second one taken only when an offset left [−π, π);
``sig.reshape`` calls numba's ``numba_attempt_nocopy_reshape`` helper, so the
by-row view is made by ``as_strided``; and every signed index loaded from a
table (a vehicle's block, ``Q``'s entries, a row's columns) gets a wraparound
check, so those loops run on unsigned indices.  Every change was measured
alone against the code before it, in one process, alternated
(docs/filters.md, "Speed", has the numbers and the changes tried and
dropped): the kernel is one function with everything inlined, and a change
that removes work can still move its code generation the wrong way.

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
def angle_difference(d: float) -> float:
    """``d`` wrapped to [−π, π), left bit for bit as it is when already inside."""
    return wrap_angle(d) if (d < -np.pi or d >= np.pi) else d


@inline
def mean_offset(r, row: int, angle: bool, n: int, wi: float) -> float:
    """``μ = Σ_{s≥1} W_s d_s`` of the offsets ``d_s = r[row, s]`` from the centre's value.

    The caller stores ``d_s = ζ_s − ζ_0`` (the centre's offset ``d_0 = 0`` is not
    summed), so the mean is ``ζ_0 + μ`` (``W^m_0 = 1 − Σ_{s≥1} W_s``).  For an
    angle the offsets are wrapped to [−π, π) first, in place: the circular mean
    in the tangent space at the central point, ``a_0 + Σ W_s wrap(a_s − a_0)``
    (the first Gauss–Newton step of the intrinsic mean on the circle, exact for
    a symmetric spread, free of trigonometric calls).  The offsets are summed in
    a plain pass (the ``+L`` and ``−L`` points in two chains); only when an
    angle's offset left [−π, π) are they wrapped and summed again (a wrap in the
    first pass would let LLVM speculate ``fmod`` on every point).
    """
    acc1 = 0.0
    acc2 = 0.0
    if not angle:
        for j in range(n):
            acc1 += r[row, 1 + j]
            acc2 += r[row, 1 + n + j]
        return wi * (acc1 + acc2)
    outside = False
    for j in range(n):
        d1 = r[row, 1 + j]
        d2 = r[row, 1 + n + j]
        acc1 += d1
        acc2 += d2
        outside |= (d1 < -np.pi) | (d1 >= np.pi) | (d2 < -np.pi) | (d2 >= np.pi)
    if outside:
        acc1 = 0.0
        acc2 = 0.0
        for j in range(n):
            d1 = angle_difference(r[row, 1 + j])
            d2 = angle_difference(r[row, 1 + n + j])
            r[row, 1 + j] = d1
            r[row, 1 + n + j] = d2
            acc1 += d1
            acc2 += d2
    return wi * (acc1 + acc2)


@inline
def points_by_row(sig):
    """``sig``'s storage as ``r[entry, s]`` (one row per state or measurement entry, a view).

    The sums over the sigma points then run along contiguous memory.
    """
    rows, points = sig.shape[1], sig.shape[0]
    step = sig.itemsize
    return np.lib.stride_tricks.as_strided(sig, (rows, points), (points * step, step))


@inline
def spread(r, row_a: int, row_b: int, n: int, w0: float, wi: float) -> float:
    """``w0 r[row_a, 0] r[row_b, 0] + W_i Σ_{s≥1} r[row_a, s] r[row_b, s]``.

    With the offsets ``d_s`` in ``r[:, s≥1]`` and their mean ``μ`` in ``r[:, 0]``
    (:func:`mean_offset`), ``w0 = β − α²`` gives the weighted covariance
    ``Σ_s W^c_s (d_s − μ)(d_s − μ)ᵀ = W_i Σ_{s≥1} d_s d_sᵀ + (β − α²) μ μᵀ``
    (``d_0 = 0``, ``Σ_{s≥1} W_s d_s = μ``, ``Σ_s W^c_s = 1 + 1 − α² + β``).
    The ``+L`` and ``−L`` points are summed in two independent chains.
    """
    acc1 = 0.0
    acc2 = 0.0
    for j in range(n):
        acc1 += r[row_a, 1 + j] * r[row_b, 1 + j]
        acc2 += r[row_a, 1 + n + j] * r[row_b, 1 + n + j]
    return w0 * r[row_a, 0] * r[row_b, 0] + wi * (acc1 + acc2)


@inline
def predict(
    model_step, model_jacobian, P, x, mean, um, q, dt, vmod, soff, coff, fe, nfe, gp, ngp,
    ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw, fpar,
) -> None:  # fmt: skip
    """The unscented prediction with the odometry ``um``: ``χ' = f(χ, ũ)``, mean, spread, ``+ Q``.

    ``Q = B(x) diag(q) B(x)ᵀ`` with each model's input matrix at the prior ``x``
    (its Jacobian entries ``gv1``, one vehicle at a time; ``fv`` and ``gv`` are
    not used).  With ``mean`` the estimate becomes ``x⁻``; without it ``x`` is
    left as given (the covariance rollout).  ``Pw`` holds ``L``, ``sig`` by row
    (:func:`points_by_row`) the stepped points' offsets from the centre's and,
    in column 0, their mean ``μ``.
    """
    n = x.shape[0]
    nv = vmod.shape[0]
    lam, wm0, wc0, wi = weights(n, fpar)
    cholesky_semidefinite(P, n + lam, Pw)  # L, the sigma points χ = x, x ± L[:, j]
    r = points_by_row(sig)
    for s in range(2 * n + 1):  # χ'_s = f(χ_s, ũ), vehicle by vehicle, into r[:, s]
        j = s - 1 if s <= n else s - 1 - n  # the column of L that χ_s adds
        sign = 1.0 if s <= n else -1.0
        # L[:, j] is 0 above row j: the vehicles whose whole block lies before j
        # (the first i0; the blocks are in order) keep the centre's state and step,
        # an offset of 0.  The others are drawn, stepped and stored from state e on.
        # (Unsigned indices: numba checks a signed index for wraparound.)
        i0 = 0
        if s > 0:
            while i0 < nv and (soff[i0 + 1] if i0 + 1 < nv else n) <= j:
                i0 += 1
        e = np.uint64(soff[i0] if i0 < nv else n)
        for a in range(np.uint64(0), e):
            r[a, s] = 0.0
        for a in range(e, np.uint64(n)):
            xv[a] = x[a] if s == 0 else x[a] + sign * Pw[a, j]
        for i in range(i0, nv):
            model_step(vmod[i], xv, soff[i], um, coff[i], dt, xv)
        if s == 0:
            for a in range(n):
                r[a, 0] = xv[a]
        else:
            for a in range(e, np.uint64(n)):  # the offset from the centre's step
                r[a, s] = xv[a] - r[a, 0]
    for a in range(n):  # x⁻ = χ'_0 + μ, μ into r[a, 0] (angles: circular mean)
        mu = mean_offset(r, a, amask[a], n, wi)
        xv[a] = r[a, 0] + mu
        r[a, 0] = mu
    w0 = wc0 - wm0 - 1.0  # β − α²: P⁻ = Σ W^c (d − μ)(d − μ)ᵀ from the offsets d
    for a in range(n):  # P⁻, upper triangle, mirrored
        for b in range(np.uint64(a), np.uint64(n)):
            P[a, b] = spread(r, a, b, n, w0, wi)
    for a in range(n):
        for b in range(np.uint64(a + 1), np.uint64(n)):
            P[b, a] = P[a, b]
    for i in range(nv):  # + B diag(q) Bᵀ, B at the prior (x is not yet stepped)
        model_jacobian(vmod[i], x, soff[i], um, coff[i], dt, fv1, gv1)
        for p in range(ngp[i]):
            a, b = np.uint64(gp[i, p, 0]), np.uint64(gp[i, p, 1])
            e, f, c = np.uint64(gp[i, p, 2]), np.uint64(gp[i, p, 3]), np.uint64(gp[i, p, 4])
            P[a, b] += gv1[e] * gv1[f] * q[c]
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
    measurement ``ẑ``, ``sig``'s rows ``n..n+t`` (:func:`points_by_row`) the
    measurements' offsets ``d_s = ζ_s − ζ_0`` and their mean ``μ`` in column 0
    (once ``S`` is formed, ``d_{1+j}`` is replaced by ``d_{1+j} − d_{1+n+j}``),
    ``xv`` a point on the states a row reads.
    Without ``mean`` only ``P`` (``x`` the nominal state).
    """
    n = x.shape[0]
    lam, wm0, wc0, wi = weights(n, fpar)
    cholesky_semidefinite(P, n + lam, Pw)  # L, the sigma points χ = x, x ± L[:, j]
    r = points_by_row(sig)
    for a in range(n):  # the states a row does not read stay at x⁻
        xv[a] = x[a]
    for u in range(t):  # ζ_s = h(χ_s), row by row, into r[n + u, :]
        ju = sel[u]
        nc = ncols[ju]
        last = 0  # the last state the row reads; L[:, j] is 0 above row j
        for c in range(nc):
            last = max(last, cols[ju, c])
        nj = min(last + 1, n)  # the pairs j < nj move the row's states
        for j in range(nj, n):  # the others leave them at x⁻: offset 0
            r[n + u, 1 + j] = 0.0
            r[n + u, 1 + n + j] = 0.0
        for q in range(1 + 2 * nj):  # the centre (xv is x⁻ there), then the pairs' points
            j = q - 1 if q <= nj else q - 1 - nj
            s = 0 if q == 0 else (1 + j if q <= nj else 1 + n + j)
            if q > 0:
                sign = 1.0 if q <= nj else -1.0
                for c in range(nc):
                    a = np.uint64(cols[ju, c])
                    xv[a] = x[a] + sign * Pw[a, j]
            h = row_value(kinds[ju], xv, idx, par, ju)
            r[n + u, s] = h if q == 0 else h - r[n + u, 0]  # offsets from the centre's
        for c in range(nc):
            xv[cols[ju, c]] = x[cols[ju, c]]
    for u in range(t):  # ẑ = ζ_0 + μ, μ into r[n + u, 0] (angle rows: circular mean)
        mu = mean_offset(r, n + u, wrap[sel[u]], n, wi)
        scale[u] = r[n + u, 0] + mu
        r[n + u, 0] = mu
    w0 = wc0 - wm0 - 1.0  # β − α²
    for u in range(t):  # S = Σ W^c (d − μ)(d − μ)ᵀ + R
        for v in range(t):
            acc = R[sel[u], sel[v]] + spread(r, n + u, n + v, n, w0, wi)
            S[u, v] = acc
            SR[u, v] = acc
    # Cᵀ[u, a] = Σ W^c d_su (χ_s − x)_a = W Σ_{j≤a} L[a, j] (d_{1+j} − d_{1+n+j})
    for u in range(t):
        for j in range(n):  # the differences in place of the +L points (S is done)
            r[n + u, 1 + j] -= r[n + u, 1 + n + j]
        for a in range(n):
            acc = 0.0
            for j in range(a + 1):
                acc += Pw[a, j] * r[n + u, 1 + j]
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
        for b in range(np.uint64(a), np.uint64(n)):
            acc = 0.0
            for u in range(t):
                acc += K[u, a] * D[u, b]
            P[a, b] -= acc
            P[b, a] = P[a, b]
