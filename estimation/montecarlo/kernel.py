"""The numba kernel: truth, odometry, measurements, EKF and dead reckoning for R runs at once.

One call runs every run in parallel (``prange``); each run is the textbook loop
of small inline helpers — record, odometry, predict the covariance, predict the
state, measure, select the rows, gain, correct, Joseph update.  The helpers
loop over the N vehicles (from the array shapes) and over the m rows of the
sensor suite's row table ``(kind, observer, target)``; the row formulas are the
functions of :mod:`estimation.sensors`, compiled as they stand.

Structure exploited: per vehicle ``F = I + E`` has two off-diagonal entries,
so ``F P Fᵀ`` is two row and two column axpys per vehicle; each row of ``H`` has
five nonzero entries; and ``m`` is small, so the Joseph form
``(I − K H) P (I − K H)ᵀ + K R Kᵀ`` is evaluated as rank-m corrections.  The
update uses only the rows taken at that step.  It computes the same quantities
as :func:`estimation.ekf.predict` / :func:`estimation.ekf.update`; the tests hold
it to those and to a filterpy loop at 1e-9.

The kernel is compiled for exactly one array specialisation: every argument is
grouped in a named tuple of C-contiguous, writable float64 / int64 / bool
arrays (:func:`estimation.montecarlo.engine.simulate` makes them so).  numba's
on-disk cache sees changes to this file only; after editing a row formula in
:mod:`estimation.sensors`, delete ``estimation/montecarlo/__pycache__/*.nb*``
(the kernel-equals-numpy tests catch a stale cache).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from estimation import layout, models, psd, sensors

_wrap = numba.njit(cache=True, inline="always")(models.wrap_angle)
_range_value = numba.njit(cache=True, inline="always")(sensors.range_value)
_range_gradient = numba.njit(cache=True, inline="always")(sensors.range_gradient)
_bearing_value = numba.njit(cache=True, inline="always")(sensors.bearing_value)
_bearing_gradient = numba.njit(cache=True, inline="always")(sensors.bearing_gradient)
#: Row kinds the kernel can evaluate (a new sensor kind adds a branch below).
KINDS = (sensors.RANGE, sensors.BEARING, sensors.BEACON_RANGE)


class Truth(NamedTuple):
    """The trajectory every run flies.

    ``X`` (K+1, 3N), ``U`` (K, 2N), ``moving`` (K, N) as 0/1, the noise-free
    measurements ``z`` (K, m) at steps 1..K, ``measured`` (K, m) rows in range at
    the truth, ``arrival`` (N,) int64.
    """

    X: np.ndarray
    U: np.ndarray
    moving: np.ndarray
    z: np.ndarray
    measured: np.ndarray
    arrival: np.ndarray


class Noise(NamedTuple):
    """Noise scales, standard-normal draws and the initial estimates.

    ``sig_u`` (2N,), ``sig_z`` (m,), ``odometry`` (R, K, 2N), ``measurement``
    (R, K, m), initial estimates ``x0`` (R, 3N) and covariance ``P0`` (3N, 3N).
    """

    sig_u: np.ndarray
    sig_z: np.ndarray
    odometry: np.ndarray
    measurement: np.ndarray
    x0: np.ndarray
    P0: np.ndarray


class Rows(NamedTuple):
    """The sensor suite as numbers, and the clock.

    ``table`` (m, 3) int64 ``(kind, observer, target)``, ``cols`` (m, 5) int64 the
    state indices ``(x_i, y_i, θ_i, x_j, y_j)`` of each row's nonzero ``H`` entries
    (a beacon row has only ``x_i, y_i``: its last two entries are zero), ``anchor``
    (m, 2) float64 the beacon position of each beacon row (zeros elsewhere),
    ``wrap`` (m,) bool, ``R`` (m, m); the step ``dt`` [s], the gating distance
    ``min_range`` [m] and the covariance floor's ``psd_rtol`` (:mod:`estimation.psd`).
    Built by :func:`pack_rows`.
    """

    table: np.ndarray
    cols: np.ndarray
    anchor: np.ndarray
    wrap: np.ndarray
    R: np.ndarray
    dt: float
    min_range: float
    psd_rtol: float


def contiguous(a: object, dtype: type) -> np.ndarray:
    """``a`` as a C-contiguous, aligned, writable array of ``dtype`` (copied only if needed).

    The kernel is compiled for exactly this specialisation; a read-only input
    (e.g. a frozen array of the suite) would otherwise make numba compile a second one.
    """
    return np.require(a, dtype=dtype, requirements=("C", "A", "W"))


def pack_rows(suite: sensors.SensorSuite, dt: float) -> Rows:
    """The sensor suite's rows as the kernel's arrays, and the clock ``dt`` [s].

    Every row kind of the suite must be one of :data:`KINDS`.
    """
    table = contiguous(suite.row_table(), np.int64)
    if not set(table[:, 0].tolist()) <= set(KINDS):
        raise ValueError(f"the kernel evaluates row kinds {KINDS}, the suite has others")
    per = layout.STATE_PER_VEHICLE
    obs, tgt = per * table[:, 1:2], per * table[:, 2:3]
    return Rows(
        table=table,
        cols=contiguous(np.hstack([obs, obs + 1, obs + 2, tgt, tgt + 1]), np.int64),
        anchor=contiguous(suite.anchors(), np.float64),
        wrap=contiguous(suite.wrapped(), np.bool_),
        R=contiguous(suite.covariance(), np.float64),
        dt=float(dt),
        min_range=float(sensors.MIN_PREDICTED_RANGE),
        psd_rtol=float(psd.PSD_RTOL),
    )


class Out(NamedTuple):
    """Output arrays, filled in place; shapes as in :class:`MonteCarloResult`."""

    est_arrival: np.ndarray
    cov_arrival: np.ndarray
    dr_arrival: np.ndarray
    est_final: np.ndarray
    cov_final: np.ndarray
    sq_error: np.ndarray
    dr_sq_error: np.ndarray
    gated: np.ndarray
    est_history: np.ndarray
    cov_history: np.ndarray


def allocate(runs: int, steps: int, keep: int, vehicles: int) -> Out:
    """Output arrays for ``runs`` runs of ``steps`` steps, ``keep`` full histories."""
    n = layout.state_dim(vehicles)
    return Out(
        np.empty((runs, vehicles, n)),
        np.empty((runs, vehicles, n, n)),
        np.empty((runs, vehicles, n)),
        np.empty((runs, n)),
        np.empty((runs, n, n)),
        np.empty((runs, steps + 1, vehicles)),
        np.empty((runs, steps + 1, vehicles)),
        np.zeros(runs, dtype=np.int64),
        np.empty((keep, steps + 1, n)),
        np.empty((keep, steps + 1, n, n)),
    )


# --------------------------------------------------------------------------- helpers
# The helpers take plain arrays and indices, never the named tuples or slices: numba
# reference-counts every array it takes out of a tuple or slices, and doing that in
# the inner loops made the kernel two to three times slower.
@numba.njit(cache=True, inline="always")
def _squared_errors(sq, r: int, k: int, x, X) -> None:
    """``sq[r, k, i] = ‖p̂i − pi‖²`` for every vehicle at step k [m²]."""
    for i in range(sq.shape[2]):
        ex = x[3 * i] - X[k, 3 * i]
        ey = x[3 * i + 1] - X[k, 3 * i + 1]
        sq[r, k, i] = ex * ex + ey * ey


@numba.njit(cache=True, inline="always")
def _odometry(um, U, moving, sig_u, odometry, r: int, k: int) -> None:
    """``ũ = u + σ n`` per control at step k of run r, zero noise for a vehicle that holds."""
    for j in range(um.shape[0]):
        um[j] = U[k, j] + sig_u[j] * moving[k, j // 2] * odometry[r, k, j]


@numba.njit(cache=True, inline="always")
def _predict_cov(P, x, um, moving, k: int, sig_u, dt: float) -> None:
    """In place: ``P ← F P Fᵀ + G Σu Gᵀ`` with ``F = I + E`` at the prior (eq. 3.16–3.18).

    Per vehicle ``F`` adds ``fx = −v sinθ Δt`` and ``fy = v cosθ Δt`` times row (then
    column) ``θ`` to rows (columns) ``x`` and ``y``; the ``θ`` rows and columns are
    never changed by that, so both passes can work in place.
    """
    n = P.shape[0]
    for i in range(n // 3):  # rows: P ← F P
        b = 3 * i
        th = x[b + 2]
        fx = -um[2 * i] * np.sin(th) * dt  # F[b, b+2]
        fy = um[2 * i] * np.cos(th) * dt  # F[b+1, b+2]
        for j in range(n):
            P[b, j] += fx * P[b + 2, j]
            P[b + 1, j] += fy * P[b + 2, j]
    for i in range(n // 3):  # columns: P ← P Fᵀ, then + G Σu Gᵀ
        b = 3 * i
        th = x[b + 2]
        c = np.cos(th)
        s = np.sin(th)
        fx = -um[2 * i] * s * dt
        fy = um[2 * i] * c * dt
        for j in range(n):
            P[j, b] += fx * P[j, b + 2]
            P[j, b + 1] += fy * P[j, b + 2]
        qv = moving[k, i] * (sig_u[2 * i] * dt) ** 2
        qw = moving[k, i] * (sig_u[2 * i + 1] * dt) ** 2
        P[b, b] += c * c * qv
        P[b, b + 1] += c * s * qv
        P[b + 1, b] += c * s * qv
        P[b + 1, b + 1] += s * s * qv
        P[b + 2, b + 2] += qw


@numba.njit(cache=True, inline="always")
def _euler(x, um, dt: float) -> None:
    """In place: eq. 3.11 for every vehicle (positions use the prior heading)."""
    for i in range(x.shape[0] // 3):
        b = 3 * i
        th = x[b + 2]
        x[b] += um[2 * i] * np.cos(th) * dt
        x[b + 1] += um[2 * i] * np.sin(th) * dt
        x[b + 2] += um[2 * i + 1] * dt


@numba.njit(cache=True, inline="always")
def _row(x, table, anchor, j: int) -> tuple[float, float, float]:
    """Line of sight ``(Δx, Δy)`` of row j and the observer's heading.

    ``Δ = p_j − p_i`` for a pair row, ``Δ = b − p_i`` for a beacon row.
    """
    a = 3 * table[j, 1]
    if table[j, 0] == sensors.BEACON_RANGE:
        return anchor[j, 0] - x[a], anchor[j, 1] - x[a + 1], x[a + 2]
    b = 3 * table[j, 2]
    return x[b] - x[a], x[b + 1] - x[a + 1], x[a + 2]


@numba.njit(cache=True, inline="always")
def _value(x, table, anchor, j: int, wrap: bool) -> float:
    """Row j of ``h(x)`` (eq. 3.12; a beacon row is the range to a fixed point), wrapped."""
    dx, dy, th = _row(x, table, anchor, j)
    if table[j, 0] != sensors.BEARING:
        v = _range_value(dx, dy, th)
    else:
        v = _bearing_value(dx, dy, th)
    return _wrap(v) if wrap else v


@numba.njit(cache=True, inline="always")
def _jacobian_row(hval, t: int, x, table, anchor, j: int) -> None:
    """Row ``t`` of ``H`` (eq. 3.20) at its five columns ``(x_i, y_i, θ_i, x_j, y_j)``.

    The line of sight is ``target − p_i``, so the observer's position enters with a
    minus sign; a beacon is no state, so a beacon row's last two entries are zero.
    """
    dx, dy, _ = _row(x, table, anchor, j)
    if table[j, 0] == sensors.BEARING:
        gx, gy, gt = _bearing_gradient(dx, dy)
    else:
        gx, gy, gt = _range_gradient(dx, dy)
    hval[t, 0] = -gx
    hval[t, 1] = -gy
    hval[t, 2] = gt
    if table[j, 0] == sensors.BEACON_RANGE:
        hval[t, 3] = 0.0
        hval[t, 4] = 0.0
    else:
        hval[t, 3] = gx
        hval[t, 4] = gy


@numba.njit(cache=True, inline="always")
def _select(sel, x, measured, k: int, table, anchor, min_range: float) -> tuple[int, bool]:
    """Rows taken at the estimate ``x``: measured and not gated, their indices into ``sel``.

    Returns the number of rows taken and whether a measured row was gated (its
    line of sight at the prediction shorter than ``min_range``, where ``H`` is undefined).
    """
    taken = 0
    gated = False
    for j in range(measured.shape[1]):
        if measured[k, j]:
            dx, dy, th = _row(x, table, anchor, j)
            if _range_value(dx, dy, th) < min_range:
                gated = True
            else:
                sel[taken] = j
                taken += 1
    return taken, gated


@numba.njit(cache=True, inline="always")
def _gain(P, t: int, sel, cols, hval, R, B, S, SR, K) -> None:
    """``B = P Hᵀ``, ``S = H P Hᵀ + R`` and ``K = B S⁻¹`` on the ``t`` rows taken.

    ``B`` and ``K`` are stored transposed, one row per measurement row (``B[u]``
    is column u of ``P Hᵀ``), so the loops over the state run along contiguous
    memory.  ``H`` is sparse (five columns ``cols`` per row); ``S`` is solved by
    its Cholesky factor (it is symmetric positive definite), never inverted; a
    copy ``SR = S`` is kept for the Joseph form.
    """
    n = P.shape[0]
    for u in range(t):  # B[u] = (P Hᵀ)[:, u]
        j = sel[u]
        for a in range(n):
            acc = 0.0
            for q in range(5):
                acc += P[a, cols[j, q]] * hval[u, q]
            B[u, a] = acc
    for u in range(t):  # S = H B + R
        j = sel[u]
        for v in range(t):
            acc = R[j, sel[v]]
            for q in range(5):
                acc += hval[u, q] * B[v, cols[j, q]]
            S[u, v] = acc
            SR[u, v] = acc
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


@numba.njit(cache=True, inline="always")
def _correct(x, t: int, sel, K, z, h, wrap) -> None:
    """``x⁺ = x⁻ + K y`` with ``y = z − h(x⁻)`` on the rows taken (angle rows wrapped)."""
    for u in range(t):
        j = sel[u]
        y = z[j] - h[j]
        if wrap[j]:
            y = _wrap(y)
        for a in range(x.shape[0]):
            x[a] += K[u, a] * y


@numba.njit(cache=True, inline="always")
def _joseph(P, t: int, K, B, D, SR) -> None:
    """In place: ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ`` on the ``t`` rows taken.

    Expanded, with ``B = P Hᵀ`` and ``S = H P Hᵀ + R`` (``SR``), the Joseph form is
    ``P⁺ = P − K Bᵀ − B Kᵀ + K S Kᵀ = P − K Bᵀ + D Kᵀ`` with ``D = K S − B``: an
    identity for *any* gain (no ``K = B S⁻¹`` used), so it keeps the Joseph
    form's first-order insensitivity to gain errors.  ``P⁺`` is symmetric, so
    only the upper triangle is computed, then mirrored.  ``K``, ``B`` and ``D``
    are stored transposed (one row per measurement row), as in :func:`_gain`.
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


@numba.njit(cache=True, inline="always")
def _row_variance(P, u: int, j: int, cols, hval, absolute: bool) -> float:
    """``h_u P h_uᵀ`` on the row's five columns, or ``|h_u| |P| |h_u|ᵀ`` when ``absolute``."""
    acc = 0.0
    for q in range(5):
        for p in range(5):
            w = hval[u, q] * hval[u, p] * P[cols[j, q], cols[j, p]]
            acc += abs(w) if absolute else w
    return acc


@numba.njit(cache=True, inline="always")
def _eigen_floor(P, rtol: float) -> None:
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


@numba.njit(cache=True, inline="always")
def _symmetrize(P) -> None:
    """In place: ``P ← (P + Pᵀ) / 2`` against round-off asymmetry."""
    n = P.shape[0]
    for a in range(n):
        for b in range(a + 1, n):
            v = 0.5 * (P[a, b] + P[b, a])
            P[a, b] = v
            P[b, a] = v


# --------------------------------------------------------------------------- kernel
@numba.njit(cache=True, parallel=True)
def run(truth: Truth, noise: Noise, rows: Rows, out: Out) -> None:  # pragma: no cover - numba
    """Fill ``out`` for every run of ``noise`` along ``truth``, runs in parallel.

    Per run: record, odometry, predict, select the rows, measure, gain, correct, Joseph.
    """
    # Unpacked before the parallel loop: numba 0.68 loses writes to arrays reached
    # through a tuple inside a prange body, and re-counts references on each access.
    X, U, moving, z_true, measured, arrival = truth
    sig_u, sig_z, odometry, measurement, x0, P0 = noise
    table, cols, anchor, wrap, R, dt, min_range, psd_rtol = rows
    est_arr, cov_arr, dr_arr, est_fin, cov_fin, sq, dr_sq, gated, hx, hP = out
    K, n, m = U.shape[0], X.shape[1], table.shape[0]
    for r in numba.prange(x0.shape[0]):
        x = x0[r].copy()
        dr = x0[r].copy()
        P = P0.copy()
        um = np.empty(U.shape[1])
        z = np.empty(m)
        h = np.empty(m)
        sel = np.empty(m, dtype=np.int64)  # rows taken this step
        hval = np.empty((m, 5))  # their nonzero H entries
        B = np.empty((m, n))  # (P Hᵀ)ᵀ, one row per row taken
        Kg = np.empty((m, n))  # Kᵀ
        D = np.empty((m, n))  # (K S − B)ᵀ
        S = np.empty((m, m))  # H P Hᵀ + R, then its Cholesky factor
        SR = np.empty((m, m))  # H P Hᵀ + R
        scale = np.empty(m)  # |h| |P⁻| |h|ᵀ of each row taken (round-off scale)
        for k in range(K + 1):
            # ---- record step k
            _squared_errors(sq, r, k, x, X)
            _squared_errors(dr_sq, r, k, dr, X)
            for i in range(arrival.shape[0]):
                if k == arrival[i]:
                    est_arr[r, i, :] = x
                    cov_arr[r, i, :, :] = P
                    dr_arr[r, i, :] = dr
            if r < hx.shape[0]:
                hx[r, k, :] = x
                hP[r, k, :, :] = P
            if k == K:
                break
            # ---- odometry, then predict covariance (at the prior) and state
            _odometry(um, U, moving, sig_u, odometry, r, k)
            _predict_cov(P, x, um, moving, k, sig_u, dt)
            _euler(x, um, dt)
            _euler(dr, um, dt)
            # ---- update with the rows measured at the true state k+1, not gated
            t, skipped = _select(sel, x, measured, k, table, anchor, min_range)
            if skipped:
                gated[r] += 1
            if t == 0:
                _symmetrize(P)
                continue
            for u in range(t):
                j = sel[u]
                z[j] = z_true[k, j] + sig_z[j] * measurement[r, k, j]
                h[j] = _value(x, table, anchor, j, wrap[j])
                _jacobian_row(hval, u, x, table, anchor, j)
            _gain(P, t, sel, cols, hval, R, B, S, SR, Kg)
            _correct(x, t, sel, Kg, z, h, wrap)
            for u in range(t):
                scale[u] = _row_variance(P, u, sel[u], cols, hval, True)
            _joseph(P, t, Kg, B, D, SR)
            # keep P PSD when a row's posterior variance fell below round-off (estimation.psd)
            for u in range(t):
                if _row_variance(P, u, sel[u], cols, hval, False) < psd_rtol * scale[u]:
                    _eigen_floor(P, psd_rtol)
                    break
        est_fin[r, :] = x
        cov_fin[r, :, :] = P
