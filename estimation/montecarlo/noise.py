"""The Monte Carlo noise: standard-normal draws shared by the EKF and dead reckoning."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimation import layout


@dataclass(frozen=True)
class NoiseDraws:
    """Standard-normal draws shared by the EKF and the dead-reckoning baseline.

    Attributes
    ----------
    odometry : ndarray, shape (R, K, 2N)
        Scaled by ``sqrt(diag(Σu))`` (and zeroed while a vehicle holds) in use.
    measurement : ndarray, shape (R, K, m)
        Scaled by ``sqrt(diag(R))`` in use.
    initial : ndarray, shape (R, 3N)
        Initial estimate error, scaled by the square root of P0.
    """

    odometry: np.ndarray
    measurement: np.ndarray
    initial: np.ndarray

    @property
    def runs(self) -> int:
        """Number of runs R."""
        return self.odometry.shape[0]


def draw_noise(
    rng: np.random.Generator, runs: int, steps: int, m: int, vehicles: int = 2, team=None
) -> NoiseDraws:
    """Draw all the noise of ``runs`` runs of ``steps`` steps with ``m`` measurement rows.

    The draws come in a fixed order (odometry, measurements, initial errors), so
    a seed fixes every run.  ``vehicles`` is the team size N of unicycles, or
    ``team`` (an :class:`estimation.models.Team`) gives the per-vehicle sizes.
    """
    if team is not None:
        vehicles = team.size
    counts = (runs, steps, m, vehicles)
    if not all(isinstance(c, int | np.integer) and not isinstance(c, bool) for c in counts) or (
        min(counts) < 1
    ):
        raise ValueError(
            "expected integers runs ≥ 1, steps ≥ 1, m ≥ 1, vehicles ≥ 1; "
            f"got {runs!r}, {steps!r}, {m!r}, {vehicles!r}"
        )
    return NoiseDraws(
        odometry=rng.standard_normal(
            (runs, steps, layout.control_dim(vehicles) if team is None else team.control_dim)
        ),
        measurement=rng.standard_normal((runs, steps, m)),
        initial=rng.standard_normal(
            (runs, layout.state_dim(vehicles) if team is None else team.state_dim)
        ),
    )
