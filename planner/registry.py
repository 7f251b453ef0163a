"""Planner name → planning function: the single source for CLI choices and benchmarks.

Every planner, whether a hand-designed family, one of our RRT variants or one of
OMPL's own planners, is called the same way::

    result = plan(scenario, seed=1, time_limit=5.0, progress=None)

and returns a :class:`PlanResult` whose ``trajectory`` feeds the evaluator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from planner.scenario import Scenario
from planner.trajectory import Trajectory


class PlanningError(RuntimeError):
    """A planner cannot produce a plan for this scenario (the message says why)."""


@dataclass
class PlanResult:
    """What a planner returns.

    Attributes
    ----------
    trajectory : Trajectory or None
        The plan; ``None`` when no exact solution was found.
    solved : bool
        An exact, deadline-feasible solution was found.
    planning_time_s : float
        Wall-clock planning time [s].
    info : dict
        Planner-specific extras (e.g. ``tree`` edges for the figure, iterations,
        predicted cost).
    """

    trajectory: Trajectory | None
    solved: bool
    planning_time_s: float
    info: dict[str, Any] = field(default_factory=dict)


class PlanFunction(Protocol):
    """Signature shared by every registered planner."""

    def __call__(
        self,
        scenario: Scenario,
        *,
        seed: int,
        time_limit: float,
        progress: Callable[[float, str], None] | None = None,
    ) -> PlanResult:
        """Plan for ``scenario``; ``progress(fraction, message)`` reports long work."""
        ...


_REGISTRY: dict[str, tuple[PlanFunction, str]] = {}
#: Modules whose import registers planners, in CLI order.
_PLANNER_MODULES = ("planner.families", "planner.rrt")


def register(name: str, description: str) -> Callable[[PlanFunction], PlanFunction]:
    """Decorator adding a planning function under ``name``."""

    def deco(fn: PlanFunction) -> PlanFunction:
        if name in _REGISTRY:
            raise ValueError(f"planner {name!r} registered twice")
        _REGISTRY[name] = (fn, description)
        return fn

    return deco


def _load_all() -> None:
    # Importing the planner modules registers them; kept lazy so that the
    # estimation-only paths never import OMPL.
    import importlib
    import importlib.util

    for module in _PLANNER_MODULES:
        if importlib.util.find_spec(module) is not None:
            importlib.import_module(module)


def names() -> list[str]:
    """All registered planner names, in registration order."""
    _load_all()
    return list(_REGISTRY)


def describe() -> dict[str, str]:
    """Planner name → one-line description."""
    _load_all()
    return {k: v[1] for k, v in _REGISTRY.items()}


def get(name: str) -> PlanFunction:
    """The planning function registered under ``name``.

    Raises
    ------
    KeyError
        With the list of known planners.
    """
    _load_all()
    if name not in _REGISTRY:
        raise KeyError(f"unknown planner {name!r} (known: {', '.join(_REGISTRY)})")
    return _REGISTRY[name][0]


def default_planner() -> str:
    """The best planner available: ``rrt-cost`` once registered, else ``sine-diff``."""
    return "rrt-cost" if "rrt-cost" in names() else "sine-diff"
