"""The Monte Carlo kernel's inputs and outputs: truth, odometry, measurements, R runs at once.

One call runs every run, chunks of them on threads (:mod:`estimation.threads`);
each run is the textbook loop
— record, odometry, predict the covariance, step the mean, select the rows,
measure, update — written once in :mod:`estimation.compiled_kernels` and
compiled with the dispatch :mod:`estimation.compiled` generates from the
registered parts: the vehicle models (their step and sparse Jacobian entries),
the sensor kinds (value, gradient over their own columns, line of sight) and
the filter.  The loops know no formula of their own.

Structure exploited: per vehicle ``F = I + E`` has a few off-diagonal entries
(two for the unicycle), so ``F P Fᵀ`` is a few row and column axpys per
vehicle; each row of ``H`` has its kind's few columns; and ``m`` is small, so
the Joseph form is evaluated as rank-m corrections
(:mod:`estimation.filters.ekf`).  The tests hold the kernel to the plain-numpy
EKF of :mod:`estimation.testing` and to a filterpy loop at 1e-9.

The kernel is compiled for exactly one array specialisation: every argument is
a C-contiguous, writable float64 / int64 / bool array
(:func:`estimation.montecarlo.engine.simulate` makes them so).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from estimation import compiled, layout, threads
from estimation.compiled import contiguous, pack_rows, pack_team

__all__ = ["Noise", "Out", "Truth", "allocate", "contiguous", "pack_rows", "pack_team", "run"]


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


def allocate(runs: int, steps: int, keep: int, vehicles: int, n: int | None = None) -> Out:
    """Output arrays for ``runs`` runs of ``steps`` steps, ``keep`` full histories.

    ``n`` is the joint state dimension (default ``3 · vehicles``, all unicycles).
    """
    n = layout.state_dim(vehicles) if n is None else n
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


def run(
    truth: Truth, noise: Noise, rows: tuple, team: tuple, out: Out, filter_name: str = "ekf"
) -> None:
    """Fill ``out`` for every run of ``noise`` along ``truth`` (the compiled ``mc_run``).

    ``rows`` from :func:`pack_rows` (for the same ``filter_name``), ``team`` from
    :func:`pack_team`; the kernels of the filter ``filter_name``.
    """
    threads.over_range(
        compiled.kernels(filter_name).mc_run, noise.x0.shape[0],
        tuple(truth), tuple(noise), rows, team, tuple(out),
    )  # fmt: skip
