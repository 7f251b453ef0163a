"""What a Monte Carlo batch returns, the statistics computed from it, and their streaming summary.

:class:`MonteCarloResult` holds one block of runs in full (per-run, per-step
arrays); :meth:`MonteCarloResult.summary` reduces it to a
:class:`MonteCarloSummary`, whose memory is a few numbers per run (final errors
and NEES, no per-step arrays), and :meth:`MonteCarloSummary.merge` joins the
blocks' summaries.  The evaluator keeps only the summaries, so its memory does
not grow with runs × steps.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy import special

from estimation.models import Team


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
    filter : str
        The filter that ran (:mod:`estimation.filters`); its NEES is taken in its
        own error coordinates.  Every covariance above is in state coordinates.
    team : Team, optional
        The vehicles (default all unicycles); a position is 2-D or 3-D per vehicle.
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
    filter: str = "ekf"
    team: Team | None = None

    def _team(self) -> Team:
        return Team.uniform(self.vehicles) if self.team is None else self.team

    @property
    def runs(self) -> int:
        """Number of runs R."""
        return self.est_arrival.shape[0]

    @property
    def vehicles(self) -> int:
        """Team size N."""
        return self.est_arrival.shape[1]

    def _arrival_errors(self, est: np.ndarray) -> np.ndarray:
        """Position error vectors ``p̂i − pi`` at each vehicle's arrival, shape (R, N, d) [m].

        ``d`` is the largest position dimension of the team (2, or 3 with an
        airplane); a vehicle with a planar position has a zero z error (its
        altitude is known).
        """
        team = self._team()
        pos = [list(team.position_idx(i)) for i in range(team.size)]
        d = max(len(p) for p in pos)
        out = np.zeros((est.shape[0], team.size, d))
        for i, (p, a) in enumerate(zip(pos, self.arrival_step, strict=True)):
            out[:, i, : len(p)] = est[:, i, p] - self.truth[a, p]
        return out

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

        ``ε = eᵀ P⁺ e`` over the support of ``P`` (:func:`nees_on_support`):
        ``eᵀ P⁻¹ e``, solved, wherever ``P`` is regular; ``e`` and ``P`` in the
        filter's own error coordinates (:attr:`estimation.filters.Filter.coordinates`:
        ``e = x̂ − x`` with headings wrapped for the EKF and the UKF).
        """
        return self._nees()[:2]

    def nees_dof(self) -> tuple[np.ndarray, np.ndarray]:
        """Degrees of freedom of each NEES of :meth:`nees`: the rank of its ``P``, (R,), (R, N).

        ``3N`` and ``3`` unless some state is known exactly, e.g. a vehicle that
        starts in its goal disk with no initial uncertainty (rank 0 for its pose)
        or arrives after one step (rank 2: one step of speed and turn-rate noise).
        """
        return self._nees()[2:]

    def _nees(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        from estimation import filters

        team = self._team()
        own = filters.get(self.filter).nees_inputs
        e, P = own(self.est_final, self.truth[-1], self.cov_final, team)
        full, full_dof = nees_on_support(e, P)
        per = np.empty((self.runs, self.vehicles))
        per_dof = np.empty((self.runs, self.vehicles), dtype=np.int64)
        for i, a in enumerate(self.arrival_step):
            start = int(team.state_offsets[i])  # the filters' coordinates are per vehicle
            sl = slice(start, start + team.models[i].state_dim())
            e, P = own(self.est_arrival[:, i], self.truth[a], self.cov_arrival[:, i], team)
            per[:, i], per_dof[:, i] = nees_on_support(e[:, sl], P[:, sl, sl])
        return full, per, full_dof, per_dof

    def summary(self) -> MonteCarloSummary:
        """The block reduced to what the statistics need (O(R · N) floats, no per-step arrays)."""
        full, per, full_dof, per_dof = self._nees()
        formation = np.array(
            [[np.sum(a**2) for a in self.formation_errors(dr)] for dr in (False, True)]
        )
        return MonteCarloSummary(
            truth=self.truth,
            arrival_step=self.arrival_step,
            final_errors=self.final_error(),
            dead_reckoning_errors=self.dead_reckoning_error(),
            nees_full=full,
            nees_vehicle=per,
            nees_full_dof=full_dof.astype(DOF_DTYPE),
            nees_vehicle_dof=per_dof.astype(DOF_DTYPE),
            block_runs=(self.runs,),
            formation_sq_sum=formation,
            gated=int(self.gated.sum()),
            est_history=self.est_history,
            cov_history=self.cov_history,
        )


#: dtype of the per-run NEES degrees of freedom (≤ 3N ≤ 24): one byte a number.
DOF_DTYPE = np.int8


@dataclass(frozen=True)
class MonteCarloSummary:
    """The statistics of R runs, streamed block by block (R runs, N vehicles, K steps).

    Keeps, per run, the final errors (the percentiles and the histogram need
    every one) and the NEES with their degrees of freedom: ``(3N + 1) · 8 + N + 1``
    bytes a run (59 for two vehicles), no per-step arrays; sums for the formation
    errors and the gated updates; and the full histories of the few runs kept for
    figures.

    Attributes
    ----------
    truth : ndarray, shape (K+1, 3N)
        True states (the nominal trajectory).
    arrival_step : tuple of int
        Each vehicle's arrival step.
    final_errors, dead_reckoning_errors : ndarray, shape (R, N)
        ‖p̂i − pi‖ at each vehicle's arrival, EKF and dead reckoning [m].
    nees_full : ndarray, shape (R,)
        NEES of the full state at step K, over the covariance's support
        (:func:`nees_on_support`: 0 where it has no degree of freedom).
    nees_vehicle : ndarray, shape (R, N)
        NEES of each vehicle's pose at its arrival (the same rule).
    nees_full_dof, nees_vehicle_dof : ndarray of :data:`DOF_DTYPE`, shapes (R,), (R, N)
        Their degrees of freedom (:meth:`MonteCarloResult.nees_dof`).
    block_runs : tuple of int
        Runs of each block merged, in order (they sum to R): the sums of
        :meth:`anees` are taken block by block, as the blocks were simulated.
    formation_sq_sum : ndarray, shape (2, 2)
        Σ over runs of the squared ``[common, relative]`` formation errors
        (:meth:`MonteCarloResult.formation_errors`), rows ``[EKF, dead reckoning]`` [m²].
    gated : int
        Updates, over all runs, in which a row was gated.
    est_history, cov_history : ndarray, shapes (keep, K+1, 3N), (keep, K+1, 3N, 3N)
        Full estimate and covariance history of the first ``keep`` runs.
    """

    truth: np.ndarray
    arrival_step: tuple[int, ...]
    final_errors: np.ndarray
    dead_reckoning_errors: np.ndarray
    nees_full: np.ndarray
    nees_vehicle: np.ndarray
    nees_full_dof: np.ndarray
    nees_vehicle_dof: np.ndarray
    block_runs: tuple[int, ...]
    formation_sq_sum: np.ndarray
    gated: int
    est_history: np.ndarray
    cov_history: np.ndarray

    def __post_init__(self) -> None:
        """Check that the per-run arrays and the sums describe the same R runs of N vehicles."""
        n = len(self.arrival_step)
        shapes = (self.final_errors.shape, self.dead_reckoning_errors.shape,
                  self.nees_vehicle.shape, self.nees_vehicle_dof.shape,
                  self.nees_full.shape, self.nees_full_dof.shape,
                  np.shape(self.formation_sq_sum))  # fmt: skip
        runs = self.final_errors.shape[0] if self.final_errors.ndim == 2 else -1
        if shapes != ((runs, n),) * 4 + ((runs,),) * 2 + ((2, 2),) or runs < 1:
            raise ValueError(
                f"expected final errors, vehicle NEES and their dof (R, {n}) with R ≥ 1, "
                f"full-state NEES and dof (R,) and formation sums (2, 2); got {shapes}"
            )
        if sum(self.block_runs) != runs or min(self.block_runs, default=0) < 1:
            raise ValueError(
                f"expected block runs ≥ 1 summing to R = {runs}, got {self.block_runs}"
            )

    @classmethod
    def merge(
        cls, parts: Iterable[MonteCarloSummary], runs: int | None = None
    ) -> MonteCarloSummary:
        """The summary of all runs of ``parts``, in order (histories from the first part).

        ``parts`` may be a generator that simulates each block as it is asked for:
        given the total ``runs``, the per-run arrays go straight into arrays of
        that size and each part can be dropped once copied, so the memory is the
        result's plus one block's.  Without ``runs`` the parts are collected first.

        Raises
        ------
        ValueError
            No parts, parts of different trajectories, or not ``runs`` runs in all.
        """
        if runs is None:
            parts = list(parts)
            runs = sum(p.runs for p in parts)
        it = iter(parts)
        first = next(it, None)
        if first is None:
            raise ValueError("expected at least one block summary, got none")
        n = first.vehicles
        per_run = {  # attribute -> its array over all runs, filled part by part
            "final_errors": np.empty((runs, n)),
            "dead_reckoning_errors": np.empty((runs, n)),
            "nees_full": np.empty(runs),
            "nees_vehicle": np.empty((runs, n)),
            "nees_full_dof": np.empty(runs, dtype=DOF_DTYPE),
            "nees_vehicle_dof": np.empty((runs, n), dtype=DOF_DTYPE),
        }
        formation, gated, at, blocks = np.zeros((2, 2)), 0, 0, []
        for p in itertools.chain([first], it):
            if p.arrival_step != first.arrival_step or not np.array_equal(p.truth, first.truth):
                raise ValueError("expected block summaries of one trajectory, got several")
            if at + p.runs > runs:
                raise ValueError(f"expected {runs} runs in all, got more")
            for name, out in per_run.items():
                out[at : at + p.runs] = getattr(p, name)
            formation += p.formation_sq_sum
            gated += p.gated
            blocks.extend(p.block_runs)
            at += p.runs
        if at != runs:
            raise ValueError(f"expected {runs} runs in all, got {at}")
        return cls(
            truth=first.truth,
            arrival_step=first.arrival_step,
            **per_run,
            block_runs=tuple(blocks),
            formation_sq_sum=formation,
            gated=gated,
            est_history=first.est_history,
            cov_history=first.cov_history,
        )

    @property
    def runs(self) -> int:
        """Number of runs R."""
        return self.final_errors.shape[0]

    @property
    def vehicles(self) -> int:
        """Team size N."""
        return self.final_errors.shape[1]

    def final_error(self) -> np.ndarray:
        """‖p̂i − pi‖ at each vehicle's arrival, shape (R, N) [m]."""
        return self.final_errors

    def dead_reckoning_error(self) -> np.ndarray:
        """Dead-reckoning final position error, shape (R, N) [m]."""
        return self.dead_reckoning_errors

    def anees(self) -> tuple[float, np.ndarray]:
        """Average NEES: ``Σ_r ε_r / R`` of the full state and of each vehicle's pose (N,).

        A NEES with no degree of freedom counts as ``ε_r = 0`` (:func:`nees_on_support`).
        The sum is taken over each block (numpy's sum), then over the blocks in
        order: the floating-point sum the streamed evaluator has always taken, so a
        seed gives the same ANEES to the bit; any other order agrees to rounding
        (about 1e-15 relative).
        """
        full, per = 0.0, np.zeros(self.vehicles)
        for a, b in itertools.pairwise(itertools.accumulate(self.block_runs, initial=0)):
            full += float(np.sum(self.nees_full[a:b]))
            per += self.nees_vehicle[a:b].sum(axis=0)
        return full / self.runs, per / self.runs

    def mean_dof(self) -> tuple[float, np.ndarray]:
        """Mean NEES degrees of freedom: the full state's and each vehicle's (N,)."""
        return (
            float(np.sum(self.nees_full_dof, dtype=np.int64) / self.runs),
            np.sum(self.nees_vehicle_dof, axis=0, dtype=np.int64) / self.runs,
        )

    def formation_rmse(self) -> np.ndarray:
        """RMS ``[common, relative]`` formation errors, rows ``[EKF, dead reckoning]`` [m]."""
        return np.sqrt(self.formation_sq_sum / self.runs)


def nees_on_support(e: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """NEES ``ε = eᵀ P⁺ e`` over the support of ``P``, and its degrees of freedom.

    With ``P = V diag(λ) Vᵀ``, ``ε = Σ_k (v_kᵀ e)² / λ_k`` over the eigenvalues
    ``λ_k > n · eps · λ_max`` (numpy's ``matrix_rank`` tolerance), and
    ``dof = #{k}`` = rank of ``P``.  For a regular ``P`` this is ``eᵀ P⁻¹ e``, and
    it is computed that way (``solve``), so the usual case is unchanged.  A
    direction the filter holds exactly (``λ = 0``: a state known exactly and never
    perturbed) carries no error either, and is left out rather than dividing 0 by 0.

    Parameters
    ----------
    e : ndarray, shape (R, n)
        Errors ``x̂ − x``.
    P : ndarray, shape (R, n, n)
        Covariances.

    Returns
    -------
    eps : ndarray, shape (R,)
    dof : ndarray of int, shape (R,)
    """
    w, V = np.linalg.eigh(P)
    tol = w[:, -1:] * P.shape[-1] * np.finfo(float).eps
    support = w > tol
    dof = support.sum(axis=-1)
    proj = np.einsum("rji,rj->ri", V, e)
    eps = np.where(support, proj**2 / np.where(support, w, 1.0), 0.0).sum(axis=-1)
    regular = dof == P.shape[-1]
    if regular.any():
        er = e[regular]
        eps[regular] = np.einsum("ri,ri->r", er, np.linalg.solve(P[regular], er[..., None])[..., 0])
    return eps, dof


def chi2_quantile(p: float, dof: float) -> float:
    """The ``p`` quantile of the chi-square law with ``dof`` degrees of freedom, ``p`` in (0, 1).

    ``χ²⁻¹(p, k) = 2 P⁻¹(k/2, p)``, ``P⁻¹`` the inverse of the regularised lower
    incomplete gamma function: what ``scipy.stats.chi2.ppf`` computes, bit for
    bit, without importing ``scipy.stats`` (half a second of every command's start).
    """
    return float(2.0 * special.gammaincinv(dof / 2.0, p))


def anees_bounds(runs: int, dof: float, level: float = 0.95) -> tuple[float, float]:
    """Two-sided chi-square bounds on the ANEES of ``runs`` runs of a ``dof``-state filter.

    ``R · ANEES ~ χ²(R · dof)`` for a consistent filter, so the bounds are
    ``χ²⁻¹((1 ∓ level)/2, R dof) / R``.  ``dof`` may be a mean over runs
    (:meth:`MonteCarloSummary.mean_dof`); ``R · dof`` is then the total.

    Raises
    ------
    ValueError
        ``runs`` not an integer ≥ 1, ``dof`` not a number > 0, or ``level`` not in (0, 1).
    """
    if (
        isinstance(runs, bool)
        or not isinstance(runs, int | np.integer)
        or runs < 1
        or isinstance(dof, bool)
        or not isinstance(dof, int | float | np.integer | np.floating)
        or not (np.isfinite(dof) and dof > 0)
    ):
        raise ValueError(f"expected integer runs ≥ 1 and dof > 0, got {runs!r}, {dof!r}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"expected a level in (0, 1), got {level!r}")
    a = (1.0 - level) / 2.0
    return (
        chi2_quantile(a, runs * dof) / runs,
        chi2_quantile(1.0 - a, runs * dof) / runs,
    )
