"""What the refiner minimises and what it must keep: a cost and the constraints.

**Cost.** Any registered cost (:meth:`planner.costs.Cost.evaluate` of each
perturbed plan); by default the rollout cost, the predicted final error the
tree planners minimise: the EKF's
covariance rolled out along the nominal plan without noise, each vehicle's
position variance ``Pxx + Pyy`` at its own arrival, and the team's score
``reduce_i √var_i`` (:func:`planner.costs.base.team_rmse`, ``mean`` by default) [m].
The rollouts of a batch of plans run in the compiled
:func:`estimation.batch_rollout.arrival_variance` on the scenario's own clock
(held to the numpy :func:`~estimation.rollout.covariance_rollout` by the tests), so
the exact cost :meth:`Objective.merit` returns equals
:func:`planner.evaluation.metrics.predicted_final_rmse` of the built trajectory.

**Merit** (what the descent steers by, :meth:`Objective.merit`): for the
rollout cost and any cost that rates a plan as it does, by its arrival
variances (:meth:`~planner.costs.rollout.RolloutCost.score_variances`), the cost read
at each vehicle's interpolated crossing time ``T_i`` of its disk's edge,
``var_i = (1 − w) var(a_i − 1) + w var(a_i)``, so that a one-step shift of an
arrival is no jump for finite differences, plus a logarithmic barrier on the
deadline slack::

    M(c) = reduce_i √var_i(c) − μ Σ_i log(s_i / dt),   s_i = (K + ½) dt − T_i(c) > 0,

which keeps every iterate on time while letting it use the slack (the optimum
of the cost usually spends the whole deadline: rrt-cost's plans arrive at it).
Any other cost is evaluated on each perturbed plan as a trajectory, plus the
same barrier.  With a :class:`~planner.refine.shaping.Shaping`, the merit also
takes the search-only terms of :mod:`planner.refine.shaping` (obstacle clearance
and separation penalties; for the rollout cost, the sensing range smoothed);
the exact cost the merit returns beside it never does.
``μ`` [m] is small (``barrier``): at the barrier's equilibrium the slack left is
``μ / (∂cost/∂T)``, a fraction of a second.

**Constraints** (:meth:`Objective.feasible`, every fine sample): each vehicle in
its goal disk by the horizon, the workspace, the obstacles and the minimum
separation of :class:`~planner.problem.geometry.FreeSpace`.  The turn-rate limit
and the speeds hold by construction (:mod:`planner.refine.controls`); a plan is
also passed through :meth:`Trajectory.violations` before it is returned.
"""

from __future__ import annotations

import numpy as np

from estimation.batch_rollout import arrival_variance
from planner.costs.base import Cost, team_rmse
from planner.costs.rollout import RolloutCost
from planner.problem.derived import derive
from planner.problem.scenario import Scenario
from planner.refine.controls import Motion
from planner.refine.shaping import Shaper, Shaping


class Objective:
    """A cost, its merit and the constraints of one scenario for batches of :class:`Motion`.

    Parameters
    ----------
    scenario : Scenario
    reduce : str
        ``"mean"`` or ``"max"`` over vehicles (:data:`~planner.costs.base.COST_REDUCTIONS`)
        of the default rating, the rollout cost.
    barrier : float
        Weight ``μ`` of the deadline barrier [m].
    rating : Cost, optional
        The cost to minimise, built for ``scenario`` (then ``reduce`` is unused);
        default: the rollout cost with ``reduce``.
    shaping : Shaping, optional
        Search-only terms of the merit (:mod:`planner.refine.shaping`); default none.
        The exact cost never includes them.
    """

    def __init__(
        self,
        scenario: Scenario,
        reduce: str = "mean",
        barrier: float = 1e-3,
        rating: Cost | None = None,
        shaping: Shaping | None = None,
    ) -> None:
        team_rmse(np.ones(1), reduce)  # the one check of ``reduce``
        if not (np.isfinite(barrier) and barrier >= 0):
            raise ValueError(f"expected the barrier weight as a number ≥ 0 [m], got {barrier!r}")
        self.scenario = scenario
        self.rating = RolloutCost(scenario, reduce=reduce) if rating is None else rating
        # The rollout's own rating of a plan: its arrival variances, compiled and smoothed.
        self.by_variance = (
            isinstance(self.rating, RolloutCost)
            and type(self.rating).evaluate is RolloutCost.evaluate
        )
        self.barrier = float(barrier)
        derived = derive(scenario)  # the scenario's one filter configuration and free space
        self.config = derived.config
        self.P0 = scenario.initial_covariance()
        self.free = derived.free
        self.shaper = Shaper(scenario, shaping) if shaping is not None else None
        if self.shaper is not None and not self.shaper.active:
            self.shaper = None
        self.horizon_steps = scenario.horizon_steps
        self.dt = float(scenario.dt)

    def _variances(
        self, motion: Motion, config=None, P0: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Variance at each arrival step and one step before, (b, N) each [m²].

        ``config``: another filter configuration (the range quadrature), default the
        scenario's; ``P0``: the covariance at the motion's first state, default the
        scenario's initial one.
        """
        K = max(int(motion.steps.max()), 1)
        return arrival_variance(
            motion.states[:, : K + 1],
            motion.controls[:, :K],
            motion.moving()[:, :K],
            np.minimum(motion.arrival, K),
            self.P0 if P0 is None else P0,
            self.config if config is None else config,
            before=True,
        )

    @property
    def continues(self) -> bool:
        """:meth:`merit` can rate the rest of plans from a later step (``start``)."""
        return self.by_variance and not (self.shaper is not None and self.shaper.range_configs)

    def merit(
        self, motion: Motion, start: int = 0, P0: np.ndarray | None = None, offset: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """The descent's merit ``M`` (inf where a vehicle is late) and the exact cost, (b,) each.

        With ``start`` > 0 (only where :attr:`continues`), ``motion`` is the rest of
        plans from step ``start`` on (``SteeringPerturbation.motion_from``), ``P0``
        their covariance there and ``offset`` [m] the shaping penalty of their samples
        before it: the merit and cost of the whole plans.
        """
        if start and not self.continues:
            raise ValueError("this objective rates whole plans only (start must be 0)")
        crossing = motion.arrival_time / self.dt  # fractional crossing, in the motion's steps
        slack = (self.horizon_steps + 0.5) - (start + crossing)  # [steps]
        late = ~motion.reached.all(axis=-1) | (slack <= 0).any(axis=-1)
        if self.by_variance:
            at, before = self._variances(motion, P0=P0)
            exact = self.rating.score_variances(at)
            w = np.clip(crossing - (motion.arrival - 1), 0.0, 1.0)
            w = np.where(motion.arrival > 0, w, 1.0)
            smooth = self.rating.score_variances((1 - w) * before + w * at)
            if self.shaper is not None and self.shaper.range_configs:
                # the expected cost over a logistic range (shaping.py): mean of the nodes
                for config in self.shaper.range_configs:
                    a, b = self._variances(motion, config)
                    smooth = smooth + self.rating.score_variances((1 - w) * b + w * a)
                smooth = smooth / (1 + len(self.shaper.range_configs))
        else:
            exact = np.array(
                [
                    np.inf if late[b] else self.rating.evaluate(motion.trajectory(b, self.dt, ""))
                    for b in range(len(late))
                ]
            )
            smooth = exact
        with np.errstate(divide="ignore", invalid="ignore"):
            bar = -self.barrier * np.log(np.where(slack > 0, slack, 1.0)).sum(axis=-1)
        if self.shaper is not None:
            bar = bar + self.shaper.penalty(motion.positions, motion.steps) + offset
        return np.where(late, np.inf, smooth + bar), exact

    # ------------------------------------------------------------------ constraints
    def feasible(self, motion: Motion) -> np.ndarray:
        """Every vehicle in its disk by the horizon and its path in free space, (b,) bool.

        Free space is :meth:`~planner.problem.geometry.FreeSpace.path_valid`: every
        sample and every chord between two (the rule the final check applies).
        """
        ok = motion.reached.all(axis=-1) & (motion.steps <= self.horizon_steps)
        for b in np.flatnonzero(ok):
            K = int(motion.steps[b])
            ok[b] = self.free.path_valid(motion.positions[b, : K + 1])
        return ok
