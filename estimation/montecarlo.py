"""Monte Carlo engine: truth, odometry, measurements and the EKF for N runs at once.

The simulation model is DESIGN.md's, exactly:

* truth — Euler steps of eq. 3.11 with the commanded controls, so every run's
  truth is the nominal trajectory ``X``;
* odometry — ``ũ = u + w``, ``w ~ N(0, Σu)`` drawn fresh every step and run, and
  zero for a vehicle that has arrived (it holds still);
* filter — predict with ``ũ`` (eq. 3.11, 3.16–3.19, Jacobians at the prior
  estimate), then one range (and optionally bearing) update per step while the
  true distance is ≤ ``max_range``; updates whose predicted range is below
  1e-6 m are skipped and counted; Joseph form; float64;
* dead reckoning — the same odometry integrated without any update.

The per-step work is a numba kernel, parallel over runs, that exploits the
structure of the pair model: ``F = I + E`` with only four off-diagonal entries,
so ``F P Fᵀ`` is four row and four column axpys, and the measurement has at most
three rows, so the Joseph form ``(I − K H) P (I − K H)ᵀ + K R Kᵀ`` is evaluated
as two rank-m corrections.  It computes the same quantities as
:func:`estimation.ekf.predict` / :func:`estimation.ekf.update`, and the tests hold
it to those and to a filterpy loop at 1e-9.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from scipy import stats

from estimation import ekf, models
from estimation.rollout import FilterConfig


@dataclass(frozen=True)
class NoiseDraws:
    """Standard-normal draws shared by the EKF and the dead-reckoning baseline.

    Attributes
    ----------
    odometry : ndarray, shape (N, K, 4)
        Scaled by ``sqrt(diag(Σu))`` (and zeroed while a vehicle holds) in use.
    measurement : ndarray, shape (N, K, m)
        Scaled by ``sqrt(diag(R))`` in use.
    initial : ndarray, shape (N, 6)
        Initial estimate error, scaled by the square root of P0.
    """

    odometry: np.ndarray
    measurement: np.ndarray
    initial: np.ndarray

    @property
    def runs(self) -> int:
        """Number of runs N."""
        return self.odometry.shape[0]


def draw_noise(rng: np.random.Generator, runs: int, steps: int, m: int) -> NoiseDraws:
    """Draw all the noise of ``runs`` runs of ``steps`` steps with ``m`` measurements per step."""
    if runs < 1 or steps < 1 or m not in (1, 3):
        raise ValueError(f"expected runs ≥ 1, steps ≥ 1, m in (1, 3); got {runs}, {steps}, {m}")
    return NoiseDraws(
        odometry=rng.standard_normal((runs, steps, 4)),
        measurement=rng.standard_normal((runs, steps, m)),
        initial=rng.standard_normal((runs, 6)),
    )


@dataclass(frozen=True)
class MonteCarloResult:
    """Everything the statistics need, per run.

    Attributes
    ----------
    truth : ndarray, shape (K+1, 6)
        True states (the nominal trajectory).
    arrival_step : tuple of int
        Each vehicle's arrival step.
    est_arrival : ndarray, shape (N, 2, 6)
        EKF estimate at vehicle i's arrival (row i).
    cov_arrival : ndarray, shape (N, 2, 6, 6)
        EKF covariance at vehicle i's arrival.
    dr_arrival : ndarray, shape (N, 2, 6)
        Dead-reckoning estimate at vehicle i's arrival.
    est_final, cov_final : ndarray, shapes (N, 6), (N, 6, 6)
        EKF estimate and covariance at the last step K.
    sq_error : ndarray, shape (N, K+1, 2)
        Squared position error of each vehicle at every step [m²].
    dr_sq_error : ndarray, shape (N, K+1, 2)
        The same for dead reckoning [m²].
    gated : ndarray of int, shape (N,)
        Updates skipped per run because the predicted range was < 1e-6 m.
    est_history, cov_history : ndarray, shapes (keep, K+1, 6), (keep, K+1, 6, 6)
        Full estimate and covariance history of the first ``keep`` runs.
    """

    truth: np.ndarray
    arrival_step: tuple[int, int]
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

    @property
    def runs(self) -> int:
        """Number of runs N."""
        return self.est_arrival.shape[0]

    def final_error(self) -> np.ndarray:
        """‖p̂i − pi‖ at each vehicle's arrival, shape (N, 2) [m]."""
        return _position_error(self.est_arrival, self.truth, self.arrival_step)

    def dead_reckoning_error(self) -> np.ndarray:
        """Dead-reckoning final position error, shape (N, 2) [m]."""
        return _position_error(self.dr_arrival, self.truth, self.arrival_step)

    def formation_errors(self, dead_reckoning: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Common-mode and relative position errors at arrival [m], each shape (N,).

        With ``e_i`` vehicle i's position error at its arrival, the common mode is
        ``‖(e1 + e2) / 2‖`` (a translation of the pair, which no inter-vehicle
        measurement can see) and the relative error ``‖e2 − e1‖``.
        """
        est = self.dr_arrival if dead_reckoning else self.est_arrival
        e = [est[:, i, models.POS_IDX[i]] - self.truth[self.arrival_step[i], models.POS_IDX[i]]
             for i in range(2)]  # fmt: skip
        return np.linalg.norm((e[0] + e[1]) / 2, axis=-1), np.linalg.norm(e[1] - e[0], axis=-1)

    def nees(self) -> tuple[np.ndarray, np.ndarray]:
        """NEES of the full state at step K (N,) and of each vehicle's pose at arrival (N, 2).

        ``ε = eᵀ P⁻¹ e`` with ``e = x̂ − x`` (headings wrapped), solved not inverted.
        """
        e = self.est_final - self.truth[-1]
        e[:, models.HEADING_IDX] = models.wrap_angle(e[:, models.HEADING_IDX])
        full = np.einsum("ni,ni->n", e, np.linalg.solve(self.cov_final, e[..., None])[..., 0])
        per = np.empty((self.runs, 2))
        for i in range(2):
            sl = slice(3 * i, 3 * i + 3)
            ei = self.est_arrival[:, i, sl] - self.truth[self.arrival_step[i], sl]
            ei[:, 2] = models.wrap_angle(ei[:, 2])
            Pi = self.cov_arrival[:, i, sl, sl]
            per[:, i] = np.einsum("ni,ni->n", ei, np.linalg.solve(Pi, ei[..., None])[..., 0])
        return full, per


def _position_error(est: np.ndarray, truth: np.ndarray, arrival: tuple[int, int]) -> np.ndarray:
    out = np.empty(est.shape[:1] + (2,))
    for i in range(2):
        p = models.POS_IDX[i]
        out[:, i] = np.linalg.norm(est[:, i, p] - truth[arrival[i], p], axis=-1)
    return out


def anees_bounds(runs: int, dof: int, level: float = 0.95) -> tuple[float, float]:
    """Two-sided chi-square bounds on the ANEES of ``runs`` runs of a ``dof``-state filter.

    ``N · ANEES ~ χ²(N · dof)`` for a consistent filter, so the bounds are
    ``χ²⁻¹((1 ∓ level)/2, N dof) / N``.
    """
    a = (1.0 - level) / 2.0
    return (
        float(stats.chi2.ppf(a, runs * dof) / runs),
        float(stats.chi2.ppf(1.0 - a, runs * dof) / runs),
    )


def simulate(
    states: np.ndarray,
    controls: np.ndarray,
    moving: np.ndarray,
    arrival_step: tuple[int, int],
    config: FilterConfig,
    draws: NoiseDraws,
    P0: np.ndarray | None = None,
    keep: int = 1,
) -> MonteCarloResult:
    """Run the EKF and dead reckoning for every run in ``draws`` along one trajectory.

    Parameters
    ----------
    states : ndarray, shape (K+1, 6)
        Nominal = true joint states.
    controls : ndarray, shape (K, 4)
        Commanded controls.
    moving : ndarray of bool, shape (K, 2)
        Vehicle under way at each step (odometry noise only then).
    arrival_step : pair of int
        Where each vehicle's final error is taken.
    config : FilterConfig
        Noise and sensors (used both to simulate and in the filter).
    draws : NoiseDraws
        Standard-normal draws; ``draws.measurement`` must have m = 1 (range) or
        m = 3 (range and bearings) columns to match ``config.use_bearing``.
    P0 : ndarray, shape (6, 6), optional
        Initial covariance (zeros: the start is known exactly).  The initial
        estimate is ``X[0] + P0^½ n`` with ``n = draws.initial``.
    keep : int
        Number of runs whose full history is returned (for figures and tests).
    """
    X = np.ascontiguousarray(states, dtype=float)
    U = np.ascontiguousarray(controls, dtype=float)
    K = U.shape[0]
    m = 3 if config.use_bearing else 1
    N = draws.runs
    if X.shape != (K + 1, 6) or np.shape(moving) != (K, 2):
        raise ValueError(
            f"expected states (K+1, 6) and moving (K, 2) for K = {K}; "
            f"got {X.shape} and {np.shape(moving)}"
        )
    if draws.odometry.shape[1:] != (K, 4) or draws.measurement.shape[1:] != (K, m):
        raise ValueError(
            f"noise draws have shapes {draws.odometry.shape}, {draws.measurement.shape}; "
            f"expected (N, {K}, 4) and (N, {K}, {m})"
        )
    P0 = np.zeros((6, 6)) if P0 is None else np.asarray(P0, dtype=float)
    # Symmetric square root S S = P0: unlike a Cholesky factor it exists for any
    # positive semi-definite P0 (e.g. some states known exactly, variance 0).
    w, V = np.linalg.eigh(P0)
    S = (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T
    x0 = X[0] + draws.initial @ S.T
    rho = models.range_model(X[1:])
    active = rho <= config.max_range
    sig_u = np.sqrt(np.diag(config.control_cov))
    R = np.ascontiguousarray(config.meas_cov, dtype=float)
    sig_z = np.sqrt(np.diag(R))
    keep = int(min(max(keep, 0), N))
    arrival = np.asarray(arrival_step, dtype=np.int64)
    out = _allocate(N, K, keep)
    _kernel(
        X,
        U,
        np.ascontiguousarray(moving, dtype=float),
        sig_u,
        sig_z,
        R,
        active,
        config.dt,
        P0,
        x0,
        np.ascontiguousarray(draws.odometry),
        np.ascontiguousarray(draws.measurement),
        arrival,
        ekf.MIN_PREDICTED_RANGE,
        *out,
    )
    (est_arr, cov_arr, dr_arr, est_fin, cov_fin, sq, dr_sq, gated, hx, hP) = out
    return MonteCarloResult(
        truth=X,
        arrival_step=tuple(int(a) for a in arrival),
        est_arrival=est_arr,
        cov_arrival=cov_arr,
        dr_arrival=dr_arr,
        est_final=est_fin,
        cov_final=cov_fin,
        sq_error=sq,
        dr_sq_error=dr_sq,
        gated=gated,
        est_history=hx,
        cov_history=hP,
    )


def _allocate(N: int, K: int, keep: int) -> tuple[np.ndarray, ...]:
    return (
        np.empty((N, 2, 6)),
        np.empty((N, 2, 6, 6)),
        np.empty((N, 2, 6)),
        np.empty((N, 6)),
        np.empty((N, 6, 6)),
        np.empty((N, K + 1, 2)),
        np.empty((N, K + 1, 2)),
        np.zeros(N, dtype=np.int64),
        np.empty((keep, K + 1, 6)),
        np.empty((keep, K + 1, 6, 6)),
    )


@numba.njit(cache=True, inline="always")
def _wrap(a: float) -> float:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@numba.njit(cache=True, inline="always")
def _euler(x: np.ndarray, u: np.ndarray, dt: float) -> None:
    """In place: eq. 3.11 for both vehicles (positions use the prior heading)."""
    for i in range(2):
        r = 3 * i
        th = x[r + 2]
        x[r] += u[2 * i] * np.cos(th) * dt
        x[r + 1] += u[2 * i] * np.sin(th) * dt
        x[r + 2] += u[2 * i + 1] * dt


@numba.njit(cache=True, inline="always")
def _symmetrize(P: np.ndarray) -> None:
    """In place: ``P ← (P + Pᵀ) / 2`` against round-off asymmetry."""
    for a in range(6):
        for b in range(a + 1, 6):
            v = 0.5 * (P[a, b] + P[b, a])
            P[a, b] = v
            P[b, a] = v


@numba.njit(cache=True, inline="always")
def _measure(x: np.ndarray, z: np.ndarray, m: int) -> float:
    """``z = h(x)`` (eq. 3.12) in place; returns ρ."""
    dx = x[3] - x[0]
    dy = x[4] - x[1]
    rho = np.sqrt(dx * dx + dy * dy)
    z[0] = rho
    if m == 3:
        z[1] = _wrap(np.arctan2(dy, dx) - x[2])
        z[2] = _wrap(np.arctan2(-dy, -dx) - x[5])
    return rho


@numba.njit(cache=True, parallel=True)
def _kernel(
    X, U, mov, sig_u, sig_z, R, active, dt, P0, x0, odo, meas, arrival, min_range,
    est_arr, cov_arr, dr_arr, est_fin, cov_fin, sq, dr_sq, gated, hx, hP,
):  # fmt: skip
    N = x0.shape[0]
    K = U.shape[0]
    m = R.shape[0]
    keep = hx.shape[0]
    for r in numba.prange(N):
        x = x0[r].copy()
        dr = x0[r].copy()
        P = P0.copy()
        A = np.empty((6, 6))
        um = np.empty(4)
        z = np.empty(m)
        h = np.empty(m)
        H = np.zeros((m, 6))
        B = np.empty((6, m))  # P Hᵀ
        Kg = np.empty((6, m))
        C = np.empty((6, m))
        S = np.empty((m, m))
        for k in range(K + 1):
            # ---- record step k
            for i in range(2):
                ex = x[3 * i] - X[k, 3 * i]
                ey = x[3 * i + 1] - X[k, 3 * i + 1]
                sq[r, k, i] = ex * ex + ey * ey
                ex = dr[3 * i] - X[k, 3 * i]
                ey = dr[3 * i + 1] - X[k, 3 * i + 1]
                dr_sq[r, k, i] = ex * ex + ey * ey
                if k == arrival[i]:
                    est_arr[r, i, :] = x
                    cov_arr[r, i, :, :] = P
                    dr_arr[r, i, :] = dr
            if r < keep:
                hx[r, k, :] = x
                hP[r, k, :, :] = P
            if k == K:
                break
            # ---- odometry: ũ = u + σ n, only while moving
            for j in range(4):
                um[j] = U[k, j] + sig_u[j] * mov[k, j // 2] * odo[r, k, j]
            # ---- predict covariance: P = F P Fᵀ + G Σu Gᵀ, F = I + E at the prior
            A[:, :] = P
            for i in range(2):
                b = 3 * i
                th = x[b + 2]
                c = np.cos(th)
                s = np.sin(th)
                fx = -um[2 * i] * s * dt  # F[b, b+2]
                fy = um[2 * i] * c * dt  # F[b+1, b+2]
                for j in range(6):  # rows: A = F P
                    A[b, j] += fx * P[b + 2, j]
                    A[b + 1, j] += fy * P[b + 2, j]
            P[:, :] = A
            for i in range(2):
                b = 3 * i
                th = x[b + 2]
                c = np.cos(th)
                s = np.sin(th)
                fx = -um[2 * i] * s * dt
                fy = um[2 * i] * c * dt
                for j in range(6):  # columns: P = A Fᵀ
                    P[j, b] += fx * A[j, b + 2]
                    P[j, b + 1] += fy * A[j, b + 2]
                qv = mov[k, i] * (sig_u[2 * i] * dt) ** 2
                qw = mov[k, i] * (sig_u[2 * i + 1] * dt) ** 2
                P[b, b] += c * c * qv
                P[b, b + 1] += c * s * qv
                P[b + 1, b] += c * s * qv
                P[b + 1, b + 1] += s * s * qv
                P[b + 2, b + 2] += qw
            # ---- predict state (and dead reckoning) with the measured controls
            _euler(x, um, dt)
            _euler(dr, um, dt)
            if not active[k]:
                _symmetrize(P)
                continue
            # ---- update: measurement at the true state k+1
            _measure(X[k + 1], z, m)
            for j in range(m):
                z[j] += sig_z[j] * meas[r, k, j]
            rho = _measure(x, h, m)
            if rho < min_range:
                gated[r] += 1
                _symmetrize(P)
                continue
            dx = x[3] - x[0]
            dy = x[4] - x[1]
            H[0, 0] = -dx / rho
            H[0, 1] = -dy / rho
            H[0, 3] = dx / rho
            H[0, 4] = dy / rho
            if m == 3:
                r2 = rho * rho
                for row in range(1, 3):
                    H[row, 0] = dy / r2
                    H[row, 1] = -dx / r2
                    H[row, 3] = -dy / r2
                    H[row, 4] = dx / r2
                H[1, 2] = -1.0
                H[2, 5] = -1.0
            # B = P Hᵀ, S = H P Hᵀ + R
            for a in range(6):
                for j in range(m):
                    acc = 0.0
                    for q in range(6):
                        acc += P[a, q] * H[j, q]
                    B[a, j] = acc
            for a in range(m):
                for j in range(m):
                    acc = R[a, j]
                    for q in range(6):
                        acc += H[a, q] * B[q, j]
                    S[a, j] = acc
            # K = B S⁻¹ (solved: Kᵀ = S⁻¹ Bᵀ)
            if m == 1:
                for a in range(6):
                    Kg[a, 0] = B[a, 0] / S[0, 0]
            else:
                Kg[:, :] = np.linalg.solve(S, np.ascontiguousarray(B.T)).T
            # residual y = z − h(x⁻), bearings wrapped; x⁺ = x⁻ + K y
            for j in range(m):
                yj = z[j] - h[j]
                if j > 0:
                    yj = _wrap(yj)
                for a in range(6):
                    x[a] += Kg[a, j] * yj
            # Joseph: M = (I − K H) P = P − K Bᵀ ;
            #         P⁺ = M (I − K H)ᵀ + K R Kᵀ = M − (M Hᵀ) Kᵀ + K R Kᵀ
            for a in range(6):
                for b2 in range(6):
                    acc = 0.0
                    for j in range(m):
                        acc += Kg[a, j] * B[b2, j]
                    A[a, b2] = P[a, b2] - acc
            for a in range(6):
                for j in range(m):
                    acc = 0.0
                    for q in range(6):
                        acc += A[a, q] * H[j, q]
                    C[a, j] = acc
            for a in range(6):
                for b2 in range(6):
                    acc = A[a, b2]
                    for j in range(m):
                        acc -= C[a, j] * Kg[b2, j]
                        kr = 0.0
                        for q in range(m):
                            kr += Kg[a, q] * R[q, j]
                        acc += kr * Kg[b2, j]
                    P[a, b2] = acc
            _symmetrize(P)
        est_fin[r, :] = x
        cov_fin[r, :, :] = P
