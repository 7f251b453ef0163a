"""What a Monte Carlo batch returns, and the statistics computed from it."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy import stats

from estimation import layout
from estimation.models import wrap_angle


@dataclass(frozen=True)
class MonteCarloResult:
    """Everything the statistics need, per run (R runs, N vehicles, K steps).

    Attributes
    ----------
    truth : ndarray, shape (K+1, 3N)
        True states (the nominal trajectory).
    arrival_step : tuple of int
        Each vehicle's arrival step.
    est_arrival : ndarray, shape (R, N, 3N)
        EKF estimate at vehicle i's arrival (row i).
    cov_arrival : ndarray, shape (R, N, 3N, 3N)
        EKF covariance at vehicle i's arrival.
    dr_arrival : ndarray, shape (R, N, 3N)
        Dead-reckoning estimate at vehicle i's arrival.
    est_final, cov_final : ndarray, shapes (R, 3N), (R, 3N, 3N)
        EKF estimate and covariance at the last step K.
    sq_error : ndarray, shape (R, K+1, N)
        Squared position error of each vehicle at every step [m²].
    dr_sq_error : ndarray, shape (R, K+1, N)
        The same for dead reckoning [m²].
    gated : ndarray of int, shape (R,)
        Updates in which a row was skipped because its pair's predicted distance was < 1e-6 m.
    est_history, cov_history : ndarray, shapes (keep, K+1, 3N), (keep, K+1, 3N, 3N)
        Full estimate and covariance history of the first ``keep`` runs.
    """

    truth: np.ndarray
    arrival_step: tuple[int, ...]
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
        """Number of runs R."""
        return self.est_arrival.shape[0]

    @property
    def vehicles(self) -> int:
        """Team size N."""
        return self.est_arrival.shape[1]

    def _arrival_errors(self, est: np.ndarray) -> np.ndarray:
        """Position error vectors ``p̂i − pi`` at each vehicle's arrival, shape (R, N, 2) [m]."""
        pos = layout.position_idx(self.vehicles)
        return np.stack(
            [
                est[:, i, p] - self.truth[a, p]
                for i, (p, a) in enumerate(zip(pos, self.arrival_step, strict=True))
            ],
            axis=1,
        )

    def final_error(self) -> np.ndarray:
        """‖p̂i − pi‖ at each vehicle's arrival, shape (R, N) [m]."""
        return np.linalg.norm(self._arrival_errors(self.est_arrival), axis=-1)

    def dead_reckoning_error(self) -> np.ndarray:
        """Dead-reckoning final position error, shape (R, N) [m]."""
        return np.linalg.norm(self._arrival_errors(self.dr_arrival), axis=-1)

    def formation_errors(self, dead_reckoning: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Common-mode and relative position errors at arrival [m], each shape (R,).

        With ``e_i`` vehicle i's position error at its arrival, the common mode is
        ``‖mean_i e_i‖`` (a translation of the team, which no inter-vehicle
        measurement can see) and the relative error the RMS over pairs of
        ``‖e_j − e_i‖`` (for two vehicles ``‖e2 − e1‖``).
        """
        e = self._arrival_errors(self.dr_arrival if dead_reckoning else self.est_arrival)
        pairs = list(itertools.combinations(range(self.vehicles), 2))
        rel = sum(np.sum((e[:, j] - e[:, i]) ** 2, axis=-1) for i, j in pairs)
        return np.linalg.norm(e.mean(axis=1), axis=-1), np.sqrt(rel / max(len(pairs), 1))

    def nees(self) -> tuple[np.ndarray, np.ndarray]:
        """NEES of the full state at step K (R,) and of each vehicle's pose at arrival (R, N).

        ``ε = eᵀ P⁻¹ e`` with ``e = x̂ − x`` (headings wrapped), solved not inverted.
        """
        heading = layout.heading_idx(self.vehicles)
        e = self.est_final - self.truth[-1]
        e[:, heading] = wrap_angle(e[:, heading])
        full = np.einsum("ni,ni->n", e, np.linalg.solve(self.cov_final, e[..., None])[..., 0])
        per = np.empty((self.runs, self.vehicles))
        for i, a in enumerate(self.arrival_step):
            sl = layout.pose_slice(i)
            ei = self.est_arrival[:, i, sl] - self.truth[a, sl]
            ei[:, layout.THETA] = wrap_angle(ei[:, layout.THETA])
            Pi = self.cov_arrival[:, i, sl, sl]
            per[:, i] = np.einsum("ni,ni->n", ei, np.linalg.solve(Pi, ei[..., None])[..., 0])
        return full, per


def anees_bounds(runs: int, dof: int, level: float = 0.95) -> tuple[float, float]:
    """Two-sided chi-square bounds on the ANEES of ``runs`` runs of a ``dof``-state filter.

    ``R · ANEES ~ χ²(R · dof)`` for a consistent filter, so the bounds are
    ``χ²⁻¹((1 ∓ level)/2, R dof) / R``.
    """
    a = (1.0 - level) / 2.0
    return (
        float(stats.chi2.ppf(a, runs * dof) / runs),
        float(stats.chi2.ppf(1.0 - a, runs * dof) / runs),
    )
