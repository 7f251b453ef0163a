"""Refinement by trajectory optimisation: a plan in, a locally optimised valid plan out.

``refine(trajectory, scenario, time_limit)`` bends the plan by bumps of its
steering controls (the turn rate; an airplane's climb rate too:
:mod:`planner.refine.controls`) to lower a registered cost
(``cost``, by default ``"rollout"``: the predicted final error, the
covariance-rollout cost the tree planners minimise; :mod:`planner.refine.objective`),
by L-BFGS on batched central differences at several bump widths
(:mod:`planner.refine.optimize`), and keeps every constraint: turn-rate limit,
speeds, goal disks, deadline, workspace, obstacles, separation, and the
arrival-and-hold rule.  The result is never worse than the
input by the exact cost, and valid sample by sample
(:meth:`~planner.problem.trajectory.Trajectory.violations` is empty).

:func:`refine_many` shares one budget over several plans (e.g. the goal
branches of an anytime planner): each gets a first share, then the best
continues; time left once they have converged goes to *kicks*: random bumps
on the best plan, refined again, kept when better (basin hopping).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import numpy as np

from planner import registry
from planner.costs import Cost, cost_class, make_cost
from planner.costs.rollout import plan_variance
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory
from planner.refine.controls import SteeringPerturbation, check_knot_times
from planner.refine.optimize import (
    Descent,
    MultiScale,
    Refinement,
    RefineParams,
    Work,
    invalid_input,
    only_obstacles,
    plan_cost,
    plan_problems,
    setup_estimate,
)

__all__ = [
    "Descent",
    "MultiScale",
    "RefineParams",
    "Refinement",
    "TURN_ITERATIONS",
    "first_round_turns",
    "kicked_start",
    "plan_cost",
    "plan_problems",
    "plan_variance",
    "planner_reduce",
    "prepare",
    "rating",
    "refine",
    "refine_many",
]

#: Share of a :func:`refine_many` budget spread over all the plans before the best continues.
FIRST_ROUND_SHARE = 0.5
#: Iterations a plan's turn in the first round must buy besides its descent's setup
#: (:func:`first_round_turns`).
TURN_ITERATIONS = 3
#: Random kicks tried before one is feasible, per kick.
KICK_TRIES = 20


def prepare(filter_name: str = "ekf") -> None:
    """Compile (or load) the refiner's and the planners' kernels for ``filter_name``.

    Call before any planning clock starts: the single and batch covariance rollouts
    of that filter, and the refiner's kinematics.  Once per filter and process (a
    loaded kernel stays loaded): later calls return at once, so that a planner that
    prepares before its clock adds nothing to a call's wall time.
    """
    if filter_name in _PREPARED:
        return
    from estimation import batch_rollout, rollout
    from planner.refine import controls

    rollout.warm_up(filter_name)
    batch_rollout.warm_up(filter_name)
    controls.warm_up()
    _PREPARED.add(filter_name)


#: Filters whose kernels :func:`prepare` has compiled or loaded in this process.
_PREPARED: set[str] = set()


def planner_reduce(name: str, scenario: Scenario) -> str:
    """The ``reduce`` of the registered planner's cost in ``scenario`` (``"mean"`` if none)."""
    entry = registry.entry(name)
    params = registry.plan_params(entry.params, scenario, name) if entry.params else None
    spec = params.cost_spec() if hasattr(params, "cost_spec") else None
    return str(getattr(spec.params, "reduce", "mean")) if spec is not None else "mean"


def rating(cost: str | Cost, scenario: Scenario, reduce: str = "mean") -> Cost:
    """The cost to refine by: ``cost`` itself, or the cost registered under that name.

    A name is built with its defaults and, if the cost has one, ``reduce``.

    Raises
    ------
    ValueError
        An unknown name (listing the costs), or a ``reduce`` other than ``"mean"``
        for a cost that has none.
    """
    if not isinstance(cost, str):
        return cost
    names = {f.name for f in dataclasses.fields(cost_class(cost).Params)}
    if "reduce" in names:
        return make_cost(cost, scenario, {"reduce": reduce})
    if reduce != "mean":
        raise ValueError(f"the {cost!r} cost has no reduce, got reduce={reduce!r}")
    return make_cost(cost, scenario)


def refine(
    trajectory: Trajectory,
    scenario: Scenario,
    time_limit: float,
    params: RefineParams | None = None,
    reduce: str = "mean",
    progress: Callable[[str], None] | None = None,
    seed: int = 1,
    cost: str | Cost = "rollout",
) -> Trajectory:
    """A locally optimised plan, never worse than ``trajectory`` (the refined plan or itself).

    Parameters
    ----------
    trajectory : Trajectory
        A valid plan of ``scenario`` (deadline met, every vehicle in its goal disk).
    scenario : Scenario
    time_limit : float
        Wall-clock budget of the whole call [s].
    params : RefineParams, optional
        Tuning; ``max_iterations`` bounds the whole call's gradient evaluations
        independently of the clock.
    reduce : str
        ``"mean"`` or ``"max"`` of the vehicles' predicted errors (the planners' ``cost_reduce``).
    progress : callable, optional
        ``progress(message)`` after each iteration.
    seed : int
        Seeds the kicks.
    cost : str or Cost
        The cost minimised: a registered name (:func:`planner.costs.cost_names`)
        or a built cost (:func:`rating`); default the predicted final error.

    Raises
    ------
    TrajectoryError
        ``trajectory`` breaks the scenario (one line listing how).
    ValueError
        A non-positive ``time_limit``, bad ``params`` (e.g. knots finer than
        :data:`~planner.refine.controls.MIN_KNOT_STEPS` steps) or an unknown cost.
    """
    return refine_many(
        [trajectory], scenario, time_limit, params, reduce, progress, seed, cost=cost
    ).trajectory


def first_round_turns(best: MultiScale, first_round: float, plans: int) -> int:
    """Plans that get a turn in :func:`refine_many`'s first round of ``first_round`` seconds.

    Each turn must buy the setup and :data:`TURN_ITERATIONS` iterations of a descent
    like the best plan's (``best``, run first: its measured setup and iteration
    times): on a short budget or a slow machine only the best-ranked plans get one,
    rather than every plan a setup and no iteration.  At least one, at most ``plans``.
    """
    d = best.descent
    least = d.setup_s + TURN_ITERATIONS * d.step_s
    if not least > 0:
        return plans
    return int(max(1, min(plans, first_round // least)))


def kicked_start(
    trajectory: Trajectory,
    scenario: Scenario,
    params: RefineParams,
    rng: np.random.Generator,
    size: float | None = None,
    deadline: float = np.inf,
) -> np.ndarray | None:
    """Random coarse-scale bump coefficients [m] that keep ``trajectory`` feasible (or ``None``).

    Draws ``N(0, size²)`` per bump at the coarsest knot spacing, halving the size
    after each infeasible draw, :data:`KICK_TRIES` draws at most, none after
    ``deadline`` (a ``time.perf_counter()`` time).
    """
    from planner.refine.objective import Objective

    space = SteeringPerturbation(trajectory, scenario, params.knot_times[0])
    if space.size == 0:
        return None
    objective = Objective(scenario, "mean", params.barrier)
    sigma = params.kick if size is None else size
    for _ in range(KICK_TRIES):
        if time.perf_counter() >= deadline:
            return None
        c = rng.normal(0.0, sigma, size=space.size)
        if objective.feasible(space.motion(c[None]))[0]:
            return c
        sigma *= 0.5
    return None


def refine_many(
    trajectories: Sequence[Trajectory],
    scenario: Scenario,
    time_limit: float,
    params: RefineParams | None = None,
    reduce: str = "mean",
    progress: Callable[[str], None] | None = None,
    seed: int = 1,
    kicks: bool = True,
    first_share: float = 1.0,
    cost: str | Cost = "rollout",
    broken: Sequence[Trajectory] = (),
) -> Refinement:
    """Refine several plans on one budget and return the best refinement.

    Every plan first gets an equal part of :data:`FIRST_ROUND_SHARE` of
    ``first_share`` of the budget, best input first (by the exact cost), if that
    part buys it a descent's setup and a few iterations (:func:`first_round_turns`;
    otherwise only the best-ranked plans get a turn); then the
    best of them continues alone until it converges or ``first_share`` of the
    budget is spent.  With ``kicks``, time left after that restarts the search
    from random coarse bumps on the best plan (:func:`kicked_start`), keeping any
    better result (basin hopping).  The result is never worse than the best input
    by ``cost`` (as :func:`refine`); ``history`` holds ``(s, m)`` improvements of the best.

    ``broken`` are plans that break the scenario only by touching obstacles
    (e.g. spread-pass shapes through an obstacle; :func:`~planner.refine.optimize.only_obstacles`):
    each is refined in turn with the others, pushed out by the shaping's clearance
    penalty (``params.shaping``; :class:`~planner.refine.optimize.MultiScale` ``repair``),
    and competes once it is valid; one that stays broken is never the result.  At
    least one of ``trajectories`` must be valid.
    """
    if isinstance(time_limit, bool) or not (np.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"expected time_limit as a positive number [s], got {time_limit!r}")
    if not trajectories:
        raise ValueError("expected at least one trajectory to refine")
    for plan in (*trajectories, *broken):
        if plan is None:
            raise TypeError(
                "expected Trajectory plans to refine, got None (no plan: "
                "planner.solution_trajectory gives None without a solution)"
            )
        if not isinstance(plan, Trajectory):
            raise TypeError(f"expected Trajectory plans to refine, got {type(plan).__name__}")
    broken = [t for t in broken if only_obstacles(t, scenario)]  # the rest cannot be repaired
    params = params or RefineParams()
    check_knot_times(params.knot_times, scenario.dt)
    rng = np.random.default_rng(seed)
    if not 0 < first_share <= 1:
        raise ValueError(f"expected first_share in (0, 1], got {first_share!r}")
    prepare(scenario.filter_kind)  # compiled before the clock, once per process
    start = time.perf_counter()
    # Best input first (stable): if the budget ends early, the best has been refined.
    rated = rating(cost, scenario, reduce)
    plans = [*trajectories, *broken]
    repair = [False] * len(trajectories) + [True] * len(broken)
    costs = [rated.evaluate(t) for t in plans]  # a broken plan by the cost it would have
    order = np.argsort(costs, kind="stable")
    work = Work(params.max_iterations)  # one cap over every plan, scale and kick
    end = start + time_limit
    runs: list[MultiScale] = []
    first_round = FIRST_ROUND_SHARE * first_share * time_limit
    share = first_round / len(plans)
    # a descent's setup (checks, basis, a rollout) cannot stop: one starts only if the
    # slowest so far (before any, the last such setup in this process) would end in time
    setup_s = setup_estimate(scenario, params.knot_times[0])
    turns = len(plans)
    for i, j in enumerate(order):
        if time.perf_counter() + max([r.descent.setup_s for r in runs], default=setup_s) >= end:
            break
        if i == 1:  # the best plan's setup and iterations measured: how many turns fit
            turns = first_round_turns(runs[0], first_round, len(plans))
            share = first_round / turns
        if i >= turns:
            break
        deadline = min(end, start + share * (i + 1))
        run = MultiScale(
            plans[j], scenario, params, reduce, work=work, cost=costs[j], rating=rated,
            deadline=deadline, repair=repair[j],
        )  # fmt: skip
        runs.append(run)
        run.run(deadline, progress)
    # The best after the first round continues alone until it converges: weaker plans
    # continued gained little (thesis, seed 1: 13.62 -> 13.35 m in 1.2 s, the best 10.61 m).
    valid = [r for r in runs if np.isfinite(r.cost)]
    if not valid:  # no valid plan got a turn (no time): the best valid input as it is
        i = int(np.argmin(costs[: len(trajectories)]))
        plan = trajectories[i]
        problems = plan_problems(plan, scenario)
        if problems:
            raise invalid_input(plan, problems)
        return Refinement(plan, costs[i], costs[i], time_s=time.perf_counter() - start, start=plan)
    best = min(valid, key=lambda r: r.cost)
    best.run(min(end, start + first_share * time_limit), progress)
    result = best.result
    initial = min(r.result.initial_cost for r in valid)
    history = [(best.t0 - start + t, c) for t, c in result.history]
    iterations = sum(r.result.iterations for r in runs)
    rollouts = sum(r.result.rollouts for r in runs)
    # a kick's draws, setup and first gradient must fit: none after two iterations' time
    last = end - 2 * best.descent.step_s - best.descent.setup_s
    while kicks and not work.exhausted and time.perf_counter() < last:
        c0 = kicked_start(result.trajectory, scenario, params, rng, deadline=last)
        if c0 is None:
            break
        kick = MultiScale(
            result.trajectory, scenario, params, reduce, initial=c0, work=work,
            cost=result.cost, rating=rated, deadline=end,
        )  # fmt: skip
        kick.run(end, progress)
        iterations += kick.result.iterations
        rollouts += kick.result.rollouts
        if kick.cost < result.cost:
            history += [(kick.t0 - start + t, c) for t, c in kick.result.history if c < result.cost]
            result = Refinement(
                kick.result.trajectory, result.initial_cost, kick.cost, start=result.start
            )
    return Refinement(
        trajectory=result.trajectory,
        initial_cost=initial,
        cost=result.cost,
        iterations=iterations,
        rollouts=rollouts,
        time_s=time.perf_counter() - start,
        history=history,
        start=best.result.start,
    )
