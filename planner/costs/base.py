"""The cost protocol the tree planners score with, and the registry of costs by name.

A cost rates candidate edges and goal-reaching branches (lower is better).  Every
cost also rolls out the EKF covariance along each edge, so that every plan
reports its predicted final error whatever it was chosen by.  A cost may carry a
statistic along each branch (the Gramian cost carries the observability
Gramian): the tree stores whatever :meth:`Cost.root_state` and
:meth:`Cost.edge_state` return, and hands it back when scoring.

Costs register under a name (``@register_cost``); :func:`make_cost` builds one
from the scenario and the planner's parameters, and :func:`cost_names` gives the
choices of ``TreeParams.cost_mode``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, TypeVar

import numpy as np

from planner.problem.scenario import Scenario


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
    """What the tree asks of a cost.

    Attributes
    ----------
    name : str
        Registry name (``TreeParams.cost_mode``).
    unit : str
        Printed after a score in progress messages.
    result_key : str or None
        ``plan_info`` key of the returned plan's score, if it is not the
        predicted error itself (``"gramian_cost"``).
    """

    name: ClassVar[str]
    unit: ClassVar[str]
    result_key: ClassVar[str | None]

    def with_goals(self, goals: np.ndarray, tolerance: float) -> Cost:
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
        """Cost of goal branches from their arrival variances ``(g, N)`` and statistics, (g,)."""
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


def register_cost(name: str) -> Callable[[type[C]], type[C]]:
    """Class decorator: register a cost class under ``name``.

    The class is built by ``cls.from_params(scenario, params)``, where ``params``
    is the planner's parameters (:class:`~planner.tree.params.TreeParams`); an
    optional static ``prepare()`` runs before the planning clock (:func:`prepare_cost`).
    """

    def deco(cls: type[C]) -> type[C]:
        if name in _COSTS:
            raise ValueError(f"cost {name!r} registered twice")
        cls.name = name
        _COSTS[name] = cls
        return cls

    return deco


def cost_names() -> tuple[str, ...]:
    """Registered cost names, in registration order."""
    return tuple(_COSTS)


def make_cost(name: str, scenario: Scenario, params: Any) -> Cost:
    """The cost registered under ``name`` for ``scenario`` with the planner's ``params``.

    Raises
    ------
    ValueError
        For an unknown name (listing the known ones) or parameters the cost rejects.
    """
    if name not in _COSTS:
        raise ValueError(f"expected cost mode in {cost_names()}, got {name!r}")
    return _COSTS[name].from_params(scenario, params)


def prepare_cost(name: str) -> None:
    """One-time work the cost ``name`` needs before any planning clock starts.

    A cost class may define ``prepare()`` (a static method): the sampled cost
    compiles or loads the numba Monte Carlo kernel there, which on a fresh
    install takes seconds that would otherwise be charged to the first search.
    An unknown name is left for :func:`make_cost` to report.
    """
    prepare = getattr(_COSTS.get(name), "prepare", None)
    if prepare is not None:
        prepare()
