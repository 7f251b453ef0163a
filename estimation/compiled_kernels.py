"""The compiled loops: the Monte Carlo run and the batched covariance rollout (a template).

This file is not imported as it stands: :func:`estimation.compiled.kernels`
appends it to the dispatch it generates from the registered parts (the names
``model_step``, ``model_jacobian``, ``row_value``, ``row_gradient``,
``row_sight`` below) and to the scenario's filter (``filter_begin``,
``filter_predict``, ``filter_update``, ``filter_export``, ``filter_symmetrize``:
that one filter's functions, so a kernel compiles no other filter's code),
writes the whole as one module into the cache directory under a name that
hashes every source it contains, and imports that.  So numba's on-disk cache, which sees only
the file a function is defined in, is never stale: a change to any part or to
this file gives a new module.

The loops never name a vehicle model, a sensor kind or a filter: per vehicle
they call the model by its id (its step, its sparse Jacobian entries), per row
the sensor kind by its id (value, gradient over its own columns, line of sight),
and the filter's per-step entries (:mod:`estimation.filters`), handing it the
model and sensor dispatch as arguments.  Every helper takes plain arrays and indices, never
tuples or slices (numba reference-counts those, which made the kernel two to
three times slower).

The loops (``mc_run``, ``rollout_run``, ``fly_run``) run the items ``lo:hi``
of their first axis, release the GIL and are compiled by
:class:`estimation.jit.Compiler`; :func:`estimation.threads.over_range` calls
them on chunks of the whole range from threads.
"""

# ruff: noqa: F821  (the dispatch names are defined by the generated header)

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _put(out, r, v):
    """``out[r, :] = v``, entry by entry.

    A slice assignment compiles numba's broadcasting copy with its shape-mismatch
    error, whose message is built from strings at run time: each such line cost
    about a second of a kernel's cold compile (the EKF's Monte Carlo kernel 18–19 s
    → 13.5–15 s of CPU with these four helpers; the copies are the same bits).
    """
    for a in range(v.shape[0]):
        out[r, a] = v[a]


@numba.njit(cache=True, inline="always")
def _put2(out, r, i, v):
    """``out[r, i, :] = v``, entry by entry (:func:`_put`)."""
    for a in range(v.shape[0]):
        out[r, i, a] = v[a]


@numba.njit(cache=True, inline="always")
def _put_matrix(out, r, M):
    """``out[r, :, :] = M``, entry by entry (:func:`_put`)."""
    for a in range(M.shape[0]):
        for b in range(M.shape[1]):
            out[r, a, b] = M[a, b]


@numba.njit(cache=True, inline="always")
def _put2_matrix(out, r, i, M):
    """``out[r, i, :, :] = M``, entry by entry (:func:`_put`)."""
    for a in range(M.shape[0]):
        for b in range(M.shape[1]):
            out[r, i, a, b] = M[a, b]


@numba.njit(cache=True, inline="always")
def _squared_errors(sq, r, k, x, X, ppos, npos):
    """``sq[r, k, i] = ‖p̂i − pi‖²`` for every vehicle at step k [m²]."""
    for i in range(sq.shape[2]):
        acc = 0.0
        for d in range(npos[i]):
            e = x[ppos[i, d]] - X[k, ppos[i, d]]
            acc += e * e
        sq[r, k, i] = acc


@numba.njit(cache=True, inline="always")
def _odometry(um, U, moving, sig_u, odometry, r, k, cveh):
    """``ũ = u + σ n`` per control at step k of run r, zero noise for a vehicle that holds."""
    for j in range(um.shape[0]):
        um[j] = U[k, j] + sig_u[j] * moving[k, cveh[j]] * odometry[r, k, j]


@numba.njit(cache=True, inline="always")
def _noise(q, moving, k, sig_u, dt, cveh):
    """``q[c] = moving · (σ_c Δt)²``: the odometry variance of control c over step k.

    ``Γ Σu Γᵀ = B diag(q) Bᵀ``; no odometry noise on a vehicle that holds.
    """
    for c in range(q.shape[0]):
        q[c] = moving[k, cveh[c]] * (sig_u[c] * dt) ** 2


@numba.njit(cache=True, inline="always")
def _step(x, um, dt, vmod, soff, coff):
    """In place: every vehicle's Euler step (its model's ``step``)."""
    for i in range(vmod.shape[0]):
        model_step(vmod[i], x, soff[i], um, coff[i], dt, x)


@numba.njit(cache=True, inline="always")
def _select(sel, x, measured, k, kinds, idx, par, gate, min_range):
    """Rows taken at the estimate ``x``: measured and not gated, their indices into ``sel``.

    Returns the number of rows taken and whether a measured row was gated (a
    gated kind's line of sight at the prediction shorter than ``min_range``,
    where ``H`` is undefined).
    """
    taken = 0
    gated = False
    for j in range(measured.shape[1]):
        if measured[k, j]:
            if gate[j] and row_sight(kinds[j], x, idx, par, j) < min_range:
                gated = True
            else:
                sel[taken] = j
                taken += 1
    return taken, gated


@numba.njit(cache=True, inline="always")
def _scratch(n, m, nu, C, fe, gp):
    """The scratch arrays of one run, allocated once per run and handed to the filter entries.

    ``(um, q, fv1, gv1, fv, gv, y, zt, sel, hval, B, Kg, D, S, SR, scale, sig, xv, Pw)``
    for ``n`` state entries, ``m`` rows, ``nu`` controls and ``C`` columns per row
    (shapes in :mod:`estimation.filters`): the odometry ``um`` and its variances
    ``q`` of a step; one vehicle's Jacobian entries (``fv1``, ``gv1``) and every
    vehicle's (``fv``, ``gv``); innovations ``y`` and measurements ``zt`` by row;
    the rows taken ``sel`` and their nonzero ``H`` entries ``hval``; ``B = (P Hᵀ)ᵀ``,
    ``Kg = Kᵀ``, ``D = (K S − B)ᵀ``; ``S`` (``H P Hᵀ + R``, then its Cholesky
    factor) and its copy ``SR``; each row's round-off scale ``|h| |P⁻| |h|ᵀ``; a
    filter's sigma points and their measurements ``sig``, a state ``xv`` and a
    covariance ``Pw`` (e.g. exported).  Unpacked at once by the caller: no array is
    reached through the tuple inside a loop.
    """
    return (
        np.empty(nu),
        np.empty(nu),
        np.zeros(fe.shape[1]),
        np.zeros(gp.shape[1]),
        np.zeros((fe.shape[0], fe.shape[1])),
        np.zeros((fe.shape[0], gp.shape[1])),
        np.zeros(m),
        np.zeros(m),
        np.empty(m, dtype=np.int64),
        np.empty((m, C)),
        np.empty((m, n)),
        np.empty((m, n)),
        np.empty((m, n)),
        np.empty((m, m)),
        np.empty((m, m)),
        np.empty(m),
        np.empty((2 * n + 1, n + m)),
        np.empty(n),
        np.empty((n, n)),
    )


@numba.njit(cache=True, nogil=True, pipeline_class=Compiler)
def mc_run(truth, noise, rows, team, out, lo, hi):  # pragma: no cover - numba
    """Fill ``out`` for the runs ``lo:hi`` of ``noise`` along ``truth``.

    Per run: record (the filter's covariance in state coordinates), odometry,
    predict (filter, at the prior, stepping the mean), the dead reckoning
    (model), select the rows, measure, update (filter).
    """
    # Unpacked before the loop: numba re-counts references on each access through a tuple.
    X, U, moving, z_true, measured, arrival = truth
    sig_u, sig_z, odometry, measurement, x0, P0 = noise
    kinds, idx, par, cols, ncols, gate, wrap, R, dt, min_range, psd_rtol, fpar = rows
    vmod, soff, coff, fe, nfe, gp, ngp, cveh, ppos, npos, hidx, amask = team
    est_arr, cov_arr, dr_arr, est_fin, cov_fin, sq, dr_sq, gated, hx, hP = out
    K, n, m = U.shape[0], X.shape[1], kinds.shape[0]
    C = cols.shape[1]
    for r in range(lo, hi):
        x = x0[r].copy()
        dr = x0[r].copy()
        P = P0.copy()
        filter_begin(P, x, ppos, hidx)  # P0 is given in state coordinates
        um, q, fv1, gv1, fv, gv, y, zt, sel, hval, B, Kg, D, S, SR, scale, sig, xv, Pw = _scratch(
            n, m, U.shape[1], C, fe, gp
        )
        for k in range(K + 1):
            # ---- record step k
            _squared_errors(sq, r, k, x, X, ppos, npos)
            _squared_errors(dr_sq, r, k, dr, X, ppos, npos)
            keep = r < hx.shape[0]  # the covariance in state coordinates only where kept
            for i in range(arrival.shape[0]):
                keep = keep or k == arrival[i]
            if keep:
                Pe = filter_export(P, x, Pw, ppos, hidx)
                for i in range(arrival.shape[0]):
                    if k == arrival[i]:
                        _put2(est_arr, r, i, x)
                        _put2_matrix(cov_arr, r, i, Pe)
                        _put2(dr_arr, r, i, dr)
                if r < hx.shape[0]:
                    _put2(hx, r, k, x)
                    _put2_matrix(hP, r, k, Pe)
            if k == K:
                break
            # ---- odometry, then predict (at the prior): covariance and state
            _odometry(um, U, moving, sig_u, odometry, r, k, cveh)
            _noise(q, moving, k, sig_u, dt, cveh)
            filter_predict(model_step, model_jacobian, P, x, True, um, q, dt, vmod, soff, coff,
                           fe, nfe, gp, ngp, ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw,
                           fpar)  # fmt: skip
            _step(dr, um, dt, vmod, soff, coff)
            # ---- update with the rows measured at the true state k+1, not gated
            t, skipped = _select(sel, x, measured, k, kinds, idx, par, gate, min_range)
            if skipped:
                gated[r] += 1
            if t == 0:
                filter_symmetrize(P)
                continue
            for u in range(t):
                j = sel[u]
                zt[j] = z_true[k, j] + sig_z[j] * measurement[r, k, j]
            filter_update(row_value, row_gradient, P, x, True, t, sel, zt, kinds, idx, par, cols,
                          ncols, wrap, R, hval, y, B, S, SR, Kg, D, scale, sig, xv, Pw, ppos,
                          hidx, psd_rtol, fpar)  # fmt: skip
        _put(est_fin, r, x)
        _put_matrix(cov_fin, r, filter_export(P, x, Pw, ppos, hidx))


@numba.njit(cache=True, nogil=True, pipeline_class=Compiler)
def rollout_run(X, U, moving, measured, arrival, P0, sig_u, rows, team, out, before, final, hist,
                lo, hi):  # fmt: skip
    """Covariance-only rollout of the plans ``lo:hi`` along their nominal states (no noise).

    For k = 0..K−1: the filter's prediction at ``(X[k], U[k])`` (no odometry
    noise while holding), then its update with the rows in range at ``X[k+1]``
    and not gated there.  Fills, per plan and vehicle, the position variance
    ``Σ_d P[p_d, p_d]`` at the arrival step (``out``) and one step before it
    (``before``, step 0 for an arrival at 0), and the final covariance of each
    plan (``final``, shape (b, n, n), or (0, n, n) to skip) and every covariance
    (``hist``, shape (b, K+1, n, n), or (0, 1, n, n) to skip).  ``P0`` has shape
    (b, n, n) or (1, n, n) (shared).  Every covariance in and out is in state
    coordinates (``filter_export``), whatever the filter's own.
    """  # pragma: no cover - numba
    kinds, idx, par, cols, ncols, gate, wrap, R, dt, min_range, psd_rtol, fpar = rows
    vmod, soff, coff, fe, nfe, gp, ngp, cveh, ppos, npos, hidx, amask = team
    n, m = X.shape[2], kinds.shape[0]
    K = U.shape[1]
    C = cols.shape[1]
    for b in range(lo, hi):
        P = P0[0].copy()
        if P0.shape[0] > 1:
            for a in range(n):
                for c in range(n):
                    P[a, c] = P0[b, a, c]
        x = np.empty(n)
        for a in range(n):
            x[a] = X[b, 0, a]
        filter_begin(P, x, ppos, hidx)
        um, q, fv1, gv1, fv, gv, y, zt, sel, hval, B, Kg, D, S, SR, scale, sig, xv, Pw = _scratch(
            n, m, U.shape[2], C, fe, gp
        )
        mv = moving[b]
        ms = measured[b]
        for k in range(K + 1):
            for a in range(n):
                x[a] = X[b, k, a]
            keep = hist.shape[0] > 0  # the covariance in state coordinates only where kept
            for i in range(arrival.shape[1]):
                keep = keep or k == arrival[b, i] or k == max(arrival[b, i] - 1, 0)
            if keep:
                Pe = filter_export(P, x, Pw, ppos, hidx)
                if hist.shape[0] > 0:
                    _put2_matrix(hist, b, k, Pe)
                for i in range(arrival.shape[1]):
                    if k == arrival[b, i] or k == max(arrival[b, i] - 1, 0):
                        v = 0.0
                        for d in range(npos[i]):
                            v += Pe[ppos[i, d], ppos[i, d]]
                        if k == arrival[b, i]:
                            out[b, i] = v
                        if k == max(arrival[b, i] - 1, 0):
                            before[b, i] = v
            if k == K:
                break
            for a in range(um.shape[0]):
                um[a] = U[b, k, a]
            _noise(q, mv, k, sig_u, dt, cveh)
            filter_predict(model_step, model_jacobian, P, x, False, um, q, dt, vmod, soff, coff,
                           fe, nfe, gp, ngp, ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw,
                           fpar)  # fmt: skip
            for a in range(n):
                x[a] = X[b, k + 1, a]
            t, _ = _select(sel, x, ms, k, kinds, idx, par, gate, min_range)
            if t == 0:
                filter_symmetrize(P)
                continue
            filter_update(row_value, row_gradient, P, x, False, t, sel, zt, kinds, idx, par, cols,
                          ncols, wrap, R, hval, y, B, S, SR, Kg, D, scale, sig, xv, Pw, ppos,
                          hidx, psd_rtol, fpar)  # fmt: skip
        if final.shape[0] > 0:
            _put_matrix(final, b, filter_export(P, x, Pw, ppos, hidx))


@numba.njit(cache=True, inline="always")
def _mahalanobis(P, t, sel, cols, ncols, hval, R, y, S, v):
    """``yᵀ (H P Hᵀ + R)⁻¹ y`` of the ``t`` rows taken (the χ² gate's statistic).

    ``P`` in state coordinates, ``H`` the rows' gradients at the prediction: the
    linearised innovation covariance, whatever the filter.
    """
    for u in range(t):
        j = sel[u]
        for w in range(t):
            acc = R[j, sel[w]]
            for a in range(ncols[j]):
                for b in range(ncols[sel[w]]):
                    acc += hval[u, a] * P[cols[j, a], cols[sel[w], b]] * hval[w, b]
            S[u, w] = acc
        v[u] = y[j]
    sol = np.linalg.solve(S[:t, :t], v[:t])
    d2 = 0.0
    for u in range(t):
        d2 += v[u] * sol[u]
    return d2


@numba.njit(cache=True, pipeline_class=Compiler)
def replay_run(T, U, moving, obs_ptr, obs_rows, obs_z, rec, qc, x0, P0, chi2, rows, team, out):
    """One recorded log through the filter: predict to every time ``T``, update with its rows.

    ``T`` (S+1,) increasing times [s]; ``U`` (S, 2N) the controls held over
    ``[T[k], T[k+1]]``, ``moving`` (S, N) 0/1 (no odometry noise on a robot commanded
    to stand still); the observations ``obs_ptr[k]:obs_ptr[k+1]`` are measured at
    ``T[k+1]``, each a group of ``obs_rows.shape[1]`` rows (suite row indices) with
    values ``obs_z``.  The odometry noise is white with spectral density ``qc``
    (2N,) [(m/s)² s, (rad/s)² s]: over a step Δt the control increment's variance
    is ``q = qc Δt`` (``(σ Δt)²`` with ``σ² = qc/Δt``), so the predicted
    covariance does not depend on how the time is cut.  An observation whose
    ``yᵀ (H P Hᵀ + R)⁻¹ y`` (state coordinates, at the prediction) exceeds ``chi2``
    is gated (status 1), one whose line of sight at the prediction is below
    ``min_range`` too (status 2); the others are used (status 0), each in its own
    update.  Records ``x``, the covariance in state coordinates and the dead
    reckoning at the times flagged by ``rec``.  The filter's entries exactly as
    :func:`mc_run` calls them.
    """  # pragma: no cover - numba
    kinds, idx, par, cols, ncols, gate, wrap, R, dt_, min_range, psd_rtol, fpar = rows
    vmod, soff, coff, fe, nfe, gp, ngp, cveh, ppos, npos, hidx, amask = team
    hx, hP, hdr, status = out
    n, m = x0.shape[0], kinds.shape[0]
    C = cols.shape[1]
    W = obs_rows.shape[1]
    x = x0.copy()
    dr = x0.copy()
    P = P0.copy()
    filter_begin(P, x, ppos, hidx)  # P0 is given in state coordinates
    um, q, fv1, gv1, fv, gv, y, zt, sel, hval, B, Kg, D, S, SR, scale, sig, xv, Pw = _scratch(
        n, m, U.shape[1], C, fe, gp
    )
    G = np.empty((W, W))
    v = np.empty(W)
    r = 0
    for k in range(T.shape[0]):
        if rec[k]:
            _put(hx, r, x)
            _put_matrix(hP, r, filter_export(P, x, Pw, ppos, hidx))
            _put(hdr, r, dr)
            r += 1
        if k == T.shape[0] - 1:
            break
        dt = T[k + 1] - T[k]
        for c in range(um.shape[0]):
            um[c] = U[k, c]
            q[c] = moving[k, cveh[c]] * qc[c] * dt
        filter_predict(model_step, model_jacobian, P, x, True, um, q, dt, vmod, soff, coff,
                       fe, nfe, gp, ngp, ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw,
                       fpar)  # fmt: skip
        _step(dr, um, dt, vmod, soff, coff)
        updated = False
        for o in range(obs_ptr[k], obs_ptr[k + 1]):
            blocked = False
            for u in range(W):
                j = obs_rows[o, u]
                sel[u] = j
                zt[j] = obs_z[o, u]
                if gate[j] and row_sight(kinds[j], x, idx, par, j) < min_range:
                    blocked = True
            if blocked:
                status[o] = 2
                continue
            for u in range(W):
                j = sel[u]
                yj = zt[j] - row_value(kinds[j], x, idx, par, j)
                if wrap[j]:
                    yj = wrap_angle(yj)
                y[j] = yj
                row_gradient(kinds[j], x, idx, par, j, hval, u)
            Pe = filter_export(P, x, Pw, ppos, hidx)
            if _mahalanobis(Pe, W, sel, cols, ncols, hval, R, y, G, v) > chi2:
                status[o] = 1
                continue
            status[o] = 0
            filter_update(row_value, row_gradient, P, x, True, W, sel, zt, kinds, idx, par, cols,
                          ncols, wrap, R, hval, y, B, S, SR, Kg, D, scale, sig, xv, Pw, ppos,
                          hidx, psd_rtol, fpar)  # fmt: skip
            updated = True
        if not updated:
            filter_symmetrize(P)


@numba.njit(cache=True, nogil=True, pipeline_class=Compiler)
def fly_run(X, U, dt, team, lo, hi):  # pragma: no cover - numba
    """Nominal flight of the plans ``lo:hi``: ``X[r, k+1] = f(X[r, k], U[r, k])``.

    ``X`` (b, K+1, n) holds each plan's start in ``X[r, 0]`` and receives its
    states; ``U`` (b, K, q) the commanded controls; every vehicle steps by its
    model's own ``step`` (the Euler step, e.g. thesis eq. 3.11), no noise.
    """
    vmod, soff, coff = team[0], team[1], team[2]
    K = U.shape[1]
    for r in range(lo, hi):
        x = X[r, 0].copy()
        for k in range(K):
            _step(x, U[r, k], dt, vmod, soff, coff)
            _put2(X, r, k + 1, x)
