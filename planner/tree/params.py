"""Tuning parameters of the tree planners, read from ``[planners.<name>]`` tables."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from planner.costs import cost_names
from planner.costs.base import COST_REDUCTIONS
from planner.costs.gramian import GRAMIAN_MEASURES
from planner.costs.sampled import MIN_SAMPLE_RUNS
from planner.problem.params import scenario_params
from planner.problem.scenario import Scenario


@dataclass(frozen=True)
class TreeParams:
    """Tuning of the tree planners; a scenario's ``[planners.<name>]`` table overrides it.

    Attributes
    ----------
    edge_time : float
        Longest edge [s].
    min_edge_time : float
        Shortest edge, except one that reaches the goal or is cut by an obstacle [s].
    goal_bias : float
        Probability that a proposal targets the goals.
    candidates : int
        Candidates per iteration for ``rrt-cost`` and ``rrt-iterative`` (thesis: 10).
    epsilon : float
        ``rrt-iterative``: radius around the leader's new vertex for the follower [m].
    spread : float
        ``rrt-cost``: half-angle about the line to the goal of the candidates drawn
        around the newest vertex [rad].
    slack_share : float
        ``rrt-cost``: how fast candidates may spend the slack before the deadline;
        one edge of length r may use ``slack_share × r / remaining`` of it.
    nearest_pool : int
        Nodes closest in the plane that the nearest-node search scores by Dubins length.
    to_go_step : float
        Coarse step of the cost's straight-line continuation [s].
    cost_mode : str
        A registered cost (:func:`planner.costs.cost_names`): ``"rollout"``,
        ``"sampled"`` or ``"gramian"`` (see :mod:`planner.costs`).
    cost_reduce : str
        How the vehicles' predicted final errors make one score in ``"rollout"``
        and ``"sampled"`` mode: ``"mean"`` over the vehicles (the default, the
        thesis's) or ``"max"`` (the worst vehicle).  ``"gramian"`` scores the
        team's Gramian as a whole.
    gramian_measure : str
        ``"min_eig"`` or ``"inv_cond"``: the Gramian measure in ``"gramian"`` mode.
    sample_runs : int
        Simulated runs per candidate in ``"sampled"`` mode (≥ 2, checked in every mode).
    max_iterations : int
        Stop each ``solve`` after this many iterations (0: only the termination condition).
        With it, anytime planners are deterministic whatever the machine speed.
    """

    edge_time: float = 20.0
    min_edge_time: float = 2.0
    goal_bias: float = 0.2
    candidates: int = 10
    epsilon: float = 300.0
    spread: float = 1.2
    slack_share: float = 8.0
    nearest_pool: int = 128
    to_go_step: float = 2.0
    cost_mode: str = field(default="rollout", metadata={"choices": cost_names()})
    cost_reduce: str = field(default="mean", metadata={"choices": COST_REDUCTIONS})
    gramian_measure: str = field(default="min_eig", metadata={"choices": GRAMIAN_MEASURES})
    sample_runs: int = 20
    max_iterations: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "float" and not math.isfinite(value):
                raise ValueError(f"expected a finite {f.name}, got {value!r}")
        if not 0 < self.min_edge_time <= self.edge_time:
            raise ValueError(
                f"expected 0 < min_edge_time ≤ edge_time, got {self.min_edge_time}, "
                f"{self.edge_time}"
            )
        if not 0.0 <= self.goal_bias <= 1.0:
            raise ValueError(f"expected goal_bias in [0, 1], got {self.goal_bias}")
        for name in ("candidates", "nearest_pool"):
            if getattr(self, name) < 1:
                raise ValueError(f"expected {name} ≥ 1, got {getattr(self, name)}")
        if self.max_iterations < 0 or self.epsilon <= 0:
            raise ValueError("expected max_iterations ≥ 0 and epsilon > 0")
        if self.sample_runs < MIN_SAMPLE_RUNS:
            raise ValueError(f"expected sample_runs ≥ {MIN_SAMPLE_RUNS}, got {self.sample_runs}")
        if self.cost_mode not in cost_names():
            raise ValueError(f"expected cost_mode in {cost_names()}, got {self.cost_mode!r}")
        if self.gramian_measure not in GRAMIAN_MEASURES:
            raise ValueError(
                f"expected gramian_measure in {GRAMIAN_MEASURES}, got {self.gramian_measure!r}"
            )
        if self.cost_reduce not in COST_REDUCTIONS:
            raise ValueError(f"expected cost_reduce in {COST_REDUCTIONS}, got {self.cost_reduce!r}")

    def check_scenario(self, scenario: Scenario) -> tuple[str, str] | None:
        """The first key that does not fit ``scenario``, and why; None if all do.

        The durations (``edge_time``, ``min_edge_time``, ``to_go_step``) are at most
        the scenario's ``horizon``: no edge or step is longer than the whole flight
        (``edge_time = 1e308`` overflowed the step count).
        """
        for name in ("edge_time", "min_edge_time", "to_go_step"):
            value = getattr(self, name)
            if not 0 < value <= scenario.horizon:
                return (
                    name,
                    f"expected a duration in (0, horizon = {scenario.horizon:g}] s, got {value!r}",
                )
        return None

    @classmethod
    def from_scenario(cls, scenario: Scenario, planner: str) -> TreeParams:
        """Defaults overridden by ``[planners.<planner>]``; bad keys name the table."""
        return scenario_params(cls, scenario, planner)
