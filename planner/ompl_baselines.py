"""OMPL's own planners as baselines on the same joint Dubins problem.

``ompl-rrt`` (``og.RRT``), ``ompl-rrtconnect`` (``og.RRTConnect``) and
``ompl-rrtstar`` (``og.RRTstar`` with the path-length objective) run unchanged on
the problem of :func:`planner.space.setup.make_problem`.  They know nothing of
time: a joint path is a sequence of joint states, and the plan flies each
vehicle along its own Dubins curves through its states at the scenario speed
(:func:`path_to_trajectory`); the vehicle that ends first holds.  The result is
checked like any other plan, so a path that is too long for the deadline or
whose vehicles, once timed, come too close is reported as not solved.

Their one parameter, ``max_iterations`` (:class:`OmplParams`), bounds the
termination condition, not the planner (:func:`termination`): OMPL's planners
ask the condition once per iteration.

Seeding: OMPL's random generators take their seeds from one global generator
that ``ou.RNG.setSeed`` may set only before any OMPL object exists, and OMPL
rejects seed 0.  :func:`seed_ompl` sets ``seed + 1`` (:func:`ompl_seed`, which
wraps seeds of 2⁶⁴ − 1 and above into OMPL's unsigned 64-bit range) when it still can;
otherwise OMPL's stream goes on and the plan is not reproducible within that
process (``info["seeded"]`` tells which).  Run one plan per process for
reproducible OMPL baselines.  The goal sampler is seeded from numpy either way.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from estimation import layout
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory
from planner.registry import (
    PlanResult,
    checked_result,
    plan_params,
    register,
    search_budget,
)
from planner.space import dubins
from planner.space.setup import JointProblem, make_problem
from planner.space.state_space import steering_radius

_SEEDED: list[int] = []


#: OMPL's seeds are unsigned 64-bit integers other than 0.
_OMPL_SEEDS = 2**64 - 1


def ompl_seed(seed: int) -> int:
    """The OMPL seed of ``seed``: ``seed mod (2⁶⁴ − 1) + 1``, in [1, 2⁶⁴ − 1].

    That is ``seed + 1`` for every seed below 2⁶⁴ − 1 (so today's seeds keep their
    streams); larger or negative seeds wrap instead of overflowing ``setSeed``.
    """
    return int(seed) % _OMPL_SEEDS + 1


def seed_ompl(seed: int) -> bool:
    """Seed OMPL's global generator with :func:`ompl_seed` on the first OMPL plan of the process.

    Returns whether this plan's OMPL stream starts from that seed (only the first
    call can say yes, and only if no OMPL generator has drawn before it).
    """
    if _SEEDED:
        return False
    ou.RNG.setSeed(ompl_seed(seed))
    _SEEDED.append(int(seed))
    return ou.RNG.getSeed() == ompl_seed(seed)


@dataclass(frozen=True)
class OmplParams:
    """Parameters of an OMPL baseline, read from its ``[planners.<name>]`` table.

    Attributes
    ----------
    max_iterations : int
        Stop the search after this many termination checks (≈ iterations; 0: only the
        time limit).  With it, an optimizing planner is reproducible.
    """

    max_iterations: int = 0

    def __post_init__(self) -> None:
        if self.max_iterations < 0:
            raise ValueError(f"expected max_iterations ≥ 0, got {self.max_iterations}")


def path_to_trajectory(states: np.ndarray, scenario: Scenario, planner: str) -> Trajectory:
    """Fly each vehicle along its Dubins curves through joint ``states`` (n, 3N) at speed.

    Positions every ``speed × dt`` metres of arc, the last one at the path's end
    (a final partial step), then :meth:`Trajectory.from_positions`.
    """
    radius = steering_radius(scenario)
    step = scenario.speed * scenario.dt
    paths = []
    for pose in np.swapaxes(layout.split_state(states), 0, 1):  # (n, 3) per vehicle
        if len(pose) < 2:
            pose = np.vstack([pose, pose])
        word, seg = dubins.shortest_paths(pose[:-1], pose[1:], radius)
        ends = np.cumsum(seg.sum(axis=-1))
        total = ends[-1]
        s = np.arange(int(np.floor(total / step)) + 1) * step
        if total - s[-1] > 1e-9 * max(total, 1.0):
            s = np.append(s, total)
        k = np.minimum(np.searchsorted(ends, s, side="right"), len(ends) - 1)
        begin = np.concatenate([[0.0], ends[:-1]])[k]
        u = np.minimum(s - begin, seg[k].sum(axis=-1))
        xy = dubins.sample(pose[:-1][k], word[k], seg[k], radius, u[:, None])[:, 0, :2]
        paths.append(xy)
    return Trajectory.from_positions(scenario.dt, tuple(paths), planner)


def termination(time_limit: float, max_iterations: int = 0) -> ob.PlannerTerminationCondition:
    """``time_limit`` [s], or also ``max_iterations`` checks of the condition if > 0.

    OMPL's planners ask the condition once per iteration, so counting the calls
    gives an iteration limit, which makes an optimizing planner reproducible.
    """
    timed = ob.timedPlannerTerminationCondition(time_limit)
    if max_iterations <= 0:
        return timed
    calls = [0]

    def done() -> bool:
        calls[0] += 1
        return calls[0] > max_iterations

    return ob.plannerOrTerminationCondition(timed, ob.PlannerTerminationCondition(done))


def _make_rrt(si: ob.SpaceInformation) -> ob.Planner:
    return og.RRT(si)


def _make_rrtconnect(si: ob.SpaceInformation) -> ob.Planner:
    return og.RRTConnect(si)


def _make_rrtstar(si: ob.SpaceInformation) -> ob.Planner:
    return og.RRTstar(si)


#: name → (factory, optimizing, description)
BASELINES: dict[str, tuple[Callable[[ob.SpaceInformation], ob.Planner], bool, str]] = {
    "ompl-rrt": (_make_rrt, False, "OMPL's RRT on the joint space, timed at speed afterwards"),
    "ompl-rrtconnect": (_make_rrtconnect, False, "OMPL's RRTConnect on the joint space"),
    "ompl-rrtstar": (_make_rrtstar, True, "OMPL's RRT* minimising joint path length"),
}


def baseline_factory(name: str) -> Callable[[JointProblem, int, OmplParams], ob.Planner]:
    """``factory(problem, seed, params)`` for the registry: OMPL's planner, named ``name``.

    ``seed`` cannot reach OMPL's global generator once the problem exists (see
    :func:`seed_ompl`), and ``params.max_iterations`` belongs to the termination
    condition (:func:`termination`); neither changes the planner.
    """
    make = BASELINES[name][0]

    def factory(problem: JointProblem, seed: int, params: OmplParams) -> ob.Planner:
        planner = make(problem.si)
        planner.setName(name)
        return planner

    factory.__name__ = f"make_{name.replace('-', '_')}"
    return factory


def _ompl_plan(name: str) -> Callable[..., PlanResult]:
    optimizing = BASELINES[name][1]
    factory = baseline_factory(name)

    def plan(
        scenario: Scenario,
        *,
        seed: int,
        time_limit: float,
        progress: Callable[[float, str], None] | None = None,
    ) -> PlanResult:
        t0 = time.perf_counter()
        params = plan_params(OmplParams, scenario, name)
        seeded = seed_ompl(seed)
        problem = make_problem(scenario, seed)
        ss = problem.setup
        if optimizing:  # RRT* needs no informed sampler: OMPL's own path-length objective
            ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(problem.si))
        ss.setPlanner(factory(problem, seed, params))
        if progress is not None:
            progress(0.0, f"{name}: planning")
        ss.solve(termination(search_budget(time_limit, t0), params.max_iterations))
        exact = ss.haveExactSolutionPath()
        if exact:
            ss.simplifySolution(0.0)  # 0: simplify until no shortcut helps (deterministic)
        info: dict = {"seeded": seeded}
        trajectory = None
        if exact:
            path = ss.getSolutionPath()
            states = problem.path_array(path)
            info["path"] = layout.positions(states).tolist()
            info["path_length"] = float(path.length())
            trajectory = path_to_trajectory(states, scenario, name)
        elapsed = time.perf_counter() - t0
        problem.release()
        gc.collect()
        return checked_result(trajectory, scenario, elapsed, info)

    plan.__name__ = f"plan_{name.replace('-', '_')}"
    plan.__doc__ = f"Plan with ``{name}`` (see :mod:`planner.ompl_baselines`)."
    return plan


for _name, (_f, _opt, _desc) in BASELINES.items():
    register(_name, _desc, params=OmplParams, factory=baseline_factory(_name))(_ompl_plan(_name))
