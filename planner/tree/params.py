"""Tuning parameters of the tree planners, read from ``[planners.<name>]`` tables.

Each variant declares its own: :class:`TreeParams` (what every tree planner
reads: edges, goal bias, nearest pool, iterations, its cost), ``rrt-cost``'s
:class:`CostRRTParams` and ``rrt-iterative``'s :class:`IterativeParams`.

The cost is the nested table ``[planners.<name>.cost]``: ``mode`` names a
registered cost and the other keys are that cost's own parameters
(:func:`planner.costs.read_cost_table`)::

    [planners.rrt-cost.cost]
    mode = "gramian"
    measure = "inv_cond"

The flat keys of earlier versions are accepted as before, in the planner's own
table: ``cost_mode`` (the ``mode``), ``cost_reduce`` (``reduce``),
``gramian_measure`` (``measure``), ``sample_runs`` and ``to_go_step``.  Each is
checked by every built-in cost that has it, whatever the mode, as it always was;
they may not be mixed with a ``cost`` table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from planner.costs import CostSpec, cost_class, cost_field, cost_names, read_cost_table
from planner.costs.base import COST_REDUCTIONS
from planner.costs.gramian import GRAMIAN_MEASURES
from planner.problem.params import scenario_params
from planner.problem.scenario import Scenario
from planner.problem.tables import Table

#: Flat key of a tree planner's table → the cost parameter it sets (the accepted older form).
FLAT_COST_KEYS = {
    "to_go_step": "to_go_step",
    "cost_reduce": "reduce",
    "gramian_measure": "measure",
    "sample_runs": "sample_runs",
}


@dataclass(frozen=True)
class TreeParams:
    """What every tree planner reads from its ``[planners.<name>]`` table (``rrt``'s all).

    Attributes
    ----------
    edge_time : float
        Longest edge [s]; left at its default, the horizon when that is shorter.
    min_edge_time : float
        Shortest edge, except one that reaches the goal or is cut by an obstacle [s].
    goal_bias : float
        Probability that a proposal targets the goals.
    nearest_pool : int
        Nodes closest in the plane that the nearest-node search scores by Dubins length.
    max_iterations : int
        Stop each ``solve`` after this many iterations (0: only the termination condition).
        With it, anytime planners are deterministic whatever the machine speed.
    cost : CostSpec or None
        The nested ``[planners.<name>.cost]`` table (``None``: the flat keys below);
        a mapping given here is read as that table.
    cost_mode : str
        Flat form of ``cost.mode``: a registered cost (:func:`planner.costs.cost_names`),
        ``"rollout"`` (the default), ``"sampled"`` or ``"gramian"`` (see :mod:`planner.costs`).
    cost_reduce : str
        Flat form of ``cost.reduce``: ``"mean"`` or ``"max"`` of the vehicles'
        predicted final errors.
    gramian_measure : str
        Flat form of ``cost.measure`` (``"gramian"`` mode): ``"min_eig"`` or ``"inv_cond"``.
    sample_runs : int
        Flat form of ``cost.sample_runs`` (``"sampled"`` mode, ≥ 2, checked in every mode).
    to_go_step : float
        Flat form of ``cost.to_go_step``: coarse step of the cost's straight-line
        continuation [s].
    """

    edge_time: float = 20.0
    min_edge_time: float = 2.0
    goal_bias: float = 0.2
    nearest_pool: int = 128
    max_iterations: int = 0
    cost: CostSpec | None = cost_field()
    cost_mode: str = field(default="rollout", metadata={"choices": cost_names})
    cost_reduce: str = field(default="mean", metadata={"choices": COST_REDUCTIONS})
    gramian_measure: str = field(default="min_eig", metadata={"choices": GRAMIAN_MEASURES})
    sample_runs: int = 20
    to_go_step: float = 2.0

    def __post_init__(self) -> None:
        if isinstance(self.cost, Mapping):  # e.g. TreeParams(cost={"mode": "gramian"})
            table = Table(dict(self.cost), type(self).__name__, "cost")
            object.__setattr__(self, "cost", read_cost_table(table))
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
        if self.nearest_pool < 1:
            raise ValueError(f"expected nearest_pool ≥ 1, got {self.nearest_pool}")
        if self.max_iterations < 0:
            raise ValueError(f"expected max_iterations ≥ 0, got {self.max_iterations}")
        if self.cost_mode not in cost_names():
            raise ValueError(f"expected cost_mode in {cost_names()}, got {self.cost_mode!r}")
        flat = self._flat_cost_values()
        if self.cost is not None:
            if flat or self.cost_mode != "rollout":
                keys = ", ".join(sorted(flat) + ["cost_mode"] * (self.cost_mode != "rollout"))
                raise ValueError(f"the cost is set twice: by {keys} and by the cost table")
            return
        # The flat keys are checked by every built-in cost that has them, as they always were.
        for name in cost_names(plugins=False):
            self._flat_params(name, flat)

    def _flat_cost_values(self) -> dict[str, Any]:
        """The flat cost keys that differ from their defaults, by cost parameter name."""
        defaults = {f.name: f.default for f in fields(TreeParams)}
        return {
            param: getattr(self, key)
            for key, param in FLAT_COST_KEYS.items()
            if getattr(self, key) != defaults[key]
        }

    @staticmethod
    def _flat_params(mode: str, flat: dict[str, Any]) -> Any:
        """The ``Params`` of cost ``mode`` from the flat values it has."""
        params = cost_class(mode).Params
        names = {f.name for f in dataclasses.fields(params)}
        return params(**{k: v for k, v in flat.items() if k in names})

    def cost_spec(self) -> CostSpec:
        """The cost these parameters choose: the ``cost`` table, else the flat keys."""
        if self.cost is not None:
            return self.cost
        return CostSpec(self.cost_mode, self._flat_params(self.cost_mode, self._flat_cost_values()))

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

    def fit_scenario(self, scenario: Scenario, given: Collection[str]) -> TreeParams:
        """These parameters with ``edge_time`` cut to the horizon unless the table gives it.

        The default (20 s) is longer than a short scenario's whole flight; a value
        the table gives is checked by :meth:`check_scenario` instead.
        """
        h = scenario.horizon
        if "edge_time" in given or self.edge_time <= h or self.min_edge_time > h:
            return self
        return dataclasses.replace(self, edge_time=h)

    @classmethod
    def from_scenario(cls, scenario: Scenario, planner: str) -> TreeParams:
        """Defaults overridden by ``[planners.<planner>]``; bad keys name the table."""
        return scenario_params(cls, scenario, planner)


@dataclass(frozen=True)
class CostRRTParams(TreeParams):
    """``[planners.rrt-cost]``: the shared keys and how candidates are drawn.

    Attributes
    ----------
    candidates : int
        Candidates per iteration (thesis: 10).
    spread : float
        Half-angle about the line to the goal of the candidates drawn around the
        newest vertex [rad].
    slack_share : float
        How fast candidates may spend the slack before the deadline; one edge of
        length r may use ``slack_share × r / remaining`` of it.
    """

    candidates: int = 10
    spread: float = 1.2
    slack_share: float = 8.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.candidates < 1:
            raise ValueError(f"expected candidates ≥ 1, got {self.candidates}")


@dataclass(frozen=True)
class IterativeParams(TreeParams):
    """``[planners.rrt-iterative]``: the shared keys, the followers' candidates and radius.

    Attributes
    ----------
    candidates : int
        Follower candidates per iteration (thesis: 10).
    epsilon : float
        Radius around the leader's new vertex for the followers [m].
    """

    candidates: int = 10
    epsilon: float = 300.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.candidates < 1:
            raise ValueError(f"expected candidates ≥ 1, got {self.candidates}")
        if self.epsilon <= 0:
            raise ValueError(f"expected epsilon > 0, got {self.epsilon}")
