"""The Gramian cost: observability of the initial positions along the path (thesis ch. 3).

Nodes accumulate the continuous-time Gramian ``W = Δt Σ_k J_kᵀ R⁻¹ J_k`` of
:func:`estimation.observability.observability_gramian` along their branch (the
cost's statistic, :meth:`GramianCost.edge_state`); a candidate adds its edge's
samples and the rollout cost's straight-line continuation to the goals, and the
score is :func:`estimation.observability.cost_from_gramian` (``−λ_min`` or
``−λ_min/λ_max`` of the Gramian beyond the translations; lower is more
observable).  The covariance is still rolled out, so the plan's predicted error
is reported as with every cost.  A whole plan is rated the same way
(:meth:`GramianCost.evaluate`): the Gramian of every sample of its trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from estimation import layout
from planner.costs.base import Candidates, register_cost
from planner.costs.rollout import RolloutCost, RolloutParams
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory

#: Measures of :func:`estimation.observability.cost_from_gramian`.
GRAMIAN_MEASURES = ("min_eig", "inv_cond")


@dataclass(frozen=True)
class GramianParams(RolloutParams):
    """``[planners.<name>.cost]`` with ``mode = "gramian"``: the rollout's keys and ``measure``.

    ``reduce`` only says how the plan's reported ``predicted_cost`` is made.

    Attributes
    ----------
    measure : str
        ``"min_eig"`` or ``"inv_cond"`` (:data:`GRAMIAN_MEASURES`).
    """

    measure: str = field(default="min_eig", metadata={"choices": GRAMIAN_MEASURES})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.measure not in GRAMIAN_MEASURES:
            raise ValueError(
                f"expected gramian_measure in {GRAMIAN_MEASURES}, got {self.measure!r}"
            )


@register_cost("gramian")
@dataclass(frozen=True, eq=False)
class GramianCost(RolloutCost):
    """Observability-Gramian cost of the whole path, flown straight on to the goals.

    Parameters
    ----------
    gramian_measure : str
        ``"min_eig"`` or ``"inv_cond"``.
    """

    unit: ClassVar[str] = " (Gramian cost)"
    result_key: ClassVar[str | None] = "gramian_cost"
    Params: ClassVar[type] = GramianParams

    gramian_measure: str = "min_eig"

    @classmethod
    def from_params(cls, scenario: Scenario, params: GramianParams) -> GramianCost:
        """Built from its parameters."""
        return cls(
            scenario,
            to_go_step=params.to_go_step,
            reduce=params.reduce,
            gramian_measure=params.measure,
        )

    def params(self) -> GramianParams:
        """Its parameters (the inverse of :meth:`from_params`)."""
        return GramianParams(self.to_go_step, self.reduce, self.gramian_measure)

    def evaluate(self, trajectory: Trajectory) -> float:
        """Gramian cost of a whole plan: the information of each of its samples, summed.

        The samples are those of the tree's branches: every ``dt`` from the start
        to the last vehicle's arrival, a vehicle that has arrived holding its place.

        Raises
        ------
        ValueError
            A trajectory for another team size or clock than the scenario's.
        """
        from estimation.observability import cost_from_gramian

        trajectory.check_fits(self.scenario)
        end = int(max(trajectory.arrival_step))
        positions = layout.positions(trajectory.states[: end + 1])
        W = self.sample_gramians(positions, self.scenario.dt).sum(axis=0)
        return float(cost_from_gramian(W, self.gramian_measure))

    def sample_gramians(self, positions: np.ndarray, dt: float) -> np.ndarray:
        """Information ``dt · J_kᵀ R⁻¹ J_k`` of each sample, ``(..., N, 2)`` → ``(..., 2N, 2N)``.

        ``J_k`` is the derivative of the scenario's measurements (its sensor suite)
        with respect to the initial positions
        (:func:`estimation.observability.observability_gramian` of one sample); rows
        beyond ``max_range`` or of coincident vehicles add nothing.
        """
        from estimation.observability import observability_gramian

        X = layout.states_from_poses(positions)[..., None, :]  # one sample, headings 0
        cfg = self.config
        return dt * observability_gramian(X, cfg.sensors, meas_cov=cfg.meas_cov)

    # ------------------------------------------------------------------ the tree's protocol
    def root_state(self, positions: np.ndarray) -> np.ndarray:
        """The root sample's information, ``(N, 2)`` → ``(2N, 2N)``."""
        return self.sample_gramians(positions, self.scenario.dt)

    def edge_state(
        self, parent_state: np.ndarray, positions: np.ndarray, steps: np.ndarray
    ) -> np.ndarray:
        """Parent's Gramian plus samples ``1..steps`` of each edge, ``(c, 2N, 2N)``."""
        W = self.sample_gramians(positions[:, 1:], self.scenario.dt)  # (c, M, 2N, 2N)
        use = np.arange(1, positions.shape[1])[None, :] <= steps[:, None]
        return parent_state + np.einsum("cm,cmij->cij", use.astype(float), W)

    def candidate_scores(
        self, candidates: Candidates, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Gramian cost of each candidate's path, flown straight on to the goals, (c,)."""
        from estimation.observability import cost_from_gramian

        c = candidates
        W = c.cost_state
        straight = self.straight_on(c.end_positions(), c.arrived)
        if straight is not None:
            W = W + self.sample_gramians(straight[0][:, 1:], self.to_go_step).sum(axis=1)
        return cost_from_gramian(W, self.gramian_measure)

    def goal_scores(self, arrival_var: np.ndarray, state: np.ndarray | None) -> np.ndarray:
        """Gramian cost of goal branches from their accumulated Gramians, (g,)."""
        from estimation.observability import cost_from_gramian

        return cost_from_gramian(state, self.gramian_measure)
