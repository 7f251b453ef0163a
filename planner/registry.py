"""Planner name → planning function: the single source for CLI choices and benchmarks.

Every planner, whether a hand-designed family, one of our RRT variants or one of
OMPL's own planners, is called the same way::

    result = plan(scenario, seed=1, time_limit=5.0, progress=None)

and returns a :class:`PlanResult` whose ``trajectory`` feeds the evaluator.

The registry imports nothing above it.  Planners register themselves when their
module is imported (:func:`register`); the package that owns the built-in ones
(:mod:`planner`, the public API) hands the registry a loader that imports them
(:func:`set_loader`), and planners of other installed packages arrive through
the ``coopnav.planners`` entry points (:func:`estimation.plugins.discover`),
each an :class:`Entry`.  Module-level imports are the standard library only, so
that ``import planner`` stays light.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from planner.problem.scenario import Scenario
    from planner.problem.trajectory import Trajectory

#: The entry-point group of planner plug-ins.
PLUGIN_GROUP = "coopnav.planners"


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
        predicted cost); ``reason``, one line, when a planner without a plan can say
        why (e.g. its time limit ended before a family's paths were built).
    candidates : list of Trajectory
        Other goal-reaching plans the planner found, best first (the anytime tree
        planners' next-best branches; empty for the others), e.g. for
        :func:`planner.refine.refine_many`.  Not written to any output.
    """

    trajectory: Trajectory | None
    solved: bool
    planning_time_s: float
    info: dict[str, Any] = field(default_factory=dict)
    candidates: list[Trajectory] = field(default_factory=list)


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


def checked_result(
    trajectory: Trajectory | None, scenario: Scenario, elapsed: float, info: dict
) -> PlanResult:
    """PlanResult for a trajectory: solved only if it is valid and meets the deadline.

    A rejected trajectory is kept, and ``info["violations"]`` lists every reason
    (:meth:`~planner.problem.trajectory.Trajectory.violations`, then the deadline
    miss in seconds), so that callers can say what was wrong.
    """
    solved = trajectory is not None
    if trajectory is not None:
        problems = trajectory.violations(scenario)
        if not trajectory.deadline_met(scenario):
            late = max(trajectory.arrival_time)
            problems.append(
                f"arrives at {late:.1f} s, {late - scenario.horizon:.1f} s after the "
                f"{scenario.horizon:g} s horizon"
            )
        if problems:
            info["violations"] = problems
            solved = False
    return PlanResult(trajectory=trajectory, solved=solved, planning_time_s=elapsed, info=info)


def plan_params(cls: type, scenario: Scenario, name: str) -> Any:
    """``[planners.<name>]`` of ``scenario`` read as ``cls``, inside a plan function.

    Raises
    ------
    PlanningError
        With the reader's one-line message (the CLI reports it with exit code 2).
    """
    from planner.problem.params import scenario_params
    from planner.problem.scenario import ScenarioError

    try:
        return scenario_params(cls, scenario, name)
    except ScenarioError as exc:
        raise PlanningError(str(exc)) from None


#: Time kept back from the search for path extraction and checks [s] (at most 20% of the limit).
EXTRACTION_RESERVE = 0.1


def search_budget(time_limit: float, started: float, reserve: float = EXTRACTION_RESERVE) -> float:
    """Seconds the search may take so that the whole ``plan`` call fits in ``time_limit``.

    The setup already spent since ``started`` (a ``time.perf_counter()`` value) and
    a reserve of ``min(reserve, 0.3 × time_limit)`` [s] for extracting and checking the
    path are taken off; at least 1 ms is left for the search.
    """
    used = time.perf_counter() - started
    return max(time_limit - used - min(reserve, 0.3 * time_limit), 1e-3)


@dataclass(frozen=True)
class Entry:
    """One registered planner.

    Attributes
    ----------
    name : str
        CLI name, also the scenario's ``[planners.<name>]`` table.
    description : str
        One line for ``--help``.
    plan : PlanFunction
        ``plan(scenario, *, seed, time_limit, progress) -> PlanResult``.
    params : dataclass type or None
        The parameters its ``[planners.<name>]`` table may set (``None``: none).
    factory : callable or None
        ``factory(problem, seed, params) -> ob.Planner`` for planners that are OMPL
        planners (tree planners and OMPL baselines); ``None`` for the families.
    spatial : bool
        It plans teams with airplanes (3-D positions), not only unicycle teams.
    """

    name: str
    description: str
    plan: PlanFunction
    params: type | None = None
    factory: Callable[..., Any] | None = None
    spatial: bool = False

    def read_params(self, scenario: Scenario) -> Any:
        """The planner's parameters from ``[planners.<name>]`` (``None`` if it has none).

        Raises
        ------
        ScenarioError
            A key it does not have, or a bad value.
        """
        from planner.problem.params import scenario_params

        return scenario_params(self.params, scenario, self.name)


_REGISTRY: dict[str, Entry] = {}
#: Imports the built-in planners and returns their modules in CLI order (:func:`set_loader`).
_LOADER: Callable[[], Sequence[ModuleType]] | None = None
#: Module names of the built-in planners, in CLI order (filled by the first load).
_ORDER: list[str] = []
_PLUGINS_LOADED = False


def register(
    name: str,
    description: str,
    *,
    params: type | None = None,
    factory: Callable[..., Any] | None = None,
    spatial: bool = False,
) -> Callable[[PlanFunction], PlanFunction]:
    """Decorator adding a planning function under ``name`` (see :class:`Entry`)."""

    def deco(fn: PlanFunction) -> PlanFunction:
        _add(Entry(name, description, fn, params, factory, spatial))
        return fn

    return deco


def _add(entry: Entry) -> None:
    if entry.name in _REGISTRY:
        raise ValueError(f"planner {entry.name!r} registered twice")
    _REGISTRY[entry.name] = entry


def set_loader(load: Callable[[], Sequence[ModuleType]]) -> None:
    """Install the function that imports the built-in planners' modules (which register them).

    Called once by the package that owns them (:mod:`planner`) as it is
    imported; ``load()`` returns the modules in CLI order.  It runs at the first
    question about the registered names, so that the estimation-only paths never
    import OMPL; a module that fails to import is an error, not a planner
    silently missing from the CLI.
    """
    global _LOADER
    _LOADER = load


def _load_all() -> None:
    global _PLUGINS_LOADED
    if _LOADER is not None and not _ORDER:
        _ORDER.extend(module.__name__ for module in _LOADER())
    if not _PLUGINS_LOADED:
        from estimation.plugins import PluginError, discover

        builtin = set(_REGISTRY)
        for name, found in discover(PLUGIN_GROUP, reserved=builtin).items():
            if isinstance(found, Entry) and found.name == name:
                _add(found)
            elif name not in _REGISTRY or _REGISTRY[name].plan is not found:
                # (a plan function that its module registered under ``name`` is fine too)
                raise PluginError(
                    f"{PLUGIN_GROUP} entry point {name!r}: expected a planner.registry.Entry "
                    f"named {name!r} or a function registered under it, got {found!r}"
                )
        _PLUGINS_LOADED = True


def _module_rank(entry: Entry) -> int:
    """Position in the loader's modules of the module (or package) that registered ``entry``."""
    module = entry.plan.__module__
    for rank, name in enumerate(_ORDER):
        if module == name or module.startswith(name + "."):
            return rank
    return len(_ORDER)


def names() -> list[str]:
    """All registered planner names: by the loader's modules, then in registration order.

    Plug-ins come last.  The order does not depend on which planner module a
    program imported first.
    """
    _load_all()
    return sorted(_REGISTRY, key=lambda name: _module_rank(_REGISTRY[name]))


def get(name: str) -> PlanFunction:
    """The planning function registered under ``name``.

    Raises
    ------
    KeyError
        With the list of known planners.
    """
    return entry(name).plan


def entry(name: str) -> Entry:
    """The :class:`Entry` registered under ``name``.

    Raises
    ------
    KeyError
        With the list of known planners.
    """
    _load_all()
    if name not in _REGISTRY:
        raise KeyError(f"unknown planner {name!r} (known: {', '.join(names())})")
    return _REGISTRY[name]


def check_tables(scenario: Scenario, planner: str | Sequence[str] | None = None) -> None:
    """The planners can plan the team, and every ``[planners.<name>]`` table reads.

    A team with an airplane needs a planner that plans in 3-D (``Entry.spatial``:
    the families, the tree planners, the OMPL baselines): ``planner`` when given
    (a name, or the names a benchmark or a sweep runs), otherwise every planner.
    Every ``[planners.<name>]`` table names a registered planner and reads with
    its params.

    A table of a planner without parameters (``Entry.params`` is ``None``) must be
    empty.  Call it right after loading a scenario, before planning, so that a
    misspelt table or key is reported before any work is done.

    Raises
    ------
    ScenarioError
        One line naming the file and the table (with the known planners) or the key.
    """
    from planner.problem.scenario import ScenarioError

    known = names()
    if planner is None or isinstance(planner, str):
        asked = [planner]
    else:
        asked = [p for p in planner if p in _REGISTRY]
    for name in asked:
        entry_ = _REGISTRY.get(name) if name is not None else None
        for i, v in enumerate(scenario.vehicles):
            if v.model != "unicycle" and (entry_ is None or not entry_.spatial):
                spatial = ", ".join(n for n in known if _REGISTRY[n].spatial)
                who = f"planner {name!r} plans" if entry_ is not None else "the planners plan"
                raise ScenarioError(
                    f"{scenario.source}: vehicles[{i}].model: {who} unicycle teams only so far, "
                    f"got {v.model!r}; these plan airplanes: {spatial} (see the docs page "
                    "'Air vehicles in 3-D')"
                )
    for name in scenario.planners:
        if name not in _REGISTRY:
            raise ScenarioError(
                f"{scenario.source}: planners.{name}: unknown planner (known: {', '.join(known)})"
            )
        _REGISTRY[name].read_params(scenario)


def default_planner() -> str:
    """The best planner available: ``rrt-cost`` once registered, else ``sine-diff``."""
    return "rrt-cost" if "rrt-cost" in names() else "sine-diff"
