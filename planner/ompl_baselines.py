"""OMPL's own planners as baselines on the same joint Dubins problem.

``ompl-rrt`` (``og.RRT``), ``ompl-rrtconnect`` (``og.RRTConnect``) and
``ompl-rrtstar`` (``og.RRTstar`` with the path-length objective) run unchanged on
the problem of :func:`planner.space.setup.make_problem`.  They know nothing of
time: a joint path is a sequence of joint states, and the plan flies each
vehicle along its own Dubins curves through its states at the scenario speed
(:func:`path_to_trajectory`); the vehicle that ends first holds.  The result is
checked like any other plan, so a path that is too long for the deadline or
whose vehicles, once timed, come too close is reported as not solved.  The
whole call keeps to ``time_limit``: the search leaves a reserve
(:func:`~planner.registry.search_budget`), OMPL's path simplifier then shortcuts the
path until no shortcut helps (``simplifyMax``'s result, deterministic) or until only
the measured time to fly and check it is left
(:func:`~planner.problem.trajectory.extraction_time`).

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

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from estimation import layout
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory, extraction_time, team_positions
from planner.registry import (
    PlanResult,
    checked_result,
    plan_params,
    register,
    search_budget,
)
from planner.space import dubins
from planner.space.setup import JointProblem, make_problem
from planner.space.state_space import steering_radius, vehicle_space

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


def _arc_samples(total: float, step: float) -> np.ndarray:
    """Arc lengths ``0, step, 2 step, …`` and the end ``total`` (a final partial step) [m]."""
    s = np.arange(int(np.floor(total / step)) + 1) * step
    if total - s[-1] > 1e-9 * max(total, 1.0):
        s = np.append(s, total)
    return s


def _dubins_path(pose: np.ndarray, radius: float, step: float) -> np.ndarray:
    """A vehicle's Dubins curves through its poses (n, 3), sampled every ``step`` m: (K+1, 2)."""
    if len(pose) < 2:
        pose = np.vstack([pose, pose])
    word, seg = dubins.shortest_paths(pose[:-1], pose[1:], radius)
    ends = np.cumsum(seg.sum(axis=-1))
    s = _arc_samples(ends[-1], step)
    k = np.minimum(np.searchsorted(ends, s, side="right"), len(ends) - 1)
    begin = np.concatenate([[0.0], ends[:-1]])[k]
    u = np.minimum(s - begin, seg[k].sum(axis=-1))
    return dubins.sample(pose[:-1][k], word[k], seg[k], radius, u[:, None])[:, 0, :2]


#: Spacing of the table that maps a VanaOwen curve's parameter to its horizontal arc
#: length [m of 3-D arc] (:func:`_curve_path`).
CURVE_TABLE_STEP = 0.5
#: The flown step is this fraction short of ``speed dt``: the table's inversion puts a
#: sample up to ~1e-4 m off its arc length, which must not make a chord too fast.
SPEED_MARGIN = 1e-4


def _curve_path(space: ob.StateSpace, states: list, step: float) -> np.ndarray:
    """A vehicle flown along its space's own curves through ``states``: (K+1, 3) [m].

    Every ``step`` metres of **horizontal** arc (the model's speed is the
    horizontal speed), the last sample at the path's end.  Each curve's parameter
    ``t`` of ``space.interpolate`` is tabulated against the horizontal arc length
    every :data:`CURVE_TABLE_STEP` metres of curve, the sample's ``t`` read off the
    table, and the sample taken on the curve itself.
    """
    if len(states) < 2:  # a vehicle at its goal from the start
        states = [states[0], states[0]]
    out = space.allocState()
    table_u, table_s = [0.0], [0.0]
    for j in range(len(states) - 1):
        a, b = states[j], states[j + 1]
        n = max(int(np.ceil(space.distance(a, b) / CURVE_TABLE_STEP)), 1)
        ts = np.linspace(0.0, 1.0, n + 1)
        pts = np.empty((n + 1, 3))
        for k, t in enumerate(ts):
            space.interpolate(a, b, float(t), out)
            pts[k] = out[0], out[1], out[2]
        h = np.hypot(*np.diff(pts[:, :2], axis=0).T)
        table_u.extend(j + ts[1:])
        table_s.extend(table_s[-1] + np.cumsum(h))
    table_u, table_s = np.asarray(table_u), np.asarray(table_s)
    s = _arc_samples(float(table_s[-1]), step)
    u = np.interp(s, table_s, table_u)
    path = np.empty((len(s), 3))
    for k, uk in enumerate(u):
        j = min(int(np.floor(uk)), len(states) - 2)
        space.interpolate(states[j], states[j + 1], float(min(uk - j, 1.0)), out)
        path[k] = out[0], out[1], out[2]
    return path  # ``out`` is freed with its Python object (freeState would free it twice)


def path_to_trajectory(
    states: np.ndarray, scenario: Scenario, planner: str, path: og.PathGeometric | None = None
) -> Trajectory:
    """Fly each vehicle along its curves through the joint ``states`` (n, state_dim) at speed.

    A ground vehicle follows its Dubins curves, sampled every ``speed × dt``
    metres of arc, the last one at the path's end (a final partial step).  An
    airplane (given the OMPL ``path``: its states keep their pitch) follows its
    own space's curves (:func:`~planner.space.state_space.vehicle_space`:
    ``VanaOwenStateSpace``'s), every ``speed × dt`` metres of horizontal arc
    (:func:`_curve_path`): the curves
    OMPL's motion validator checked, flown by our model (their pitch within
    :func:`~planner.space.state_space.flyable_pitch`, their horizontal radius at
    least the steering radius).  Then :meth:`Trajectory.from_positions`.
    """
    radius = steering_radius(scenario)
    team = scenario.team
    if scenario.is_planar:
        step = scenario.speed * scenario.dt
        paths = [_dubins_path(pose, radius, step)
                 for pose in np.swapaxes(layout.split_state(states), 0, 1)]  # fmt: skip
        return Trajectory.from_positions(scenario.dt, tuple(paths), planner)
    if path is None:
        raise ValueError("expected the OMPL path to fly a team with an airplane")
    step = scenario.speed * scenario.dt * (1.0 - SPEED_MARGIN)
    joint = path.getStates()
    paths = []
    for i in range(team.size):
        if team.has_altitude(i):
            space = vehicle_space(scenario, i)
            paths.append(_curve_path(space, [s[i] for s in joint], step))
        else:
            a = int(team.state_offsets[i])
            pose = states[:, [a + q for q in (*team.models[i].position, team.models[i].heading)]]
            paths.append(_dubins_path(pose, radius, step))
    return Trajectory.from_positions(scenario.dt, tuple(paths), planner, team=team)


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
        finish = extraction_time(scenario)  # fly and check one path, measured before the clock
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
        info: dict = {"seeded": seeded}
        trajectory = None
        if exact:
            path = ss.getSolutionPath()
            # Shortcut the path until no shortcut helps (OMPL's simplifyMax, the same
            # deterministic result) or until only the time to fly and check it is left.
            left = t0 + time_limit - time.perf_counter() - 2 * finish
            if left > 0:
                ptc = ob.timedPlannerTerminationCondition(left)
                ss.getPathSimplifier().simplify(path, ptc, False)  # False: not once past ptc
            states = problem.path_array(path)
            info["path"] = team_positions(states, scenario.team).tolist()
            info["path_length"] = float(path.length())
            trajectory = path_to_trajectory(states, scenario, name, path)
        elapsed = time.perf_counter() - t0
        problem.release()
        return checked_result(trajectory, scenario, elapsed, info)

    plan.__name__ = f"plan_{name.replace('-', '_')}"
    plan.__doc__ = f"Plan with ``{name}`` (see :mod:`planner.ompl_baselines`)."
    return plan


for _name, (_f, _opt, _desc) in BASELINES.items():
    register(_name, _desc, params=OmplParams, factory=baseline_factory(_name), spatial=True)(
        _ompl_plan(_name)
    )
