"""Monte Carlo simulation of one trajectory: checks the inputs, packs them, runs the kernel.

The simulation model is DESIGN.md's, exactly:

* truth — Euler steps of eq. 3.11 with the commanded controls, so every run's
  truth is the nominal trajectory ``X``;
* odometry — ``ũ = u + w``, ``w ~ N(0, Σu)`` drawn fresh every step and run, and
  zero for a vehicle that has arrived (it holds still);
* filter — predict with ``ũ`` (eq. 3.11, 3.16–3.19, Jacobians at the prior
  estimate), then one update per step with the suite's rows whose pair's true
  distance is ≤ ``max_range``; rows whose pair's predicted distance is below
  1e-6 m are skipped and the update is counted as gated; Joseph form; float64;
* dead reckoning — the same odometry integrated without any update.
"""

from __future__ import annotations

import numpy as np

from estimation import sensors, workload
from estimation.montecarlo import kernel
from estimation.montecarlo.noise import NoiseDraws, draw_noise
from estimation.montecarlo.result import MonteCarloResult
from estimation.rollout import FilterConfig

_c = kernel.contiguous  # the one C-contiguous, writable specialisation the kernel takes


#: Relative tolerance of the symmetry and positive semi-definiteness checks of P0.
P0_TOLERANCE = 1e-9


def _square_root(P0: np.ndarray, nx: int) -> np.ndarray:
    """Symmetric square root ``S S = P0`` of a checked initial covariance.

    Unlike a Cholesky factor it exists for any positive semi-definite P0 (e.g.
    some states known exactly, variance 0).  Eigenvalues down to
    ``−P0_TOLERANCE · max|λ|`` count as round-off and are clipped to 0.

    Raises
    ------
    ValueError
        P0 not (nx, nx), not finite, not symmetric or not positive semi-definite.
    """
    if P0.shape != (nx, nx) or not np.isfinite(P0).all():
        raise ValueError(f"expected a finite P0 of shape ({nx}, {nx}), got {P0.shape}")
    scale = max(float(np.abs(P0).max()), np.finfo(float).tiny)
    asym = float(np.abs(P0 - P0.T).max())
    if asym > P0_TOLERANCE * scale:
        raise ValueError(f"expected a symmetric P0, got max |P0 − P0ᵀ| = {asym:.3g}")
    w, V = np.linalg.eigh(P0)
    if w.min() < -P0_TOLERANCE * scale:
        raise ValueError(f"expected a positive semi-definite P0, got the eigenvalue {w.min():.3g}")
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def simulate(
    states: np.ndarray,
    controls: np.ndarray,
    moving: np.ndarray,
    arrival_step: tuple[int, ...],
    config: FilterConfig,
    draws: NoiseDraws,
    P0: np.ndarray | None = None,
    keep: int = 1,
) -> MonteCarloResult:
    """Run the scenario's filter and dead reckoning for every run in ``draws`` along one trajectory.

    Parameters
    ----------
    states : ndarray, shape (K+1, 3N)
        Nominal = true joint states.
    controls : ndarray, shape (K, 2N)
        Commanded controls.
    moving : ndarray of bool, shape (K, N)
        Vehicle under way at each step (odometry noise only then).
    arrival_step : sequence of N int
        Where each vehicle's final error is taken.
    config : FilterConfig
        Noise and sensors (used both to simulate and in the filter).
    draws : NoiseDraws
        Standard-normal draws; ``draws.measurement`` has ``config.measurement_dim`` columns.
    P0 : ndarray, shape (3N, 3N), optional
        Initial covariance (zeros: the start is known exactly).  The initial
        estimate is ``X[0] + P0^½ n`` with ``n = draws.initial``.
    keep : int
        Number of runs whose full history is returned (for figures and tests).

    Raises
    ------
    ValueError
        Shapes that do not fit together ("expected …, got …"), or a P0 that is not a
        finite symmetric positive semi-definite (3N, 3N) matrix.
    """
    X = _c(states, np.float64)
    U = _c(controls, np.float64)
    if X.ndim != 2 or U.ndim != 2:
        raise ValueError(
            f"expected states (K+1, 3N) and controls (K, 2N), got {X.shape}, {U.shape}"
        )
    K = U.shape[0]
    team_ = config.team
    n = team_.size
    suite = config.sensors
    m = suite.dim
    nx, nu = team_.state_dim, team_.control_dim
    if X.shape[1] != nx:
        raise ValueError(
            f"the filter is configured for {n} vehicles ({nx} state entries), "
            f"states have {X.shape[1]} entries"
        )
    if X.shape[0] != K + 1 or U.shape[1] != nu or np.shape(moving) != (K, n):
        raise ValueError(
            f"expected states (K+1, {nx}), controls (K, {nu}) and moving (K, {n}) "
            f"for K = {K}; got {X.shape}, {U.shape} and {np.shape(moving)}"
        )
    arrival = _c(arrival_step, np.int64)
    if arrival.shape != (n,) or arrival.min() < 0 or arrival.max() > K:
        raise ValueError(f"expected {n} arrival steps in [0, {K}], got {arrival_step!r}")
    want = ((K, nu), (K, m), (nx,))
    got = (draws.odometry.shape[1:], draws.measurement.shape[1:], draws.initial.shape[1:])
    if got != want or not draws.runs == len(draws.measurement) == len(draws.initial):
        raise ValueError(
            f"noise draws have shapes {draws.odometry.shape}, {draws.measurement.shape}, "
            f"{draws.initial.shape}; expected (R, {K}, {nu}), (R, {K}, {m}) and (R, {nx})"
        )
    if not (np.isfinite(X).all() and np.isfinite(U).all()):
        raise ValueError("expected finite states and controls")
    P0 = np.zeros((nx, nx)) if P0 is None else _c(P0, np.float64)
    S = _square_root(P0, nx)
    R = _c(suite.covariance(), np.float64)
    truth = kernel.Truth(
        X=X,
        U=U,
        moving=_c(moving, np.float64),
        z=_c(suite.h(X[1:], team_), np.float64),
        measured=_c(suite.in_range(X[1:], team_), np.bool_),
        arrival=arrival,
    )
    noise = kernel.Noise(
        sig_u=_c(np.sqrt(np.diag(config.control_cov)), np.float64),
        sig_z=_c(np.sqrt(np.diag(R)), np.float64),
        odometry=_c(draws.odometry, np.float64),
        measurement=_c(draws.measurement, np.float64),
        x0=_c(X[0] + _c(draws.initial, np.float64) @ S.T, np.float64),
        P0=P0,
    )
    if not (np.isfinite(noise.sig_u).all() and np.isfinite(noise.sig_z).all()):
        raise ValueError("expected finite noise standard deviations")
    rows = kernel.pack_rows(suite, config.dt, config.team, config.filter)
    team = kernel.pack_team(config.team)
    kept = int(min(max(keep, 0), draws.runs))
    out = kernel.allocate(draws.runs, K, kept, n, nx)
    per_call = workload.runs_per_call(nx, m, K)
    for start in range(0, draws.runs, per_call):  # Ctrl-C lands between calls
        stop = min(start + per_call, draws.runs)
        _run_slice(truth, noise, rows, team, out, start, stop, kept, config.filter)
    # Out's fields are MonteCarloResult's per-run fields, in the same names.
    return MonteCarloResult(
        truth=X,
        arrival_step=tuple(int(a) for a in arrival),
        team=team_,
        **out._asdict(),
        filter=config.filter,
    )


def _run_slice(
    truth: kernel.Truth,
    noise: kernel.Noise,
    rows: tuple,
    team: tuple,
    out: kernel.Out,
    start: int,
    stop: int,
    kept: int,
    filter_name: str,
) -> None:
    """The kernel on runs ``start:stop`` (views: C-contiguous slices of the first axis).

    Every run is independent of the others, so the results are those of one call
    on all the runs, bit for bit; the first ``kept`` runs keep their histories.
    """
    first = min(start, kept)
    part = noise._replace(
        odometry=noise.odometry[start:stop],
        measurement=noise.measurement[start:stop],
        x0=noise.x0[start:stop],
    )
    views = {
        name: a[first:kept] if name in _HISTORIES else a[start:stop]
        for name, a in out._asdict().items()
    }
    kernel.run(truth, part, rows, team, kernel.Out(**views), filter_name)


#: The fields of the kernel's output that hold the full histories of the kept runs.
_HISTORIES = ("est_history", "cov_history")


def warm_up(filter_name: str = "ekf") -> None:
    """Compile (or load from numba's cache) filter ``filter_name``'s kernel, on a two-step problem.

    Every later :func:`simulate` reuses that one specialisation, whatever the
    team size, the sensors or the flags of the input arrays.
    """
    suite = sensors.SensorSuite.from_names(("range", "bearing"))
    config = FilterConfig(dt=0.1, control_cov=np.eye(4) * 1e-2, sensors=suite, filter=filter_name)
    X = np.array([[0.0, 0.0, 0.0, 0.0, 300.0, 0.0]] * 3)
    X[:, [0, 3]] = [[0.0], [3.0], [6.0]]
    U = np.tile([30.0, 0.0, 30.0, 0.0], (2, 1))
    draws = draw_noise(np.random.default_rng(0), 1, 2, suite.dim)
    simulate(X, U, np.ones((2, 2), dtype=bool), (2, 2), config, draws)
