"""The tree planners' ``ob.Planner``: OMPL's contract around a :class:`~planner.tree.tree.Tree`.

:class:`TreePlanner` takes everything about the problem from OMPL: the start
from the ``ProblemDefinition``'s input states, the goal from its goal
(:func:`planner.tree.goals.tree_goal`) and validity from the
``SpaceInformation``'s checker (:func:`planner.space.validity.sample_checker`).
``solve(ptc)`` returns when ``ptc`` says so (asked between batches of candidates,
so that one iteration of many candidates stops too), after ``max_iterations``, or
(for ``rrt``) at the first solution; ``clear()`` forgets the tree; a second ``solve``
continues it; problems it cannot use are statuses, not exceptions.  The tree is
exported by :meth:`TreePlanner.planner_data` (a Python method: OMPL 2.0.1 aborts
when C++ calls a Python ``getPlannerData``).

The variants (:mod:`planner.tree.rrt`, :mod:`planner.tree.iterative`,
:mod:`planner.tree.cost_rrt`) say only how they propose targets and which
candidate edges they keep.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from planner.costs import Incremental
from planner.costs.base import team_rmse
from planner.problem.scenario import Scenario, ScenarioError
from planner.problem.trajectory import Trajectory, extraction_time
from planner.registry import PlanResult, checked_result, plan_params, search_budget
from planner.space.setup import JointProblem, make_problem
from planner.space.state_space import array_to_state, joint_row, pose_positions, state_to_array
from planner.space.validity import sample_checker
from planner.tree.goals import GoalError, tree_goal
from planner.tree.params import TreeParams
from planner.tree.sampling import InformedSampler
from planner.tree.steer import Edges
from planner.tree.tree import Tree, climb_slope

#: Floats of covariance history per batch of candidates (:meth:`TreePlanner.candidate_batch`):
#: 4e6 (32 MB) is 552 candidates of 20 s for two vehicles and 34 for eight, a few
#: tens of milliseconds of work each, so a time limit is overrun by that at most.
BATCH_FLOATS = 4_000_000
#: Slice of search [s] between checks for a first plan past the time limit (``until_first``).
FIRST_PLAN_SLICE = 0.05
#: Next-best goal branches an anytime planner's ``plan`` returns as ``PlanResult.candidates``.
CANDIDATES = 3


class TreePlanner(ob.Planner):
    """An ``ob.Planner`` growing a :class:`Tree`; subclasses say how to propose and pick.

    Subclasses set :attr:`anytime` and implement :meth:`propose` (joint targets)
    and, when they score candidates, :meth:`choose`.

    Parameters
    ----------
    problem : JointProblem
        The problem whose ``si`` the planner runs on (and whose scenario gives the
        clock, speed, horizon and noise).
    name : str
        Planner name (also the ``[planners.<name>]`` table).
    seed : int
        Seeds the numpy generator behind every random draw (OMPL's RNG is unused).
    params : TreeParams, optional
        The variant's :attr:`Params`; defaults to the scenario's table for ``name``.
    progress : callable, optional
        ``progress(fraction, message)``, called about every 0.25 s with the
        fraction of ``time_limit`` used.
    time_limit : float
        Only for the progress fraction [s].

    Attributes
    ----------
    tree_params : TreeParams
        The tuning (``ob.Planner.params``, OMPL's parameter set, is left alone).
    tree : Tree
    """

    anytime = False
    #: The variant's parameters (its ``[planners.<name>]`` table).
    Params: type[TreeParams] = TreeParams

    def __init__(
        self,
        problem: JointProblem,
        name: str,
        seed: int,
        params: TreeParams | None = None,
        progress: Callable[[float, str], None] | None = None,
        time_limit: float = 0.0,
    ) -> None:
        super().__init__(problem.si, name)
        self.problem = problem
        self.tree_params = params or self.Params.from_scenario(problem.scenario, name)
        spec = self.tree_params.cost_spec()
        try:
            cost = spec.build(problem.scenario)
        except ValueError as exc:
            raise ScenarioError(f"{problem.scenario.source}: planners.{name}: {exc}") from None
        if not isinstance(cost, Incremental):
            raise ScenarioError(
                f"{problem.scenario.source}: planners.{name}.cost: the {spec.mode!r} cost has no "
                "incremental form (with_goals, edge_rollout, root_state, edge_state, "
                "candidate_scores, goal_scores), which a tree planner grows with"
            )
        # the cost's kernels compiled or loaded now, not inside the first solve's clock
        spec.prepare(problem.scenario)
        self.tree = Tree(problem.scenario, cost, self.tree_params)
        if self.tree.spatial and spec.mode != "rollout":
            raise ScenarioError(
                f"{problem.scenario.source}: planners.{name}.cost: a team with an airplane "
                f"plans with the 'rollout' cost only so far, got {spec.mode!r}"
            )
        self.rng = np.random.default_rng(seed)
        self.progress = progress
        self.time_limit = time_limit
        self.iterations = 0
        self.first_solution_s: float | None = None
        self._first_goal_index = 0
        self.newest = -1  # x_new: the last non-goal node added (−1: none this iteration)
        self._informed: InformedSampler | None = None

    @property
    def cost(self) -> Incremental:
        """The tree's cost (aimed at the problem's goal once a solve has started)."""
        return self.tree.cost

    # ------------------------------------------------------------------ hooks
    def propose(self) -> tuple[np.ndarray, np.ndarray | None]:
        """Joint targets ``(c, N, 3)`` and their parents (``None``: the nearest nodes)."""
        raise NotImplementedError

    def score(self, edges: Edges) -> np.ndarray:
        """The cost of each candidate edge, shape (c,) (default: none is computed, zeros)."""
        return np.zeros(len(edges))

    def choose(self, scores: np.ndarray, goal: np.ndarray) -> list[int]:
        """Indices of the candidate edges to add, from their scores and goal flags (c,).

        Default: the first candidate.
        """
        return [0]

    # ------------------------------------------------------------------ helpers
    def sample_targets(self, n: int) -> np.ndarray:
        """``n`` joint targets: the goals with probability ``goal_bias``, else informed samples."""
        t = self._informed.sample(self.rng, n)
        to_goal = self.rng.uniform(size=n) < self.tree_params.goal_bias
        if to_goal.any():
            t[to_goal] = self.tree.goal.sample(self.rng, int(to_goal.sum()))
        return t

    def best_goal(self) -> int | None:
        """The goal node to return: the first for ``rrt``, the least cost otherwise."""
        goals = self.tree.goal_nodes if self.tree.n else []
        if not goals:
            return None
        if not self.anytime:
            return goals[self._first_goal_index]
        return goals[int(np.argmin(self.tree.goal_scores()))]

    # ------------------------------------------------------------------ OMPL
    def clear(self) -> None:
        """Forget the tree (the random stream continues, as in OMPL's planners)."""
        super().clear()
        self.tree.n = 0
        self.iterations = 0
        self.first_solution_s = None
        self.newest = -1

    def solve(self, ptc: ob.PlannerTerminationCondition) -> ob.PlannerStatus:
        """Grow the tree until ``ptc`` (or ``max_iterations``, or for ``rrt`` a new goal node)."""
        t0 = time.perf_counter()
        if self.tree.n == 0:
            self._searched_from = t0  # the first solution's time counts from here
            status = self._start()
            if status is not None:
                return ob.PlannerStatus(status)
        found = len(self.tree.goal_nodes)
        limit = self.tree_params.max_iterations
        first = self.iterations
        next_report = t0
        # Every vehicle starting in its disk makes the root the plan: nothing to search.
        searching = not self.tree.arrived[0].all()
        while searching and not ptc():
            if limit and self.iterations - first >= limit:
                break
            self.iterations += 1
            self._iterate(ptc)
            if len(self.tree.goal_nodes) > found:
                if self.first_solution_s is None:
                    self.first_solution_s = time.perf_counter() - self._searched_from
                if not self.anytime:
                    self._first_goal_index = found
                    break
            if self.progress is not None and time.perf_counter() >= next_report:
                next_report += 0.25
                self._report(t0)
        best = self.best_goal()
        if best is None:
            return ob.PlannerStatus(ob.PlannerStatus.TIMEOUT)
        self._add_solution(best)
        return ob.PlannerStatus(ob.PlannerStatus.EXACT_SOLUTION)

    def _start(self) -> int | None:
        """Root the tree at the start, with the problem's goal and checker; a status if not."""
        si = self.getSpaceInformation()
        start = self.getPlannerInputStates().nextStart()
        if start is None:
            return ob.PlannerStatus.INVALID_START
        team = self.problem.scenario.team
        x0 = state_to_array(start, team)
        if not (np.isfinite(x0).all() and si.isValid(start)):
            return ob.PlannerStatus.INVALID_START
        try:
            goal = tree_goal(self.getProblemDefinition(), si, team)
        except GoalError as exc:
            ou.OMPL_ERROR(f"{self.getName()}: {exc}")
            return ob.PlannerStatus.UNRECOGNIZED_GOAL_TYPE
        sc = self.problem.scenario
        self.tree.reset(x0, sc.initial_covariance(), goal, sample_checker(si, team))
        self._informed = InformedSampler(
            pose_positions(self.tree.pose[0]),
            goal.goals,
            goal.tolerance,
            sc.speed * sc.horizon,
            self.problem.checker.free_space,
            tuple(self.tree.flying),
            climb_slope(sc),
            sc.altitude_range,
        )
        return None

    def candidate_batch(self) -> int:
        """Candidates steered and scored at once: about :data:`BATCH_FLOATS` floats of history.

        One candidate's covariance history holds ``(max_steps + 1) n²`` floats (``n``
        the team's state dimension, 3N for unicycles).
        """
        per = (self.tree.max_steps + 1) * self.tree.team.state_dim**2
        return max(1, BATCH_FLOATS // per)

    def _iterate(self, ptc: ob.PlannerTerminationCondition) -> None:
        # sample (propose), nearest, steer, score, add.  Candidates go in batches,
        # with ``ptc`` asked between them: one iteration of many candidates stops
        # at the time limit with the batches it has (the first always runs).
        targets, parents = self.propose()
        batch = self.candidate_batch()
        done: list[tuple[Edges, np.ndarray]] = []
        for lo in range(0, len(targets), batch):
            if lo and ptc():
                break
            part = targets[lo : lo + batch]
            near = self.tree.nearest(part) if parents is None else parents[lo : lo + batch]
            edges = self.tree.steer(near, part)
            if edges is not None:
                done.append((edges, self.score(edges)))
        self.newest = -1
        if not done:
            return
        scores = np.concatenate([s for _, s in done])
        goal = np.concatenate([e.goal for e, _ in done])
        starts = np.cumsum([0] + [len(e) for e, _ in done])
        for flat in self.choose(scores, goal):
            b = int(np.searchsorted(starts, flat, side="right")) - 1
            edges, i = done[b][0], int(flat - starts[b])
            j = self.tree.add(edges, i)
            if not edges.goal[i]:
                self.newest = j

    def _report(self, t0: float) -> None:
        frac = (time.perf_counter() - t0) / self.time_limit if self.time_limit > 0 else 0.0
        scores = self.tree.goal_scores()
        best = f", best {scores.min():.4g}{self.cost.unit}" if len(scores) else ""
        self.progress(
            min(frac, 1.0),
            f"{self.getName()}: {self.iterations} iterations, {self.tree.n} nodes, "
            f"{len(scores)} solutions{best}",
        )

    def _add_solution(self, node: int) -> None:
        si = self.getSpaceInformation()
        path = og.PathGeometric(si)
        state = si.allocState()
        for i in self.tree.branch(node):
            array_to_state(joint_row(self.tree.pose[i], self.tree.team), state, self.tree.team)
            path.append(state)
        self.getProblemDefinition().addSolutionPath(path, False, 0.0, self.getName())

    # ------------------------------------------------------------------ results
    def planner_data(self) -> ob.PlannerData:
        """The tree as ``ob.PlannerData`` (:meth:`Tree.planner_data`); empty before a solve.

        A Python method on purpose: do not call ``getPlannerData`` for it.
        """
        if self.tree.n == 0:
            return ob.PlannerData(self.getSpaceInformation())
        return self.tree.planner_data(self.getSpaceInformation())

    def result_trajectory(self) -> Trajectory | None:
        """Trajectory of :meth:`best_goal`: the time-synchronised branch (``None`` before one)."""
        best = self.best_goal()
        return None if best is None else self.tree.trajectory(best, self.getName())

    def candidate_trajectories(self, count: int, deadline: float = np.inf) -> list[Trajectory]:
        """Up to ``count`` valid goal branches after :meth:`best_goal`, best first, one per parent.

        Only anytime planners keep several; branches that end on the same parent
        node differ only in their last edge, so one of them stands for all.  Each is
        built and checked (:meth:`Trajectory.violations`; a broken one is skipped);
        none is started after ``deadline`` (a ``time.perf_counter()`` value).
        """
        best = self.best_goal()
        if best is None or not self.anytime or count <= 0:
            return []
        goals = np.asarray(self.tree.goal_nodes)
        order = goals[np.argsort(self.tree.goal_scores(), kind="stable")]
        seen = {int(self.tree.parent[best])}
        out: list[Trajectory] = []
        for node in order:
            if time.perf_counter() > deadline:  # a ``perf_counter`` time: no more extractions
                break
            parent = int(self.tree.parent[node])
            if node == best or parent in seen:
                continue
            seen.add(parent)
            plan = self.tree.trajectory(int(node), self.getName())
            if not plan.violations(self.problem.scenario):
                out.append(plan)
            if len(out) == count:
                break
        return out

    def result_info(self) -> dict:
        """Extras for :class:`~planner.registry.PlanResult`: tree, cost, counts."""
        info: dict = {
            "iterations": self.iterations,
            "nodes": self.tree.n,
            "solutions": len(self.tree.goal_nodes) if self.tree.n else 0,
            "time_to_first_solution_s": self.first_solution_s,
        }
        if self.tree.n:
            info["tree"] = self.tree.edge_segments()
        best = self.best_goal()
        if best is not None:
            var = self.tree.arrival_var[best]
            info["predicted_final_rmse"] = np.sqrt(var).tolist()
            reduce = getattr(self.cost, "reduce", "mean")
            info["predicted_cost"] = float(team_rmse(var, reduce))
            if self.cost.result_key is not None:
                score = self.tree.goal_scores()[self.tree.goal_nodes.index(best)]
                info[self.cost.result_key] = float(score)
            info["path"] = [self.tree.samples[i][-1].tolist() for i in self.tree.branch(best)]
        return info


# ---------------------------------------------------------------------- registry glue
def tree_factory(
    cls: type[TreePlanner], name: str
) -> Callable[[JointProblem, int, TreeParams], TreePlanner]:
    """``factory(problem, seed, params)`` for the registry: a ``cls`` named ``name``."""

    def factory(problem: JointProblem, seed: int, params: TreeParams) -> TreePlanner:
        return cls(problem, name, seed, params)

    factory.__name__ = f"make_{name.replace('-', '_')}"
    return factory


def tree_plan(cls: type[TreePlanner], name: str) -> Callable[..., PlanResult]:
    """The registry's ``plan(scenario, *, seed, time_limit, progress, until_first)`` for ``cls``.

    ``until_first`` [s], if longer than ``time_limit``: with no plan by ``time_limit``,
    the search goes on until its first plan or ``until_first`` seconds in all,
    whichever comes first (:func:`planner.pipeline.plan`'s search).
    """

    def plan(
        scenario: Scenario,
        *,
        seed: int,
        time_limit: float,
        progress: Callable[[float, str], None] | None = None,
        until_first: float = 0.0,
    ) -> PlanResult:
        params = plan_params(cls.Params, scenario, name)
        params.cost_spec().prepare(scenario)  # e.g. numba compiling: before the clock
        finish = extraction_time(scenario)  # build and check one plan, measured before the clock
        # kept back from the search: the plan, and as much again for its info and checks
        reserve = 2 * finish
        t0 = time.perf_counter()
        problem = make_problem(scenario, seed)
        planner = cls(problem, name, seed, params, progress=progress, time_limit=time_limit)
        problem.setup.setPlanner(planner)
        problem.setup.solve(search_budget(time_limit, t0, reserve))
        exact = problem.setup.haveExactSolutionPath()
        # No plan within time_limit: grow the same tree on, a slice at a time, until its
        # first plan or until_first seconds in all (the pipeline's search rule), within
        # max_iterations in all.
        cap = params.max_iterations
        while not exact and time.perf_counter() - t0 < until_first - FIRST_PLAN_SLICE - reserve:
            if cap and planner.iterations >= cap:
                break
            problem.setup.solve(min(FIRST_PLAN_SLICE, search_budget(until_first, t0, reserve)))
            exact = problem.setup.haveExactSolutionPath()
        # the limit the search ended on: time_limit, or until_first if it went on
        limit = time_limit if time.perf_counter() - t0 <= time_limit else until_first
        trajectory = planner.result_trajectory() if exact else None
        # the next-best branches only while each one's extraction still fits in the limit
        others = planner.candidate_trajectories(CANDIDATES, t0 + limit - reserve) if exact else []
        info = planner.result_info()
        elapsed = time.perf_counter() - t0
        del planner
        problem.release()
        result = checked_result(trajectory, scenario, elapsed, info)
        result.candidates = others
        return result

    plan.__name__ = f"plan_{name.replace('-', '_')}"
    plan.__doc__ = f"Plan with ``{name}`` (see :mod:`planner.tree`)."
    return plan
