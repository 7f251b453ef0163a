"""What a cost is, its incremental form for the tree, and the registry of costs by name.

A cost is one objective over a trajectory, lower is better:
:meth:`Cost.evaluate` rates a whole plan, and every user of a cost calls it:
the tree planners' reported score, the refiner (:mod:`planner.refine`),
``trajopt`` and the tests that hold the tree to it.  Where a planner needs it, a
cost also has the **incremental form** the tree grows with
(:class:`Incremental`): it rates candidate edges and goal-reaching branches, and
rolls out the EKF covariance along each edge, so that every plan reports its
predicted final error whatever it was chosen by.  An incremental cost may carry
a statistic along each branch (the Gramian cost carries the observability
Gramian): the tree stores whatever :meth:`Incremental.root_state` and
:meth:`Incremental.edge_state` return, and hands it back when scoring.  The goal
score of a branch is :meth:`Cost.evaluate` of its trajectory (the tests hold
the two to 1e-9).

Each cost declares its parameters as a frozen dataclass (``Params``), read from
a planner's nested ``[planners.<name>.cost]`` table, whose ``mode`` names the
cost (:func:`read_cost_table`).  Costs register under a name
(``@register_cost``) or, from another installed package, through the
``coopnav.costs`` entry points; :func:`make_cost` builds one by name.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar, runtime_checkable

import numpy as np

from planner.problem.scenario import Scenario
from planner.problem.tables import Table

if TYPE_CHECKING:
    from planner.problem.trajectory import Trajectory

#: The entry-point group of cost plug-ins.
PLUGIN_GROUP = "coopnav.costs"
#: The cost of a table that names none.
DEFAULT_COST = "rollout"


@dataclass
class Candidates:
    """Candidate edges as a cost sees them, batched over candidates ``c``.

    Attributes
    ----------
    positions : ndarray, shape (c, M+1, N, 2)
        Samples every ``dt`` [m]; past ``steps`` they repeat the last one.
    moving : ndarray of bool, shape (c, M, N)
        Vehicle under way during each step.
    steps : ndarray of int, shape (c,)
        Number of steps of each edge.
    cov : ndarray, shape (c, 3N, 3N)
        Covariance at the edge's end.
    arrived : ndarray of bool, shape (c, N)
        Arrived by the edge's end.
    arrival_var : ndarray, shape (c, N)
        Position variance at arrival [m²] (NaN where not arrived).
    arrival_local : ndarray of int, shape (c, N)
        Sample index of an arrival within this edge (−1 if none).
    parent_cov : ndarray, shape (c, 3N, 3N)
        Covariance at the edge's first sample.
    parent_arrived : ndarray of bool, shape (c, N)
        Arrived before the edge.
    cost_state : ndarray or None
        The cost's statistic at each edge's end (:meth:`Cost.edge_state`).
    """

    positions: np.ndarray
    moving: np.ndarray
    steps: np.ndarray
    cov: np.ndarray
    arrived: np.ndarray
    arrival_var: np.ndarray
    arrival_local: np.ndarray
    parent_cov: np.ndarray
    parent_arrived: np.ndarray
    cost_state: np.ndarray | None

    def __len__(self) -> int:
        return len(self.steps)

    @property
    def goal(self) -> np.ndarray:
        """Edges ending at a goal node (every vehicle arrived)."""
        return self.arrived.all(axis=-1)

    def end_positions(self) -> np.ndarray:
        """Positions at the edge ends, shape (c, N, 2) [m]."""
        return self.positions[np.arange(len(self)), self.steps]


class Cost(Protocol):
    """One objective over a trajectory, lower is better.

    Attributes
    ----------
    name : str
        Registry name (the ``mode`` of a ``[planners.<name>.cost]`` table).
    unit : str
        Printed after a score in progress messages.
    result_key : str or None
        ``plan_info`` key of the returned plan's score, if it is not the
        predicted error itself (``"gramian_cost"``).
    Params : dataclass type
        Its parameters (every field with a default), the keys of its table.
    """

    name: ClassVar[str]
    unit: ClassVar[str]
    result_key: ClassVar[str | None]
    Params: ClassVar[type]

    @classmethod
    def from_params(cls, scenario: Scenario, params: Any) -> Cost:
        """The cost for ``scenario`` with ``params`` (a ``Params`` instance)."""
        ...

    def evaluate(self, trajectory: Trajectory) -> float:
        """The cost of a whole plan of the cost's scenario (lower is better)."""
        ...


@runtime_checkable
class Incremental(Protocol):
    """The incremental form of a cost, what the tree planners grow with (optional)."""

    def with_goals(self, goals: np.ndarray, tolerance: float) -> Incremental:
        """The same cost aiming its continuation at ``goals`` (N, 2) within ``tolerance`` [m]."""
        ...

    def edge_rollout(self, P0: np.ndarray, positions: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """EKF covariance at every edge sample ``(c, M+1, 3N, 3N)`` from ``P0`` (c, 3N, 3N)."""
        ...

    def root_state(self, positions: np.ndarray) -> np.ndarray | None:
        """The statistic at the root, positions ``(N, 2)`` (``None``: the cost carries none)."""
        ...

    def edge_state(
        self, parent_state: np.ndarray | None, positions: np.ndarray, steps: np.ndarray
    ) -> np.ndarray | None:
        """The statistic at the edge ends, from the parents' and the edge samples."""
        ...

    def candidate_scores(
        self, candidates: Candidates, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Cost of each candidate, flown straight on to the goals when not arrived, (c,)."""
        ...

    def goal_scores(self, arrival_var: np.ndarray, state: np.ndarray | None) -> np.ndarray:
        """Cost of goal branches from their arrival variances ``(g, N)`` and statistics, (g,).

        Equals :meth:`Cost.evaluate` of each branch's trajectory.
        """
        ...


#: ``cost_reduce``: how the vehicles' predicted final RMSEs make the team's one score.
REDUCTIONS: dict[str, Callable[..., np.ndarray]] = {"mean": np.mean, "max": np.max}
#: The names of :data:`REDUCTIONS`, in order (the default first).
COST_REDUCTIONS = tuple(REDUCTIONS)


def team_rmse(final_var: np.ndarray, reduce: str = "mean") -> np.ndarray:
    """The team's predicted final error [m]: ``reduce`` over vehicles of ``√var``, (..., N) → (...).

    ``"mean"``: ``(1/N) Σ_i √var_i``; ``"max"``: ``max_i √var_i`` (the worst vehicle).

    Raises
    ------
    ValueError
        For a ``reduce`` not in :data:`COST_REDUCTIONS`.
    """
    if reduce not in REDUCTIONS:
        raise ValueError(f"expected cost_reduce in {COST_REDUCTIONS}, got {reduce!r}")
    return REDUCTIONS[reduce](np.sqrt(final_var), axis=-1)


# ---------------------------------------------------------------------- registry
C = TypeVar("C")
_COSTS: dict[str, Any] = {}
#: Cost plug-ins, loaded at the first question about the names (``None``: not yet).
_PLUGINS: dict[str, Any] | None = None


def register_cost(name: str) -> Callable[[type[C]], type[C]]:
    """Class decorator: register a cost class under ``name``.

    The class declares ``Params`` and is built by ``cls.from_params(scenario,
    params)``; an optional static ``prepare()`` runs before the planning clock
    (:func:`prepare_cost`).
    """

    def deco(cls: type[C]) -> type[C]:
        if name in _COSTS:
            raise ValueError(f"cost {name!r} registered twice")
        cls.name = name
        _COSTS[name] = cls
        return cls

    return deco


def _plugins() -> dict[str, Any]:
    global _PLUGINS
    if _PLUGINS is None:
        from estimation.plugins import PluginError, discover

        found = discover(PLUGIN_GROUP, reserved=_COSTS)
        for name, cls in found.items():
            if not (
                isinstance(cls, type) and hasattr(cls, "from_params") and hasattr(cls, "evaluate")
            ):
                raise PluginError(
                    f"{PLUGIN_GROUP} entry point {name!r}: expected a cost class with "
                    f"from_params and evaluate, got {cls!r}"
                )
            cls.name = name
        _PLUGINS = found
    return _PLUGINS


def _costs() -> dict[str, Any]:
    """Every cost class by name: the built-in ones, then the plug-ins."""
    return {**_COSTS, **_plugins()}


def cost_names(plugins: bool = True) -> tuple[str, ...]:
    """Registered cost names: the built-in ones in registration order, then the plug-ins.

    ``plugins=False``: the built-in ones only (without loading any plug-in).
    """
    return tuple(_costs() if plugins else _COSTS)


def cost_class(name: str) -> Any:
    """The class registered under ``name``.

    Raises
    ------
    ValueError
        For an unknown name, listing the known ones.
    """
    costs = _costs()
    if name not in costs:
        raise ValueError(f"expected cost mode in {tuple(costs)}, got {name!r}")
    return costs[name]


def make_cost(name: str, scenario: Scenario, params: Any = None) -> Cost:
    """The cost registered under ``name`` for ``scenario``.

    Parameters
    ----------
    name : str
    scenario : Scenario
    params : the cost's ``Params``, a mapping of its keys, or None (its defaults)

    Raises
    ------
    ValueError
        For an unknown name (listing the known ones) or parameters the cost
        rejects (a :class:`~planner.problem.tables.ScenarioError` naming the key
        for a mapping).
    """
    cls = cost_class(name)
    if params is None or isinstance(params, Mapping):
        from planner.problem.params import read_params

        params = read_params(cls.Params, dict(params or {}), f"cost {name}")
    return cls.from_params(scenario, params)


def prepare_cost(name: str, filter_name: str) -> None:
    """One-time work the cost ``name`` needs before any planning clock starts.

    The covariance rollout of the filter ``filter_name`` (the scenario's
    ``[filter] kind``), which every cost uses, is compiled or loaded here; a cost
    class may define ``prepare(filter_name)`` (a static method) for more: the
    sampled cost compiles or loads that filter's numba Monte Carlo kernel there,
    which on a fresh install takes minutes that would otherwise be charged to the
    first search.  An unknown name is left for :func:`make_cost` to report.
    """
    from estimation.rollout import warm_up

    warm_up(filter_name)  # every cost rolls out the covariance on the compiled kernel
    prepare = getattr(_costs().get(name), "prepare", None)
    if prepare is not None:
        prepare(filter_name)


# ---------------------------------------------------------------------- the cost table
@dataclass(frozen=True)
class CostSpec:
    """A cost chosen by a table: its registered name and its parameters.

    Attributes
    ----------
    mode : str
        A registered cost (:func:`cost_names`).
    params : dataclass
        That cost's ``Params``.
    """

    mode: str = DEFAULT_COST
    params: Any = None

    def build(self, scenario: Scenario) -> Cost:
        """The cost for ``scenario``."""
        return make_cost(self.mode, scenario, self.params)

    def prepare(self, scenario: Scenario) -> None:
        """The cost's one-time work for ``scenario``'s filter before a planning clock.

        (:func:`prepare_cost`.)
        """
        prepare_cost(self.mode, scenario.filter_kind)


def read_cost_table(table: Table) -> CostSpec:
    """The cost a ``[planners.<name>.cost]`` table chooses: ``mode`` plus that cost's keys.

    Raises
    ------
    ScenarioError
        One line naming the key: an unknown ``mode`` (listing the costs), a key
        the cost does not have (listing its keys) or a value it rejects.
    """
    from planner.problem.params import parameter_names, read_params

    mode = table.string("mode", DEFAULT_COST)
    try:
        cls = cost_class(mode)
    except ValueError:
        raise table.fail(
            "mode", f"expected one of {', '.join(map(repr, cost_names()))}, got {mode!r}"
        ) from None
    keys = {k: v for k, v in table.data.items() if k != "mode"}
    Table.of(keys, table.source, table.path, parameter_names(cls.Params))
    return CostSpec(mode, read_params(cls.Params, Table(keys, table.source, table.path)))


def cost_field() -> Any:
    """A planner parameters' field ``cost``: its nested ``[planners.<name>.cost]`` table.

    The value is a :class:`CostSpec`, or ``None`` when the scenario has no such table.
    """
    return dataclasses.field(default=None, metadata={"table": read_cost_table})
