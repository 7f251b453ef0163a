"""Plan, then refine: one call on one clock, the default pipeline of ``plan.py``.

``plan(name, scenario, seed=…, time_limit=…, refine=True)`` runs the registered
planner ``name`` for :data:`SEARCH_SHARE` of ``time_limit`` (searching on with the
rest if that finds no plan), then refines
its plan, for the anytime tree planners its next-best goal branches
(``PlanResult.candidates``), and the :data:`EXTRA_STARTS` families, with
:func:`planner.refine.refine_many` for the rest of the budget, so the whole call
stays within ``time_limit``; ``info["refine"]["start_planner"]`` says which plan
the best refinement started from.  A planner that
returns early (a family, ``rrt`` at its first solution) leaves the refiner more.
The refined plan is never worse than the planner's by the predicted final error.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from planner import registry
from planner.problem.scenario import Scenario
from planner.refine import (
    RefineParams,
    plan_problems,
    plan_variance,
    planner_reduce,
    prepare,
    refine_many,
)
from planner.registry import PlanResult, checked_result

#: Share of the time limit the search takes before refinement [fraction] (measured on the
#: thesis preset at 5 s, 5 seeds: median 10.06 m at 0.2 against 10.25 m at 0.4).
SEARCH_SHARE = 0.2
#: Families refined besides the planner's plans: the straight lines are the shortest
#: plan, the one with the most slack for the refiner to bend (measured: refined from
#: straight lines, the thesis preset reaches 10.2-10.3 m in 5 s on every seed).
EXTRA_STARTS = ("straight",)
#: Time kept back at the end for building the result [s] (at most 5% of the limit).
RESERVE = 0.05


def plan(
    name: str,
    scenario: Scenario,
    *,
    seed: int,
    time_limit: float,
    refine: bool = True,
    progress: Callable[[float, str], None] | None = None,
    params: RefineParams | None = None,
) -> PlanResult:
    """Plan with ``name`` and, with ``refine``, refine within the same ``time_limit`` [s].

    Returns the planner's :class:`PlanResult` when ``refine`` is off or it found no
    plan; otherwise a result whose trajectory is the refined plan (named
    ``<planner>+refine``), ``planning_time_s`` the whole call, and ``info`` the
    planner's extras plus ``refine`` (costs before and after [m], iterations,
    rollouts, seconds, plans refined) and the refined ``predicted_cost`` and
    ``predicted_final_rmse``.  ``params`` tunes the refinement (e.g. ``max_iterations``
    bounds its work whatever the clock).

    Raises
    ------
    KeyError
        Unknown planner.
    planner.registry.PlanningError
        The planner's own errors (bad parameters, unreachable goals).
    """
    entry = registry.entry(name)
    if not refine:
        return entry.plan(scenario, seed=seed, time_limit=time_limit, progress=progress)
    reduce = planner_reduce(name, scenario)
    prepare()
    t0 = time.perf_counter()

    def search_progress(fraction: float, message: str) -> None:
        if progress is not None:
            progress(SEARCH_SHARE * fraction, message)

    result = entry.plan(
        scenario, seed=seed, time_limit=SEARCH_SHARE * time_limit, progress=search_progress
    )
    left = time_limit - (time.perf_counter() - t0)
    if not result.solved and left > 0:
        # No plan in the search's share: search again, same seed, with all that is left
        # (the tree replays its first iterations and goes on, as one longer search would;
        # an anytime planner then uses it all, and the plan is returned unrefined).
        result = entry.plan(scenario, seed=seed, time_limit=left, progress=search_progress)
    if not result.solved or result.trajectory is None:
        result.planning_time_s = time.perf_counter() - t0
        return result
    remaining = time_limit - (time.perf_counter() - t0) - min(RESERVE, 0.05 * time_limit)
    if remaining <= 0:
        result.planning_time_s = time.perf_counter() - t0  # the whole call, retry included
        return result
    plans = [result.trajectory, *result.candidates, *_extra_starts(name, scenario, seed)]
    plans = [p for p in plans if not plan_problems(p, scenario)]  # refine takes valid plans
    if not plans:
        result.planning_time_s = time.perf_counter() - t0
        return result
    started = time.perf_counter()

    def refine_progress(message: str) -> None:
        if progress is not None:
            done = (time.perf_counter() - started) / remaining
            progress(SEARCH_SHARE + (1 - SEARCH_SHARE) * min(done, 1.0), message)

    refined = refine_many(plans, scenario, remaining, params, reduce, refine_progress, seed)
    start = next(i for i, p in enumerate(plans) if refined.start is p)
    rmse = np.sqrt(plan_variance(refined.trajectory, scenario))
    info = {k: v for k, v in result.info.items() if k != "path"}
    info["refine"] = {
        "initial_cost": refined.initial_cost,
        "cost": refined.cost,
        "iterations": refined.iterations,
        "rollouts": refined.rollouts,
        "time_s": refined.time_s,
        "plans": len(plans),
        # which plan the best refinement started from: 0 the planner's, then its
        # next-best branches, then the extra starts (EXTRA_STARTS), the valid ones
        "start": start,
        "start_planner": plans[start].planner,
    }
    info["predicted_cost"] = refined.cost
    info["predicted_final_rmse"] = rmse.tolist()
    # named for the pipeline, whichever start it grew from
    out = dataclasses.replace(refined.trajectory, planner=f"{name}+refine")
    return checked_result(out, scenario, time.perf_counter() - t0, info)


def _extra_starts(name: str, scenario: Scenario, seed: int) -> list:
    """The :data:`EXTRA_STARTS` families' plans (other than ``name``) that are valid plans."""
    out = []
    for family in EXTRA_STARTS:
        if family == name:
            continue
        try:
            r = registry.get(family)(scenario, seed=seed, time_limit=1.0)
        except registry.PlanningError:  # e.g. straight lines through an obstacle
            continue
        if r.solved and r.trajectory is not None:
            out.append(r.trajectory)
    return out
