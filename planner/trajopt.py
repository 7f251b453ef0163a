"""``trajopt``: the reference optimum, by refining many starts and keeping the best.

Sampling followed by local optimisation, run long: every start is refined by
:func:`planner.refine.refine_many` (lateral bumps, L-BFGS, several scales), and
the best result is the plan.  The starts are

1. every trajectory family that is a valid plan of the scenario (``straight``,
   ``sine-inphase``, ``sine-outphase``, ``sine-diff``),
2. the best :data:`PASS_STARTS` spread-converge-pass plans
   (:mod:`planner.refine.starts`; the first moved vehicle by vehicle), and as many
   shapes that only touch obstacles, which the refiner's clearance penalty pushes
   out (``refine_many``'s ``broken``), on budgets of
   :data:`~planner.refine.starts.MIN_BUDGET` and more,
3. ``rrt-cost`` plans from ``rrt_seeds`` seeds (``seed``, ``seed + 1``, …), each
   searched for ``rrt_time`` seconds (all of them within :data:`SEARCH_SHARE` of
   the budget), and
4. random perturbations of the best so far (kicks, basin hopping) for the rest of
   the budget.

Half the budget goes to refining the starts (in equal parts, all of them first
briefly, then best first), the other half to kicks from the best.  The cost
refined is the predicted final error (with ``rrt-cost``'s ``reduce``) unless
``[planners.trajopt.cost]`` names another registered cost.  With minutes
of budget it is the yardstick the other planners are scored against
(``examples/convergence.py``), not a default: it is slow on purpose.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

from planner import registry
from planner.costs import CostSpec, cost_field
from planner.problem.scenario import Scenario
from planner.problem.trajectory import extraction_time
from planner.refine import RefineParams, planner_reduce, prepare, rating, refine_many
from planner.refine.starts import MIN_BUDGET, pass_plans
from planner.registry import PlanningError, PlanResult, checked_result, plan_params, register

#: Most of the budget the rrt-cost searches for starts may take [fraction].
SEARCH_SHARE = 0.25
#: Most of the time left a search may take for the first start when no family is one
#: [fraction] (the rest is for refining it).
FIRST_PLAN_SHARE = 0.7
#: Spread-converge-pass starts (:mod:`planner.refine.starts`) and the share of the budget
#: after which their pattern search takes no new round [fraction].
PASS_STARTS = 3
PASS_SHARE = 0.1
#: Most pattern-search rounds of the pass starts (the steps halve on each failed round),
#: for the shape and then for each vehicle's own apex and pass.
PASS_ROUNDS = 40
VEHICLE_ROUNDS = 100
#: Families tried as starts, in order.
FAMILY_STARTS = ("straight", "sine-inphase", "sine-outphase", "sine-diff")


@dataclass(frozen=True)
class TrajoptParams:
    """``[planners.trajopt]``.

    Attributes
    ----------
    rrt_seeds : int
        ``rrt-cost`` plans among the starts (0: families only).
    rrt_time : float
        Search time of each ``rrt-cost`` start [s].
    start_share : float
        Share of the budget spent refining the starts; the rest goes to kicks.
    cost : CostSpec or None
        ``[planners.trajopt.cost]``: the cost refined (``None``: the rollout cost
        with ``rrt-cost``'s ``reduce``).
    """

    rrt_seeds: int = 6
    rrt_time: float = 3.0
    start_share: float = 0.5
    cost: CostSpec | None = cost_field()

    def __post_init__(self) -> None:
        if self.rrt_seeds < 0:
            raise ValueError(f"expected rrt_seeds ≥ 0, got {self.rrt_seeds}")
        if not self.rrt_time > 0:
            raise ValueError(f"expected rrt_time > 0 [s], got {self.rrt_time}")
        if not 0 < self.start_share <= 1:
            raise ValueError(f"expected start_share in (0, 1], got {self.start_share}")


@register(
    "trajopt",
    "reference optimum: refine families, rrt-cost seeds and kicks; give it minutes",
    params=TrajoptParams,
)
def plan_trajopt(
    scenario: Scenario,
    *,
    seed: int,
    time_limit: float,
    progress: Callable[[float, str], None] | None = None,
) -> PlanResult:
    """Multi-start refinement within ``time_limit`` [s] (module docstring)."""
    params = plan_params(TrajoptParams, scenario, "trajopt")
    prepare(scenario.filter_kind)
    if params.cost is not None:
        params.cost.prepare(scenario)
    overhead = extraction_time(scenario)  # a search's extraction beyond its budget, measured
    t0 = time.perf_counter()
    end = t0 + time_limit

    def report(message: str) -> None:
        if progress is not None:
            progress(min((time.perf_counter() - t0) / time_limit, 1.0), message)

    starts = []
    slowest = 0.0  # the longest a family took to build [s]
    for name in FAMILY_STARTS:
        if time.perf_counter() + slowest > end:
            break  # a short budget: the families built so far are the starts
        t = time.perf_counter()
        try:
            r = registry.get(name)(scenario, seed=seed, time_limit=max(end - t, 1e-3))
        except PlanningError:
            continue
        finally:
            slowest = max(slowest, time.perf_counter() - t)
        if r.solved and r.trajectory is not None:
            starts.append(r.trajectory)
    # The best spread-converge-pass plans (pattern search within PASS_SHARE of the budget),
    # and the best shapes that only touch obstacles, for the refiner to push out; their
    # grid cannot stop part-way, so none on a budget below MIN_BUDGET.
    valid, broken = [], []
    if time_limit >= MIN_BUDGET:
        valid, broken = pass_plans(
            scenario, PASS_STARTS, t0 + PASS_SHARE * time_limit, PASS_ROUNDS,
            broken=PASS_STARTS, shaping=RefineParams().shaping.at_stage(0),
            vehicle_rounds=VEHICLE_ROUNDS,
        )  # fmt: skip
    starts += valid
    # The searches take at most SEARCH_SHARE of the budget, whatever rrt_time says.
    per_search = min(params.rrt_time, SEARCH_SHARE * time_limit / max(params.rrt_seeds, 1))
    for s in range(params.rrt_seeds):
        left = end - time.perf_counter() - overhead
        budget = min(per_search, left)
        # no start yet (every family invalid): the search goes on until its first plan
        first = 0.0 if starts else FIRST_PLAN_SHARE * left
        if max(budget, first) <= overhead:
            break  # too short a search to end in a plan within the budget
        t = time.perf_counter()
        r = registry.get("rrt-cost")(
            scenario, seed=seed + s, time_limit=max(budget, 1e-3), until_first=first
        )
        overhead = max(overhead, time.perf_counter() - t - budget)
        if r.solved and r.trajectory is not None:
            starts.append(r.trajectory)
        report(f"trajopt: {len(starts)} starts")
    if not starts:
        return PlanResult(None, False, time.perf_counter() - t0, {"starts": 0})
    if params.cost is None:
        rated = rating("rollout", scenario, planner_reduce("rrt-cost", scenario))
    else:
        rated = params.cost.build(scenario)
    remaining = end - time.perf_counter()
    if remaining > 0:
        # Starts refined on the start share; kicks take the rest (refine_many's own phases).
        ref = refine_many(
            starts, scenario, remaining, progress=report, seed=seed,
            first_share=params.start_share, cost=rated, broken=broken,
        )  # fmt: skip
        traj, cost, best_start = ref.trajectory, ref.cost, ref.initial_cost
        work = {"iterations": ref.iterations, "rollouts": ref.rollouts}
    else:  # no time left to refine: the best start is the plan
        costs = [rated.evaluate(t) for t in starts]
        i = min(range(len(starts)), key=costs.__getitem__)
        traj, cost, best_start = starts[i], costs[i], costs[i]
        work = {"iterations": 0, "rollouts": 0}
    key = rated.result_key or "predicted_cost"  # the plan's score, as the tree planners name it
    info = {"starts": len(starts), **work, key: cost, "best_start_cost": best_start}
    if params.cost is not None:
        info["cost_mode"] = rated.name
    out = dataclasses.replace(traj, planner="trajopt")
    return checked_result(out, scenario, time.perf_counter() - t0, info)
