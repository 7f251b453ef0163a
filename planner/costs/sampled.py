"""The sampled cost (the thesis's way): simulated EKF runs over each candidate edge.

As :class:`~planner.costs.rollout.RolloutCost`, except that at the end of each
candidate edge (or at a vehicle's arrival on it) the rollout's predicted
variance is replaced by the mean squared error of ``sample_runs`` simulated runs
of the filter (truth, noisy odometry and ranges, the EKF:
:func:`estimation.montecarlo.simulate`) along the edge, started from estimates
drawn from ``N(x, P)`` at the parent node.  The straight-line continuation
after the edge is still the rollout's.  The simulated runs only guide the
search: a whole plan is rated as the rollout cost rates it (its
:meth:`~planner.costs.rollout.RolloutCost.evaluate`, the predicted final error),
and so are the goal branches.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from estimation.layout import position_var
from planner.costs.base import Candidates, register_cost
from planner.costs.chord import chord_states
from planner.costs.rollout import RolloutCost, RolloutParams
from planner.problem.scenario import Scenario

#: Fewest simulated runs per candidate: a mean squared error needs two to mean anything.
MIN_SAMPLE_RUNS = 2


@dataclass(frozen=True)
class SampledParams(RolloutParams):
    """``[planners.<name>.cost]`` with ``mode = "sampled"``: the rollout's keys and ``sample_runs``.

    Attributes
    ----------
    sample_runs : int
        Simulated runs per candidate (≥ 2).
    """

    sample_runs: int = 20

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.sample_runs < MIN_SAMPLE_RUNS:
            raise ValueError(f"expected sample_runs ≥ {MIN_SAMPLE_RUNS}, got {self.sample_runs!r}")


@register_cost("sampled")
@dataclass(frozen=True, eq=False)
class SampledCost(RolloutCost):
    """Rollout cost with simulated errors over each candidate edge.

    Parameters
    ----------
    sample_runs : int
        Simulated runs per candidate (≥ 2).
    """

    Params: ClassVar[type] = SampledParams

    sample_runs: int = 20

    @staticmethod
    def prepare(filter_name: str) -> None:
        """Compile (first run after install) or load the filter's numba Monte Carlo kernel."""
        from estimation.montecarlo import warm_up

        warm_up(filter_name)

    @classmethod
    def from_params(cls, scenario: Scenario, params: SampledParams) -> SampledCost:
        """Built from its parameters."""
        return cls(
            scenario,
            to_go_step=params.to_go_step,
            reduce=params.reduce,
            sample_runs=params.sample_runs,
        )

    def params(self) -> SampledParams:
        """Its parameters (the inverse of :meth:`from_params`)."""
        return SampledParams(self.to_go_step, self.reduce, self.sample_runs)

    def final_var(
        self, candidates: Candidates, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """The rollout's final variance with the simulated error at the edge's end, (c, N) [m²].

        Needs ``rng``.  Vehicles arrived before the edge keep their variance.
        """
        c = candidates
        final = super().final_var(c)
        here = c.arrival_local >= 0
        at = np.where(here, c.arrival_local, c.steps[:, None])
        predicted = np.where(here, c.arrival_var, position_var(c.cov))
        sampled = self.sampled_var(c.parent_cov, c.positions, c.moving, at, rng)
        return np.where(c.parent_arrived, final, final - predicted + sampled)

    def sampled_var(
        self,
        P0: np.ndarray,
        positions: np.ndarray,
        moving: np.ndarray,
        at: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """Mean squared position error of simulated EKF runs over candidate edges.

        Parameters
        ----------
        P0 : ndarray, shape (c, 3N, 3N)
            Covariance at each edge's first sample (any PSD matrix).
        positions : ndarray, shape (c, M+1, N, 2)
        moving : ndarray of bool, shape (c, M, N)
        at : ndarray of int, shape (c, N)
            Sample at which each vehicle's error is wanted (its arrival or the end).
        rng : numpy Generator

        Returns
        -------
        ndarray, shape (c, N)
            Mean over ``sample_runs`` runs of ``‖p̂i − pi‖²`` at ``at`` [m²].
        """
        from estimation import montecarlo

        config = self.config
        vehicles = np.arange(at.shape[-1])
        out = np.empty(at.shape)
        for i in range(len(P0)):
            steps = int(at[i].max())
            states, controls = chord_states(positions[i, : steps + 1], moving[i, :steps], config.dt)
            draws = montecarlo.draw_noise(
                rng, self.sample_runs, steps, config.measurement_dim, vehicles=len(vehicles)
            )
            res = montecarlo.simulate(
                states, controls, moving[i, :steps], (steps,) * len(vehicles), config, draws, P0[i]
            )
            out[i] = res.sq_error[:, at[i], vehicles].mean(axis=0)
        return out
