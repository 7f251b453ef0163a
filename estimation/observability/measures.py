"""What a Gramian says: its spectrum, the indistinguishable starts, and the planning cost.

The measures are taken on the relative Gramian (:func:`relative_gramian`):
relative measurements never see a translation of the whole team, so the full
``W`` always has those two directions in its null space.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from estimation import layout
from estimation.observability.checks import (
    RANK_RTOL,
    Measurement,
    check_controls,
    check_dt,
    check_rtol,
    check_separation,
    check_states,
    finite_array,
    meas_cov_inverse,
    sensor_suite,
)
from estimation.observability.gramian import observability_gramian, relative_basis


def _check_gramian(W: object, batched: bool) -> np.ndarray:
    W = finite_array(W, "W")
    ok = W.ndim >= 2 if batched else W.ndim == 2
    if not ok or W.shape[-1] != W.shape[-2] or W.shape[-1] < 4 or W.shape[-1] % 2:
        want = "(..., 2N, 2N)" if batched else "(2N, 2N)"
        raise ValueError(f"expected {'W' if batched else 'one Gramian'} with shape {want} "
                         f"for N ≥ 2 vehicles, got {W.shape}")  # fmt: skip
    return W


def relative_gramian(W: np.ndarray) -> np.ndarray:
    """Gramian on the relative initial positions, ``Qᵀ W Q`` with Q = :func:`relative_basis`.

    For relative measurements the translations are exact null directions of ``W``,
    so the eigenvalues of ``W`` are ``{0, 0}`` and those of this (..., 2N−2, 2N−2) matrix.
    """
    W = _check_gramian(W, batched=True)
    Q = relative_basis(W.shape[-1] // 2)
    return Q.T @ W @ Q


@dataclass(frozen=True)
class GramianSpectrum:
    """Spectrum of one Gramian of the initial positions.

    Attributes
    ----------
    gramian : ndarray, shape (2N, 2N)
        ``W`` (units of the information, 1/m² when R is given in m²).
    eigenvalues : ndarray, shape (2N,)
        Ascending, clipped at 0 (round-off can make a null eigenvalue slightly negative).
    eigenvectors : ndarray, shape (2N, 2N)
        Columns, matching ``eigenvalues``.
    rank : int
        Eigenvalues above ``rtol · λ_max``.
    null_dim : int
        ``2N − rank``: dimension of the numerical null space.
    relative_eigenvalues : ndarray, shape (2N−2,)
        Ascending eigenvalues of :func:`relative_gramian` (translations projected out).
    rtol : float
        Tolerance used.
    """

    gramian: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    rank: int
    null_dim: int
    relative_eigenvalues: np.ndarray
    rtol: float

    @property
    def null_space(self) -> np.ndarray:
        """Orthonormal basis (2N, null_dim) of the unobservable initial displacements."""
        return self.eigenvectors[:, : self.null_dim]

    @property
    def smallest_nonzero(self) -> float:
        """Smallest eigenvalue above the tolerance (``nan`` when W = 0)."""
        return float(self.eigenvalues[self.null_dim]) if self.rank else float("nan")

    @property
    def min_relative_eigenvalue(self) -> float:
        """Smallest eigenvalue beyond the two always-unobservable translations."""
        lam = self.relative_eigenvalues
        return float(lam[0]) if lam[0] > self.rtol * lam[-1] else 0.0

    @property
    def condition_number(self) -> float:
        """``λ_max / λ_min`` of the relative Gramian; ``inf`` when it is numerically singular.

        The full ``W`` always has condition number ``inf`` (the translations); this
        is the condition number of what relative measurements could determine.
        """
        lam = self.relative_eigenvalues
        return float(lam[-1] / lam[0]) if lam[0] > self.rtol * lam[-1] else float("inf")


def gramian_spectrum(W: np.ndarray, rtol: float = RANK_RTOL) -> GramianSpectrum:
    """Eigen-decomposition, rank and null-space dimension of one Gramian ``W`` (2N, 2N).

    An eigenvalue is numerically zero when it is at most ``rtol`` times the largest
    (:data:`RANK_RTOL`); a zero Gramian (no measurement at all) has rank 0.
    """
    rtol = check_rtol(rtol)
    W = _check_gramian(W, batched=False)
    if not np.allclose(W, W.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(W).max())):
        raise ValueError("W must be symmetric")
    lam, vec = np.linalg.eigh(W)
    lam = np.clip(lam, 0.0, None)
    top = lam[-1]
    rank = int((lam > rtol * top).sum()) if top > 0 else 0
    rel = np.clip(np.linalg.eigvalsh(relative_gramian(W)), 0.0, None)
    return GramianSpectrum(
        gramian=W,
        eigenvalues=lam,
        eigenvectors=vec,
        rank=rank,
        null_dim=W.shape[0] - rank,
        relative_eigenvalues=rel,
        rtol=rtol,
    )


# --------------------------------------------------------------------------- nonlinear check
def indistinguishability(
    states: np.ndarray,
    radius: float,
    measurement: Measurement = "range",
    meas_cov: np.ndarray | None = None,
    n_angles: int = 720,
) -> tuple[float, np.ndarray]:
    """How well the best other start at distance ``radius`` mimics the outputs (two vehicles).

    Translations are exact symmetries, so only the relative initial position
    ``Δ0 = p2o − p1o`` matters.  This returns

        d(r) = min_{‖δ‖ = r} sqrt( Σ_k ‖R^{-1/2} (h(x_k + δ₂) − h(x_k))‖² )

    where ``δ₂`` moves vehicle 2's positions by δ (angle rows wrapped), found on a
    grid of ``n_angles`` directions and refined by a bounded scalar search.
    ``d(r) = 0`` means a curve of indistinguishable starts passes at distance r
    (the thesis's space of unobservability: straight, in phase); a first-order
    null direction with ``d(r) > 0`` is observable at second order only (out of
    phase at A = 0).  With ``R`` given, ``d`` is in standard deviations of the
    measurement record.

    Parameters
    ----------
    states : ndarray, shape (K+1, 6)
        One nominal trajectory of two vehicles.
    radius : float
        Distance of the alternative relative start [m].
    measurement, meas_cov
        As :func:`~estimation.observability.gramian.observability_gramian`.
    n_angles : int
        Directions on the search grid.

    Returns
    -------
    d : float
        The minimum output difference.
    delta : ndarray, shape (2,)
        The minimizing relative displacement δ [m].
    """
    X = check_states(states, min_steps=1)
    if X.ndim != 2 or X.shape[-1] != layout.state_dim(2):
        raise ValueError(f"expected one trajectory with shape (K+1, 6), got {X.shape}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"expected a positive finite radius [m], got {radius!r}")
    if not (isinstance(n_angles, int | np.integer) and n_angles >= 8):
        raise ValueError(f"expected n_angles as an integer ≥ 8, got {n_angles!r}")
    suite = sensor_suite(measurement)
    Rinv = meas_cov_inverse(meas_cov, suite.dim)
    L = np.linalg.cholesky(Rinv)  # R⁻¹ = L Lᵀ, so ‖Lᵀ e‖² = eᵀ R⁻¹ e
    check_separation(X, suite)
    moved = layout.position_idx(2)[1]
    y0 = suite.h(X)

    def cost(angle: np.ndarray) -> np.ndarray:
        """Squared output difference (smooth at its zeros, unlike its root)."""
        d = radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)  # (..., 2)
        Y = np.broadcast_to(X, d.shape[:-1] + X.shape).copy()
        Y[..., moved] += d[..., None, :]
        e = suite.wrap(suite.h(Y) - y0)
        # ‖Lᵀ e_k‖² = e_kᵀ R⁻¹ e_k, summed over the record
        return (np.einsum("...ka,ab->...kb", e, L) ** 2).sum(axis=(-2, -1))

    grid = np.linspace(0.0, 2 * np.pi, n_angles, endpoint=False)
    values = np.concatenate([cost(chunk) for chunk in np.array_split(grid, max(1, n_angles // 90))])
    i = int(np.argmin(values))
    step = 2 * np.pi / n_angles
    # Search the offset from the grid point, so the tolerance on it is absolute.
    res = minimize_scalar(
        lambda t: float(cost(np.array(grid[i] + t))),
        bounds=(-step, step),
        method="bounded",
        options={"xatol": 1e-14},
    )
    best = min((values[i], grid[i]), (res.fun, grid[i] + res.x))
    return float(np.sqrt(best[0])), radius * np.array([np.cos(best[1]), np.sin(best[1])])


# --------------------------------------------------------------------------- planning cost
_GRAMIAN_MEASURES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    # eigenvalues of the relative Gramian, ascending, shape (..., 2N−2)
    "min_eig": lambda lam: lam[..., 0],
    "inv_cond": lambda lam: np.divide(
        lam[..., 0], lam[..., -1], out=np.zeros_like(lam[..., 0]), where=lam[..., -1] > 0
    ),
}


def _gramian_measure(mode: str) -> Callable[[np.ndarray], np.ndarray]:
    try:
        return _GRAMIAN_MEASURES[mode]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown mode {mode!r}; expected one of {', '.join(_GRAMIAN_MEASURES)}"
        ) from None


def gramian_cost(
    states: np.ndarray,
    controls: np.ndarray,
    dt: float,
    measurement: Measurement = "range",
    mode: str = "min_eig",
    meas_cov: np.ndarray | None = None,
    max_range: float = np.inf,
) -> np.ndarray:
    """Observability cost of candidate paths, batched: lower is more observable.

    The measure is taken on the relative Gramian (:func:`relative_gramian`) of the
    continuous-time information ``W_c = Δt Σ_k J_kᵀ R⁻¹ J_k ≈ ∫ Jᵀ R⁻¹ J dt``
    (so it does not depend on the step size), because the full ``W`` always has
    the two translations in its null space and its smallest eigenvalue is 0 for
    every path.  The cost is the negated measure:

    * ``'min_eig'`` — ``−λ_min(W_c,rel)`` [s/m² with R in m², s without R]; 0 for
      a path whose line of sight never turns;
    * ``'inv_cond'`` — ``−λ_min/λ_max`` of ``W_c,rel``, in [−1, 0], scale free.

    Parameters
    ----------
    states : ndarray, shape (..., K+1, 3N)
        Candidate joint state sequences, batched over leading axes.
    controls : ndarray, shape (..., K, 2N)
        Their controls.  With the headings fixed by the input the Gramian depends
        on the states alone; the controls are checked for consistent shape.
    dt : float
        Step [s].
    measurement : SensorSuite or {'range', 'bearing', 'range+bearing'}
        Measurement set.
    mode : {'min_eig', 'inv_cond'}
        Which measure.
    meas_cov : ndarray, shape (m, m), optional
        Measurement covariance R (identity when omitted).
    max_range : float
        Samples beyond this range carry no information [m].

    Returns
    -------
    ndarray, shape (...)
        Cost of each candidate.
    """
    X = check_states(states, min_steps=2)
    check_controls(controls, X.shape)
    dt = check_dt(dt)
    measure = _gramian_measure(mode)
    W = dt * observability_gramian(X, measurement, meas_cov=meas_cov, max_range=max_range)
    return -measure(np.clip(np.linalg.eigvalsh(relative_gramian(W)), 0.0, None))


def cost_from_gramian(W: np.ndarray, mode: str = "min_eig") -> np.ndarray:
    """The cost of :func:`gramian_cost` from Gramians already summed, shape (...,).

    ``W`` (..., 2N, 2N) is a sum of :func:`observability_gramian` terms, e.g. a
    tree node's accumulated along its branch; multiply by ``dt`` first to match
    :func:`gramian_cost` in ``'min_eig'`` mode.
    """
    measure = _gramian_measure(mode)
    return -measure(np.clip(np.linalg.eigvalsh(relative_gramian(W)), 0.0, None))
