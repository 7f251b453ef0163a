"""Plan, then refine: one call on one clock, the default pipeline of ``plan.py``.

``plan(name, scenario, seed=…, time_limit=…, refine=True)`` runs

1. the :data:`EXTRA_STARTS` families, keeping those that are valid plans;
2. the registered planner ``name``: for its share of ``time_limit``
   (:data:`SEARCH_SHARE`), or until its first plan if that comes later, but never
   into the last :data:`MIN_REFINE_SHARE` of the budget while a family is there to
   refine (a tree planner grows the same tree on, ``until_first``; another planner
   is called again with the time left);
3. :func:`planner.refine.refine_many` on the planner's plan, for the anytime tree
   planners its next-best goal branches (``PlanResult.candidates``), and the valid
   families, for the rest of the budget, so that the whole call stays within
   ``time_limit``.

The result is labelled ``<planner>+refine`` only if a refinement ran; its
``info["refine"]["start_planner"]`` says which plan the best refinement started
from (a family when the search found nothing).  When nothing was refined, the
planner's own result comes back under its own name with
``info["refine"] = {"skipped": <why>}``.  The refined plan is never worse than the
planner's by the predicted final error.
"""

from __future__ import annotations

import dataclasses
import inspect
import time
from collections.abc import Callable

import numpy as np

from planner import registry
from planner.problem.scenario import Scenario
from planner.problem.trajectory import extraction_time
from planner.refine import (
    RefineParams,
    plan_cost,
    plan_problems,
    plan_variance,
    planner_reduce,
    prepare,
    refine_many,
)
from planner.refine.starts import MIN_BUDGET, pass_plans
from planner.registry import PlanResult, checked_result

#: Share of the time limit the search takes before refinement [fraction] (measured on
#: the thesis preset at 5 s, 5 seeds: median 10.06 m at 0.2 against 10.25 m at 0.4).
#: The same for every team: on team_chain and team_beacon (10 s, seeds 1-3) a
#: spread-pass start won on every seed, and the share grown with the team (0.4 and
#: 0.3) left the pass starts' search and the refiner less (team_chain median 5.96 m
#: against 5.90 m at 0.2).
SEARCH_SHARE = 0.2
#: Share of the time limit the search never takes while a family is there to refine
#: [fraction]: a late first plan still leaves the refiner this much.
MIN_REFINE_SHARE = 0.3
#: Families refined besides the planner's plans: the straight lines are the shortest
#: plan, the one with the most slack for the refiner to bend (measured: refined from
#: straight lines, the thesis preset reaches 10.2-10.3 m in 5 s on every seed).
EXTRA_STARTS = ("straight",)
#: Spread-converge-pass plans refined besides them, the best of a grid of shapes
#: (:func:`planner.refine.starts.pass_starts`; measured in docs/results/refinement.md).
PASS_STARTS = 1
#: Spread-converge-pass shapes that only touch obstacles, refined besides them with the
#: shaping's clearance penalty pushing them out (:func:`planner.refine.refine_many`'s
#: ``broken``; ``trajopt`` refines three).  None in the pipeline: on obstacles.toml (1 of
#: the 80 grid shapes valid) a repaired shape reaches 9.21 m in 40 iterations, but at
#: 10 s on a loaded machine their shares cost the other starts more than they gave
#: (median of seeds 1, 3, 4: 10.12 m with two, 9.88 m without).
PASS_BROKEN = 0
#: Rounds of the pass starts' per-vehicle search, at most (the deadline ends it first;
#: :func:`planner.refine.starts.pass_plans`), for a team of more than
#: :data:`VEHICLE_SEARCH_MIN` vehicles.
VEHICLE_ROUNDS = 40
#: Teams of at most this many vehicles in open space take no per-vehicle search: a
#: pair has one pass, which the shape search already places; obstacles make each
#: vehicle's detour its own.  Measured (seeds 1-10, load 1-2, median predicted): on
#: the thesis pair the search cost 9.47 -> 9.53 m at 5 s and 9.51 -> 9.55 m at 2 s;
#: around obstacles at 10 s it gave 9.12-9.15 -> 9.09 m.
VEHICLE_SEARCH_MIN = 2
#: Share of the time limit after which the pass starts' searches take no new round
#: [fraction].  Measured at 10 s (seeds 1-3, load 3-4): 0.3 against 0.5, team_chain
#: 6.34 -> 5.90 m, team_beacon 2.71 -> 2.59 m, obstacles 9.17 -> 9.12 m, thesis at 2 s
#: 9.70 -> 9.61 m; thesis at 5 s 9.56 against 9.57 m, limited_range 9.55 against 9.51 m.
PASS_SHARE = 0.5
#: Time kept back at the end for building the result [s] (at most 5% of the limit).
RESERVE = 0.05


def refined(result: PlanResult) -> bool:
    """``result`` is a refined plan of :func:`plan` (not the planner's own, not skipped)."""
    info = result.info.get("refine")
    return result.solved and isinstance(info, dict) and "skipped" not in info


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

    Returns the planner's :class:`PlanResult` when ``refine`` is off; otherwise, if a
    refinement ran, a result whose trajectory is the refined plan (named
    ``<planner>+refine``), ``planning_time_s`` the whole call, and ``info`` the
    planner's extras plus ``refine`` (costs before and after [m], iterations,
    rollouts, seconds, plans refined, the start it grew from, whether the search
    found a plan) and the refined ``predicted_cost`` and ``predicted_final_rmse``;
    if none could run, the planner's result with ``info["refine"]["skipped"]`` (or,
    if the search found no plan but a start is valid, the start of least predicted
    error, under its own name).
    ``params`` tunes the refinement (e.g. ``max_iterations`` bounds its work
    whatever the clock).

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
    prepare(scenario.filter_kind)
    extraction_time(scenario)  # measured once, before the clock (a tree search keeps it back)
    t0 = time.perf_counter()
    params = params or RefineParams()
    families, broken = _extra_starts(
        name, scenario, seed, time_limit, t0 + PASS_SHARE * time_limit, params
    )
    share = SEARCH_SHARE
    reserve = min(RESERVE, 0.05 * time_limit)
    # the search may run past its share for a first plan, up to `cap` seconds from t0
    cap = (1 - MIN_REFINE_SHARE) * time_limit if families else time_limit - reserve

    def search_progress(fraction: float, message: str) -> None:
        if progress is not None:
            progress(share * fraction, message)

    result = _search(entry, scenario, seed, share * time_limit, cap, t0, search_progress)
    found = result.solved and result.trajectory is not None
    plans = ([result.trajectory, *result.candidates] if found else []) + families
    plans = [p for p in plans if not plan_problems(p, scenario)]  # refine takes valid plans
    remaining = time_limit - (time.perf_counter() - t0) - reserve
    if not plans or remaining <= 0:
        why = (
            "no valid plan to refine (the search found none and no family is valid)"
            if not plans
            else f"no time left after the search ({time.perf_counter() - t0:.2f} s of "
            f"{time_limit:g} s)"
        )
        if plans and not found:  # no time to refine, no plan searched: the best start
            best = min(plans, key=lambda p: plan_cost(p, scenario, reduce))
            result = checked_result(best, scenario, 0.0, dict(result.info))
        result.info["refine"] = {"skipped": why}
        result.planning_time_s = time.perf_counter() - t0  # the whole call
        return result
    started = time.perf_counter()

    def refine_progress(message: str) -> None:
        if progress is not None:
            done = (time.perf_counter() - started) / remaining
            progress(share + (1 - share) * min(done, 1.0), message)

    ref = refine_many(
        plans, scenario, remaining, params, reduce, refine_progress, seed, broken=broken
    )
    plans += broken
    start = next(i for i, p in enumerate(plans) if ref.start is p)
    rmse = np.sqrt(plan_variance(ref.trajectory, scenario))
    info = {k: v for k, v in result.info.items() if k != "path"}
    info["refine"] = {
        "initial_cost": ref.initial_cost,
        "cost": ref.cost,
        "iterations": ref.iterations,
        "rollouts": ref.rollouts,
        "time_s": ref.time_s,
        "plans": len(plans),
        # which plan the best refinement started from: 0 the planner's, then its
        # next-best branches, then the extra starts (EXTRA_STARTS), the valid ones,
        # then the broken pass shapes repaired (PASS_BROKEN)
        "start": start,
        "start_planner": plans[start].planner,
        "search_solved": found,
        "search_time_s": started - t0,
    }
    info["predicted_cost"] = ref.cost
    info["predicted_final_rmse"] = rmse.tolist()
    # named for the pipeline, whichever start it grew from
    out = dataclasses.replace(ref.trajectory, planner=f"{name}+refine")
    return checked_result(out, scenario, time.perf_counter() - t0, info)


def _search(
    entry: registry.Entry,
    scenario: Scenario,
    seed: int,
    share: float,
    cap: float,
    t0: float,
    progress: Callable[[float, str], None],
) -> PlanResult:
    """The planner for ``share`` [s], or on until its first plan, ``cap`` s after ``t0`` at most.

    No search once ``cap`` has passed (the starts took it: the refiner's share is kept).
    """
    left = cap - (time.perf_counter() - t0)
    if left <= 0:
        reason = f"no search: the starts took the budget up to the refiner's share ({cap:g} s)"
        return PlanResult(None, False, 0.0, {"reason": reason})
    if "until_first" in inspect.signature(entry.plan).parameters:  # one tree, grown on
        return entry.plan(
            scenario, seed=seed, time_limit=min(share, left), progress=progress, until_first=left
        )
    result = entry.plan(scenario, seed=seed, time_limit=min(share, left), progress=progress)
    left = cap - (time.perf_counter() - t0)
    if not result.solved and left > 0:
        # no plan in the share: search again, same seed, with what the cap leaves
        result = entry.plan(scenario, seed=seed, time_limit=left, progress=progress)
    return result


def _vehicle_search(scenario: Scenario) -> bool:
    """Whether the pass starts move each vehicle's apex and pass (:data:`VEHICLE_SEARCH_MIN`)."""
    return scenario.n_vehicles > VEHICLE_SEARCH_MIN or bool(scenario.obstacles)


def _extra_starts(
    name: str,
    scenario: Scenario,
    seed: int,
    time_limit: float,
    deadline: float,
    params: RefineParams,
) -> tuple[list, list]:
    """The valid :data:`EXTRA_STARTS` plans and the best spread-converge-pass plans.

    The families other than ``name``, then :data:`PASS_STARTS` plans of
    :func:`planner.refine.starts.pass_plans`, whose pattern search stops at
    ``deadline`` (a ``time.perf_counter()`` time); none below :data:`MIN_BUDGET`.
    Second, up to :data:`PASS_BROKEN` shapes that only touch obstacles, to repair.
    """
    out = []
    for family in EXTRA_STARTS:
        if family == name:
            continue
        try:
            r = registry.get(family)(scenario, seed=seed, time_limit=time_limit)
        except registry.PlanningError:  # e.g. straight lines through an obstacle
            continue
        if r.solved and r.trajectory is not None:
            out.append(r.trajectory)
    if time_limit < MIN_BUDGET:
        return out, []
    valid, broken = pass_plans(
        scenario, PASS_STARTS, deadline, broken=PASS_BROKEN, shaping=params.shaping.at_stage(0),
        vehicle_rounds=VEHICLE_ROUNDS if _vehicle_search(scenario) else 0,
    )  # fmt: skip
    return out + valid, broken
