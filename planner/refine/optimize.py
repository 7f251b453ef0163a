"""Local descent on the steering perturbation: L-BFGS directions, batched line search.

One iteration, with ``c`` the coefficients of :mod:`planner.refine.controls` and
``M`` the merit of :mod:`planner.refine.objective`:

1. **Gradient by batched central differences**::

       ∂M/∂c_i ≈ (M(c + h e_i) − M(c − h e_i)) / 2h,

   the ``2p`` perturbed plans rolled out in batches of the compiled batch
   rollout (:func:`estimation.batch_rollout.arrival_variance`), on the scenario's
   own clock, each from the first step its bump changes (the plans share the
   iterate's states and covariance up to there: :meth:`Descent._shared`).
   Differences need no second model of the filter (no hand-written adjoint, no
   autodiff copy of the rollout): whatever the sensors, beacons, gating or team
   size, the gradient is of the one cost the planners use.
2. **Direction**: L-BFGS two-loop recursion (Nocedal & Wright, Alg. 7.4) on the
   last ``memory`` pairs; steepest descent when it is not a descent direction.
3. **Line search, batched**: the plans ``c + α_j d`` for a ladder of step sizes
   are rolled out at once; the best *feasible* one (every constraint checked on
   every fine sample) that lowers the merit is taken, else the memory is dropped
   and the steepest direction tried; if that fails too, the search has converged.

Whenever a feasible plan has a lower exact cost than the best so far, it is built
as a :class:`Trajectory`, checked with :meth:`Trajectory.violations` and its
deadline, and kept: the result is never worse than the input, and valid.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from estimation.batch_rollout import covariance_history
from planner.costs.base import Cost
from planner.costs.rollout import RolloutCost
from planner.problem.derived import derive
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory, TrajectoryError
from planner.refine.controls import SteeringPerturbation
from planner.refine.objective import Objective
from planner.refine.shaping import Shaping

#: Step-size ladder of the batched line search, relative to the trial step.
LADDER = np.array([4.0, 2.0, 1.0, 0.5, 0.25, 0.1, 0.03, 0.01])
#: The refiner's default shaping (:mod:`planner.refine.shaping`; measured in
#: docs/results/refinement.md): a 50 m obstacle clearance at κ = 1 m/s over the first
#: four stages of a refinement (factors 1, 1, 0.5, 0.25).  No separation term (the best
#: plans pass at the minimum separation; measured worse), and no range smoothing: from
#: straight lines on limited_range.toml it halves the gap (100 iterations: 13.70 →
#: 10.23 m), but the pipeline's spread-pass start is already in range and the
#: quadrature's three rollouts per plan cost more than it gains (10 s, loaded machine:
#: limited_range 9.485 → 9.518 m, team_beacon 2.80 → 2.89 m); ``Shaping(range_width=0.5)``
#: turns it on.  On a scenario without obstacles it changes nothing.
DEFAULT_SHAPING = Shaping(clearance=50.0, weight=1.0, anneal=(1.0, 1.0, 0.5, 0.25))
#: Most perturbed plans rolled out per call while building a gradient: the clock is read
#: between calls, and a call takes only as many as fit before the deadline at the
#: measured seconds per plan, so a gradient of many coefficients stops at its deadline
#: (the thesis preset's 116 differences at the default knots are two calls).
GRADIENT_CHUNK = 64
#: Share of the time left a gradient's chunk is sized to fill: the seconds per plan of a
#: loaded machine vary by tens of per cent from one call to the next, and a chunk that
#: cannot stop part-way must still end by the deadline.
CHUNK_FILL = 0.8
#: Most perturbed plans per call when they are rolled out from a later step (sorted by
#: it, each call starts at the earliest of its plans: smaller calls start later).
CONTINUED_CHUNK = 32


@dataclass(frozen=True)
class RefineParams:
    """Tuning of the refiner (defaults are the measured choice; see docs/refinement.md).

    Attributes
    ----------
    knot_times : tuple of float
        Knot spacings of the lateral bumps [s] (:mod:`planner.refine.controls`), coarse
        to fine: a descent runs at each in turn, and the cycle repeats while it
        lowers the cost by more than ``cycle_tolerance``.
    fd_step : float
        Central-difference step ``h`` on a coefficient [m].
    first_step : float
        Largest offset change of the first trial step [m].
    memory : int
        L-BFGS pairs kept.
    barrier : float
        Weight ``μ`` of the deadline barrier [m] (:mod:`planner.refine.objective`).
    max_iterations : int
        Gradient evaluations of the whole refinement, over every plan, scale and
        kick (0: no cap, the time limit stops it); bounds the work independently of
        the clock.
    tolerance : float
        Relative decrease of the merit below which an iteration counts as stalled;
        three stalled iterations in a row end the search.
    cycle_tolerance : float
        Relative decrease of the exact cost over a cycle of scales below which the
        plan counts as converged.
    kick : float
        Size [m] of the random bumps (at the coarsest scale) that restart a converged
        search from a perturbed best plan (:func:`planner.refine.refine_many`).
    shaping : Shaping
        Search-only terms of the merit (obstacle clearance, separation, smoothed
        sensing range; :mod:`planner.refine.shaping`), annealed over the stages of
        each :class:`MultiScale` and off after them.
    continued : bool
        A gradient rolls each perturbed plan out only from the first step its bump
        changes, from the covariance of the plan at the iterate there (the same
        merits; off: every plan from its start, to compare).
    """

    knot_times: tuple[float, ...] = (15.0, 7.5, 5.0)
    fd_step: float = 0.01
    first_step: float = 10.0
    memory: int = 8
    barrier: float = 1e-3
    max_iterations: int = 0
    tolerance: float = 1e-6
    cycle_tolerance: float = 1e-3
    kick: float = 30.0
    shaping: Shaping = DEFAULT_SHAPING
    continued: bool = True

    def __post_init__(self) -> None:
        times = self.knot_times
        wrong = f"expected knot_times as a list of positive numbers [s], got {times!r}"
        if isinstance(times, str) or not hasattr(times, "__len__") or len(times) == 0:
            raise ValueError(wrong)
        for t in times:
            if isinstance(t, bool) or not isinstance(t, int | float):
                raise ValueError(wrong)
            if not (np.isfinite(t) and t > 0):
                raise ValueError(wrong)
        object.__setattr__(self, "knot_times", tuple(float(t) for t in times))
        for name in ("fd_step", "first_step", "tolerance", "barrier", "cycle_tolerance", "kick"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise ValueError(f"expected {name} as a positive number, got {value!r}")
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"expected {name} as a positive number, got {value!r}")
        if not isinstance(self.continued, bool):
            raise ValueError(f"expected continued as true or false, got {self.continued!r}")
        if not isinstance(self.shaping, Shaping):
            raise ValueError(f"expected shaping as a Shaping, got {self.shaping!r}")
        for name in ("memory", "max_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
                raise ValueError(f"expected {name} as a non-negative integer, got {value!r}")


@dataclass
class Refinement:
    """The outcome of refining one plan.

    Attributes
    ----------
    trajectory : Trajectory
        The best valid plan found (the input when nothing better was).
    initial_cost, cost : float
        Exact predicted final error of the input and of ``trajectory`` [m].
    iterations : int
        Gradient evaluations.
    rollouts : int
        Plans rolled out (coarse and exact).
    time_s : float
        Wall-clock time [s].
    history : list of (float, float)
        ``(elapsed s, exact cost m)`` each time the best plan improved.
    start : Trajectory or None
        The input plan this refinement started from.
    """

    trajectory: Trajectory
    initial_cost: float
    cost: float
    iterations: int = 0
    rollouts: int = 0
    time_s: float = 0.0
    history: list[tuple[float, float]] = field(default_factory=list)
    start: Trajectory | None = None


def plan_cost(trajectory: Trajectory, scenario: Scenario, reduce: str = "mean") -> float:
    """Exact predicted final error of a plan [m]: ``reduce`` over vehicles of √ plan_variance.

    The rollout cost's :meth:`~planner.costs.rollout.RolloutCost.evaluate`.

    Raises
    ------
    ValueError
        A trajectory for another team size or clock than ``scenario``'s.
    """
    return RolloutCost(scenario, reduce=reduce).evaluate(trajectory)


def only_obstacles(trajectory: Trajectory, scenario: Scenario) -> bool:
    """The plan breaks the scenario, and only by touching obstacles (a plan to repair).

    Every other rule holds: workspace, separation, limits, goal disks, deadline.
    """
    problems = plan_problems(trajectory, scenario)
    broken = derive(scenario).free.violations(trajectory.joint_positions())
    kinds = {v.kind for v in broken}
    return bool(problems) and kinds == {"obstacle"} and len(problems) == len(broken)


def plan_problems(trajectory: Trajectory, scenario: Scenario) -> list[str]:
    """Why a plan is not acceptable: violations, goal disks missed, a missed deadline.

    Raises
    ------
    ValueError
        A trajectory for another team size or clock than ``scenario``'s.
    """
    trajectory.check_fits(scenario)
    problems = trajectory.violations(scenario) + trajectory.goal_misses(scenario)
    if not trajectory.deadline_met(scenario):
        problems.append(f"arrives at {max(trajectory.arrival_time):.1f} s, after the horizon")
    return problems


def invalid_input(trajectory: Trajectory, problems: list[str]) -> TrajectoryError:
    """The error of a refinement given a plan that breaks the scenario (``problems``)."""
    return TrajectoryError(
        f"refine needs a valid plan, {trajectory.planner or 'the input'} is not: "
        + "; ".join(problems)
    )


def setup_key(scenario: Scenario, knot_time: float) -> tuple:
    """What a :class:`Descent`'s setup time depends on: horizon, team, obstacles, knots."""
    return (scenario.horizon_steps, scenario.team, len(scenario.obstacles), float(knot_time))


def setup_estimate(scenario: Scenario, knot_time: float) -> float:
    """Seconds [s] the last :class:`Descent` like this one took to set up (0 if none yet)."""
    return _SETUP_S.get(setup_key(scenario, knot_time), 0.0)


#: The last setup time [s] of a :class:`Descent` by :func:`setup_key`, in this process.
_SETUP_S: dict[tuple, float] = {}


class Work:
    """Gradient evaluations spent, shared by every descent of one refinement.

    Parameters
    ----------
    cap : int
        Most evaluations allowed (0: no cap).
    """

    def __init__(self, cap: int = 0) -> None:
        self.cap = int(cap)
        self.spent = 0

    @property
    def exhausted(self) -> bool:
        """The cap is reached."""
        return bool(self.cap) and self.spent >= self.cap


class _Rest:
    """The rest of perturbed plans from a later step, for the gradient (:meth:`Descent._shared`).

    Parameters
    ----------
    space : SteeringPerturbation
    objective : Objective
    base : Motion
        The one plan the perturbed plans equal up to their starts.
    last : int
        The latest start asked for: the base's covariances are rolled out up to it.
    """

    def __init__(self, space: SteeringPerturbation, objective: Objective, base, last: int):
        self.space, self.objective, self.base = space, objective, base
        self.history = covariance_history(
            base.states[:, : last + 1], base.controls[:, :last], base.moving()[:, :last],
            objective.P0, objective.config,
        )[0]  # fmt: skip

    def __call__(self, coefficients: np.ndarray, start: int):
        """The :class:`Motion` of the plans ``coefficients`` from step ``start`` on."""
        return self.space.motion_from(coefficients, start, self.base.states[0, start])

    def at(self, start: int) -> tuple[int, np.ndarray, float]:
        """``(start, P0, offset)`` for :meth:`Objective.merit`: covariance and penalty so far."""
        shaper = self.objective.shaper
        offset = 0.0
        if shaper is not None:
            steps = np.array([start])
            offset = float(shaper.penalty(self.base.positions[:, :start], steps)[0])
        return start, self.history[start], offset


class Descent:
    """One plan's refinement, steppable so that several plans can share a budget.

    Parameters
    ----------
    trajectory : Trajectory
        A valid plan of ``scenario`` (checked).
    scenario : Scenario
    params : RefineParams
    knot_time : float
        Knot spacing of this descent's bumps [s].
    reduce : str
        ``"mean"`` or ``"max"`` over vehicles.
    initial : ndarray, optional
        Starting coefficients (default zero: the plan itself), e.g. a perturbation.
    work : Work, optional
        The shared count of gradient evaluations (default: a new one capped at
        ``params.max_iterations``).
    cost : float, optional
        The rating of ``trajectory`` if the caller has it (saves a rollout).
    rating : Cost, optional
        The cost minimised (:class:`~planner.refine.objective.Objective`); default:
        the rollout cost with ``reduce``.
    deadline : float, optional
        A ``time.perf_counter()`` time: the first gradient stops there (the descent
        is then done, its result the input).
    shaping : Shaping, optional
        The search-only terms of this descent's merit (default none).
    repair : bool
        ``trajectory`` may break the scenario by touching obstacles
        (:func:`only_obstacles`): the descent then takes infeasible steps while its
        iterate is infeasible, steered by the shaping's clearance penalty (which must
        be on), and keeps the first feasible plan it reaches and any better; until then
        its result's cost is ``inf`` (and its trajectory the broken input).

    Raises
    ------
    TrajectoryError
        When ``trajectory`` breaks the scenario (the message lists how).
    ValueError
        A knot spacing finer than :data:`~planner.refine.controls.MIN_KNOT_STEPS` steps.
    """

    def __init__(
        self,
        trajectory: Trajectory,
        scenario: Scenario,
        params: RefineParams,
        knot_time: float,
        reduce: str = "mean",
        initial: np.ndarray | None = None,
        work: Work | None = None,
        cost: float | None = None,
        rating: Cost | None = None,
        deadline: float = np.inf,
        shaping: Shaping | None = None,
        repair: bool = False,
    ) -> None:
        built = time.perf_counter()
        self.work = Work(params.max_iterations) if work is None else work
        self.deadline = deadline
        problems = plan_problems(trajectory, scenario)
        pushes = shaping is not None and shaping.clearance > 0 and shaping.weight > 0
        #: The iterate breaks the scenario (a repair under way).
        self.outside = bool(problems) and repair and pushes and only_obstacles(trajectory, scenario)
        if problems and not self.outside:
            raise invalid_input(trajectory, problems)
        self.scenario, self.params, self.reduce = scenario, params, reduce
        base = trajectory.planner.removesuffix("+refine")
        self.name = f"{base}+refine" if base else "refine"
        self.space = SteeringPerturbation(trajectory, scenario, knot_time)
        if self.outside:  # a repair sums its penalty on every sample, as the checks
            shaping = dataclasses.replace(shaping, stride=0.0)
        self.objective = Objective(scenario, reduce, params.barrier, rating, shaping)
        self.rating = self.objective.rating
        self.t0 = time.perf_counter()
        if self.outside:
            cost = np.inf  # a broken plan is no result: any valid plan is better
        elif cost is None:
            cost = self.rating.evaluate(trajectory)
        self.result = Refinement(trajectory, cost, cost, rollouts=1, start=trajectory)
        self.c = np.zeros(self.space.size) if initial is None else np.array(initial, dtype=float)
        if self.c.shape != (self.space.size,):
            raise ValueError(f"expected {self.space.size} initial coefficients, got {self.c.shape}")
        self.s_list: list[np.ndarray] = []
        self.y_list: list[np.ndarray] = []
        self.alpha = params.first_step
        self.stalled = 0
        self.done = False
        t = time.perf_counter()
        motion = self.space.motion(self.c[None])
        merit, exact = self.objective.merit(motion)
        #: Seconds per plan of a gradient's rollouts (measured on the last chunk; this
        #: first, one plan alone, over-estimates a batch's share): sizes the chunks.
        self.plan_s = max(time.perf_counter() - t, 1e-9)
        #: Seconds of a line search, which cannot stop part-way (updated as it runs; first
        #: its plans at the seconds of this one, an over-estimate).
        self.search_s = self.plan_s * len(LADDER)
        self.f = float(merit[0])
        self._offer(motion, exact, self.objective.feasible(motion), 0)
        #: Seconds this descent took to set up before its first gradient (checks, basis,
        #: the plan's rollout): what starting another one costs before it can stop.
        self.setup_s = time.perf_counter() - built
        _SETUP_S[setup_key(scenario, knot_time)] = self.setup_s
        #: The gradient at ``c``; ``None`` while one stopped at the deadline is owed.
        self.g: np.ndarray | None = np.zeros_like(self.c)
        if not np.isfinite(self.f) or self.c.size == 0 or self.work.exhausted:
            self.done = True  # nothing to descend
        else:
            self.g = self._gradient(self.c, self.f)
        #: Seconds of one iteration (updated as it runs).
        self.step_s = time.perf_counter() - t

    @property
    def cost(self) -> float:
        """Exact cost of the best plan so far [m]."""
        return self.result.cost

    def current(self) -> Trajectory:
        """The plan of the current iterate (valid or not)."""
        return self.space.motion(self.c[None]).trajectory(0, self.space.dt, self.name)

    # ------------------------------------------------------------------ pieces
    def _gradient(self, c: np.ndarray, f: float) -> np.ndarray | None:
        """Central differences of the merit at ``c``, whose merit is ``f``.

        ``None`` if ``self.deadline`` came first.  A side that arrives late
        (``M = inf``) gives the one-sided difference towards the inside, from ``f``.
        The perturbed plans are rolled out from the first step their bump changes
        (:meth:`_shared`), in chunks sorted by that step.
        """
        h = self.params.fd_step
        p = c.size
        trial = np.repeat(c[None], 2 * p, axis=0)
        trial[np.arange(p), np.arange(p)] += h
        trial[p + np.arange(p), np.arange(p)] -= h
        if self._chunk(2 * p) == 0:
            return None  # not even one plan fits: no history either
        starts, rest = self._shared(c)
        order = np.argsort(starts, kind="stable")
        K = self.space.horizon_steps
        M = np.empty(2 * p)
        lo = 0
        while lo < 2 * p:
            s0 = int(starts[order[lo]])
            n = self._chunk(2 * p - lo, (K - s0) / K, CONTINUED_CHUNK if rest else GRADIENT_CHUNK)
            if n == 0:
                return None
            t = time.perf_counter()
            part = order[lo : lo + n]
            if s0 == 0:
                M[part] = self.objective.merit(self.space.motion(trial[part]))[0]
            else:
                M[part] = self.objective.merit(rest(trial[part], s0), *rest.at(s0))[0]
            # seconds per whole plan (a chunk rolled out from s0 covers K - s0 steps)
            self.plan_s = (time.perf_counter() - t) / n * K / (K - s0)
            self.result.rollouts += n
            lo += n
        self.result.iterations += 1
        self.work.spent += 1
        # A late side (M = inf) gives a one-sided difference towards the inside.
        fp, fm = M[:p], M[p:]
        with np.errstate(invalid="ignore"):
            g = (fp - fm) / (2 * h)
            g = np.where(np.isfinite(fp) & ~np.isfinite(fm), (fp - f) / h, g)
            g = np.where(~np.isfinite(fp) & np.isfinite(fm), (f - fm) / h, g)
        return np.where(np.isfinite(g), g, 0.0)

    def _shared(self, c: np.ndarray) -> tuple[np.ndarray, _Rest | None]:
        """Where each perturbed plan of a gradient at ``c`` may start its rollout.

        ``(starts, rest)``: ``starts`` (2p,) the step up to which the ± perturbation of
        each coefficient leaves the plan at ``c`` unchanged (its bump's first step,
        :attr:`~planner.refine.controls.SteeringPerturbation.first_steps`), no later
        than a step before the plan's first arrival and on the shaping's sample grid;
        ``rest`` rates the rest of such plans from there (:class:`_Rest`).  All zero
        and ``None`` (whole plans) where the objective cannot continue a rollout
        (:attr:`~planner.refine.objective.Objective.continues`) or ``params.continued``
        is off.
        """
        zero = np.zeros(2 * c.size, dtype=np.int64)
        if not (self.params.continued and self.objective.continues):
            return zero, None
        base = self.space.motion(c[None])
        last = int(base.arrival.min()) - 1  # every vehicle still under way there
        if last <= 0:
            return zero, None
        shaper = self.objective.shaper
        grid = shaper.stride if shaper is not None else 1
        starts = np.minimum(np.tile(self.space.first_steps, 2), last)
        starts -= starts % grid
        self.result.rollouts += 1
        return starts, _Rest(self.space, self.objective, base, int(starts.max()))

    def _chunk(self, left: int, share: float = 1.0, most: int = GRADIENT_CHUNK) -> int:
        """Perturbed plans to roll out next, of ``left``: as many as fit before the deadline.

        At most ``most``; by the last measured seconds per whole plan
        (:attr:`plan_s`) times ``share``, the fraction of each plan rolled out, as
        many as fill :data:`CHUNK_FILL` of the time left, none once the deadline is
        too near for one (0).
        """
        n = min(most, left)
        if np.isfinite(self.deadline):
            fits = CHUNK_FILL * (self.deadline - time.perf_counter()) / (self.plan_s * share)
            n = min(n, int(fits))
        return max(n, 0)

    def _direction(self) -> np.ndarray:
        """L-BFGS two-loop recursion: ``d = −H g``."""
        q = self.g.copy()
        alphas = []
        for s, y in zip(reversed(self.s_list), reversed(self.y_list), strict=True):
            rho = 1.0 / float(y @ s)
            a = rho * float(s @ q)
            alphas.append((rho, a))
            q -= a * y
        if self.s_list:
            s, y = self.s_list[-1], self.y_list[-1]
            q *= float(s @ y) / float(y @ y)
        for (rho, a), s, y in zip(reversed(alphas), self.s_list, self.y_list, strict=True):
            q += s * (a - rho * float(y @ q))
        return -q

    def _offer(self, motion, exact: np.ndarray, feasible: np.ndarray, j: int) -> None:
        """Keep plan ``j`` of ``motion`` if it is feasible, valid and better than the best."""
        if not (feasible[j] and exact[j] < self.result.cost):
            return
        try:
            traj = motion.trajectory(j, self.space.dt, self.name)
        except TrajectoryError:
            return
        if plan_problems(traj, self.scenario):
            return
        self.result.trajectory, self.result.cost = traj, float(exact[j])
        self.result.history.append((time.perf_counter() - self.t0, float(exact[j])))

    def step(self) -> bool:
        """One iteration; ``False`` once converged or out of iterations."""
        if self.done or self.work.exhausted:
            self.done = True
            return False
        if self.g is None:  # the gradient that ran out of time: again, whole
            self.g = self._gradient(self.c, self.f)
            if self.g is None:
                return False  # out of time again (not converged)
        if time.perf_counter() + self.search_s >= self.deadline:
            return False  # no time for a line search (not converged)
        d = self._direction()
        if float(d @ self.g) >= 0:
            self.s_list.clear(), self.y_list.clear()
            d = -self.g
        if self._line_search(d):
            return True
        if self.s_list:  # retry along the steepest direction with a fresh memory
            self.s_list.clear(), self.y_list.clear()
            if time.perf_counter() + self.search_s >= self.deadline:
                return False  # out of time: the next step tries it (not converged)
            if self._line_search(-self.g):
                return True
        self.done = True
        return False

    def _line_search(self, d: np.ndarray) -> bool:
        norm = float(np.abs(d).max())
        if norm == 0.0:
            return False
        # Quasi-Newton steps try α = 1; steepest steps scale to the last accepted change.
        base = 1.0 if self.s_list else self.alpha / norm
        t = time.perf_counter()
        trial = self.c[None] + (base * LADDER)[:, None] * d[None]
        motion = self.space.motion(trial)
        M, exact = self.objective.merit(motion)
        feasible = self.objective.feasible(motion)
        self.result.rollouts += len(trial)
        ok = (feasible | self.outside) & (M < self.f)  # a repair may pass through obstacles
        if not ok.any():
            self.search_s = max(0.5 * self.search_s, time.perf_counter() - t)
            return False
        j = int(np.argmin(np.where(ok, M, np.inf)))
        for i in np.argsort(np.where(feasible, exact, np.inf))[:1]:
            self._offer(motion, exact, feasible, int(i))
        c_new, f_new = trial[j], float(M[j])
        self.outside = self.outside and not bool(feasible[j])
        self.search_s = max(0.5 * self.search_s, time.perf_counter() - t)
        g_new = self._gradient(c_new, f_new)
        if g_new is None:  # out of time: the step is taken, its gradient owed (step())
            self.s_list.clear(), self.y_list.clear()
            self.c, self.f, self.g = c_new, f_new, None
            return True
        s, y = c_new - self.c, g_new - self.g
        if float(s @ y) > 1e-12 * float(s @ s):
            self.s_list.append(s), self.y_list.append(y)
            if len(self.s_list) > self.params.memory:
                self.s_list.pop(0), self.y_list.pop(0)
        self.alpha = float(np.abs(s).max())
        drop = (self.f - f_new) / max(abs(self.f), 1e-12)
        self.stalled = self.stalled + 1 if drop < self.params.tolerance else 0
        self.c, self.f, self.g = c_new, f_new, g_new
        if self.stalled >= 3:
            self.done = True
        return True

    def run(self, deadline: float, progress: Callable[[str], None] | None = None) -> Refinement:
        """Step until converged, out of iterations or ``deadline`` (a ``perf_counter`` time).

        An iteration starts only if it is expected to end by ``deadline`` (from the
        measured duration of the slowest recent one), so the call overruns it by
        at most the error of that estimate; a gradient of many coefficients also
        stops at ``deadline`` (:data:`GRADIENT_CHUNK`).
        """
        self.deadline = deadline
        while time.perf_counter() + self.step_s < deadline:
            t = time.perf_counter()
            if not self.step():
                break
            self.step_s = max(self.step_s * 0.5, time.perf_counter() - t)
            if progress is not None:
                progress(f"refine: {self.result.iterations} iterations, best {self.cost:.4g} m")
        self.result.time_s = time.perf_counter() - self.t0
        return self.result


class MultiScale:
    """Descents at each knot spacing in turn, cycled until a cycle stops paying.

    Parameters
    ----------
    trajectory : Trajectory
        A valid plan of ``scenario``.
    scenario : Scenario
    params : RefineParams
    reduce : str
    initial : ndarray, optional
        Coefficients of the first descent (at the coarsest scale), e.g. a kick.
    work : Work, optional
        The shared count of gradient evaluations.
    cost : float, optional
        The rating of ``trajectory`` if the caller has it.
    rating : Cost, optional
        The cost minimised (default: the rollout cost with ``reduce``).
    deadline : float, optional
        A ``time.perf_counter()`` time the first descent's gradient stops at.
    repair : bool
        ``trajectory`` may touch obstacles (:class:`Descent`): each stage continues
        from the last iterate until one is valid; a plan still broken when the
        shaping's clearance is annealed away is given up (cost ``inf``).
    """

    def __init__(
        self,
        trajectory: Trajectory,
        scenario: Scenario,
        params: RefineParams,
        reduce: str = "mean",
        initial: np.ndarray | None = None,
        work: Work | None = None,
        cost: float | None = None,
        rating: Cost | None = None,
        deadline: float = np.inf,
        repair: bool = False,
    ) -> None:
        self.scenario, self.params, self.reduce = scenario, params, reduce
        self.rating = rating
        self.work = Work(params.max_iterations) if work is None else work
        self.t0 = time.perf_counter()
        self._stage = 0
        self._cycle_start = None
        self.done = False
        self.descent = Descent(
            trajectory, scenario, params, params.knot_times[0], reduce, initial, self.work, cost,
            rating, deadline, params.shaping.at_stage(0), repair,
        )  # fmt: skip
        r = self.descent.result
        self.result = Refinement(r.trajectory, r.initial_cost, r.cost, start=trajectory)
        self._mark = (0, 0, 0)  # the descent's counts already absorbed
        self._absorb()
        self._cycle_start = self.result.initial_cost

    @property
    def cost(self) -> float:
        """Exact cost of the best plan so far [m]."""
        return self.result.cost

    def _absorb(self) -> None:
        """Add the descent's work since the last call to the result."""
        r, before = self.descent.result, self._mark
        self.result.iterations += r.iterations - before[0]
        self.result.rollouts += r.rollouts - before[1]
        offset = self.descent.t0 - self.t0
        self.result.history += [(t + offset, c) for t, c in r.history[before[2] :]]
        self._mark = (r.iterations, r.rollouts, len(r.history))
        if r.cost < self.result.cost:
            self.result.trajectory, self.result.cost = r.trajectory, r.cost

    def run(self, deadline: float, progress: Callable[[str], None] | None = None) -> Refinement:
        """Refine until converged or ``deadline`` (a ``perf_counter`` time)."""
        times = self.params.knot_times
        while not self.done and time.perf_counter() < deadline:
            if self.work.exhausted:
                self.done = True
                break
            self.descent.run(deadline, progress)
            self._absorb()
            if not self.descent.done:
                break  # out of time
            self._stage += 1
            broken = not np.isfinite(self.result.cost)  # a repair that has not got out
            if self._stage % len(times) == 0 and not broken:  # a cycle ended: did it pay?
                gain = self._cycle_start - self.result.cost
                if gain <= self.params.cycle_tolerance * self._cycle_start:
                    self.done = True
                    break
                self._cycle_start = self.result.cost
            if time.perf_counter() + self.descent.setup_s >= deadline:
                break  # no time to set up the next scale's descent
            kt = times[self._stage % len(times)]
            base = self.descent.current() if broken else self.result.trajectory
            try:
                self.descent = Descent(
                    base, self.scenario, self.params, kt, self.reduce, work=self.work,
                    cost=None if broken else self.result.cost, rating=self.rating,
                    deadline=deadline, shaping=self.params.shaping.at_stage(self._stage),
                    repair=broken,
                )  # fmt: skip
            except TrajectoryError:  # still broken and nothing left to push it out
                self.done = True
                break
            self._mark = (0, 0, 0)
            self._absorb()
        self.result.time_s = time.perf_counter() - self.t0
        return self.result
