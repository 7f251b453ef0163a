"""Trajectory + Scenario → Monte Carlo metrics and per-run arrays (the evaluator of every plan).

Runs :func:`estimation.montecarlo.simulate` in fixed blocks of :data:`BLOCK`
runs, each block with its own child of ``SeedSequence(seed)``, so the results
depend only on the seed and the number of runs (not on how the work is split)
and progress can be reported between blocks.  Each block is reduced to its
:class:`~estimation.montecarlo.result.MonteCarloSummary` as soon as it is done,
and its per-step arrays and noise draws are dropped: the memory is that of one
block plus ``(3N + 1) · 8 + N + 1`` bytes a run (the final errors, which the
percentiles need, and the NEES with their degrees of freedom: 59 bytes for two
vehicles), so ``runs`` is bounded by
:data:`planner.evaluation.errors.MAX_RUNS` (0.6 GB for two vehicles).

**Per-run arrays** (:meth:`Evaluation.run_arrays`, ``plan.py``'s ``runs.npz``):
every run's final errors and NEES, from which ``metrics.json``'s ``final_error``,
``dead_reckoning_final_error`` and ``anees`` follow (the method's docstring says
how).

**Which runs share their noise.**  Run ``r`` is run ``j = r mod BLOCK`` of block
``b = r // BLOCK``, which holds ``n_b = min(BLOCK, runs − b · BLOCK)`` runs.  Block
``b`` draws from ``default_rng(SeedSequence(seed).spawn(…)[b])`` (child ``b``
whatever the trajectory), in one fixed order
(:func:`~estimation.montecarlo.draw_noise`), each array filled in C order:
``(n_b, K, 2N)`` odometry draws, then ``(n_b, K, m)`` measurement draws, then
``(n_b, 3N)`` initial errors.  Run ``r``'s draws are therefore slices of one
stream: its odometry at offset ``j · K · 2N``, its measurements at
``n_b · K · 2N + j · K · m``, its initial error at ``n_b · K · (2N + m) + j · 3N``.
So, for two evaluations with the same ``seed`` and :data:`BLOCK`:

- run ``r`` gets **the same standard-normal draws**, all three kinds, if and only
  if (barring coincidences of the stream) the trajectories have the same number
  of steps ``K``, vehicles ``N`` and measurement rows ``m`` and run ``r``'s block
  holds as many runs ``n_b`` in both: for every run when ``runs`` is the same, and
  for every run of a block that is full in both otherwise;
- its **odometry draws** alone are shared whenever ``K`` and ``N`` agree, whatever
  ``m`` and ``runs``; its measurement draws and initial errors need ``n_b`` and
  ``m`` to agree as well;
- with another ``K`` or ``N`` no run's draws are the same, beyond the start of
  the odometry of each block's first run (offset 0 in both streams).

Identical draws are identical noise only where both plans use them alike: the
odometry draws are scaled by the scenario's control noise and zeroed while a
vehicle holds after its arrival, the measurement draws by the sensor sigmas, and
a row out of range is not used, so the noise realised along two plans differs
where their arrival steps or ranges differ.  ``runs.npz`` records ``seed``,
``runs``, ``block``, ``steps``, ``vehicles``, ``measurement_rows`` and
``arrival_step`` so that a paired comparison can check these conditions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from estimation import montecarlo
from estimation.montecarlo.result import MonteCarloSummary
from estimation.rollout import FilterConfig
from planner.evaluation.errors import EvaluationError, check_runs
from planner.evaluation.metrics import evaluation_metrics
from planner.problem.derived import derive
from planner.problem.filtering import predicted_covariance
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory

#: Runs per block; fixed so that a seed always yields the same draws.
BLOCK = 250


@dataclass(frozen=True)
class Evaluation:
    """Metrics plus the arrays the figures and ``runs.npz`` need.

    Attributes
    ----------
    metrics : dict
        The evaluator's part of ``metrics.json`` (:func:`evaluate`).
    result : MonteCarloSummary
        All runs.
    predicted_cov : ndarray, shape (K+1, 3N, 3N)
        Predicted covariance along the plan.
    seed : int
        Seed of the noise draws.
    steps, measurement_rows : int
        The trajectory's steps K and the sensor suite's rows m: with ``seed``,
        the runs and :data:`BLOCK` they fix every run's draws (module docstring).
    """

    metrics: dict
    result: MonteCarloSummary
    predicted_cov: np.ndarray
    seed: int
    steps: int
    measurement_rows: int

    def run_arrays(self) -> dict[str, np.ndarray]:
        """The per-run arrays of ``runs.npz``, numeric only (no pickled objects).

        ========================  ================  =======  ===============================
        key                       shape             dtype    meaning
        ========================  ================  =======  ===============================
        ``seed``                  ()                uint64   seed of the noise draws
        ``runs``                  ()                int64    R
        ``block``                 ()                int64    runs per block (:data:`BLOCK`)
        ``steps``                 ()                int64    K
        ``vehicles``              ()                int64    N
        ``measurement_rows``      ()                int64    m
        ``arrival_step``          (N,)              int64    each vehicle's arrival step
        ``run``                   (R,)              int64    run index r = 0 … R−1
        ``final_error``           (R, N)            float64  EKF ‖p̂i − pi‖ at vehicle i's
                                                             arrival [m]
        ``dead_reckoning_error``  (R, N)            float64  the same, dead reckoning on the
                                                             same draws [m]
        ``nees_full``             (R,)              float64  NEES of the full state at step K
        ``nees_full_dof``         (R,)              int8     its degrees of freedom
        ``nees_vehicle``          (R, N)            float64  NEES of vehicle i's pose at its
                                                             arrival
        ``nees_vehicle_dof``      (R, N)            int8     their degrees of freedom
        ========================  ================  =======  ===============================

        A NEES with 0 degrees of freedom (a state known exactly) is NaN.  The
        metrics follow: ``final_error[i]`` and ``dead_reckoning_final_error[i]``
        are the mean, ``var`` (ddof 0), RMSE and the 50th and 95th percentiles
        (numpy's linear interpolation) of column i; ``anees.full`` is
        ``nansum(nees_full) / R`` and ``anees.vehicles[i]``
        ``nansum(nees_vehicle[:, i]) / R`` (``null`` when every run of it has 0
        dof); ``anees.dof`` are the means of the dof arrays.
        """
        res = self.result
        return {
            "seed": np.array(self.seed, dtype=np.uint64),
            "runs": np.array(res.runs, dtype=np.int64),
            "block": np.array(BLOCK, dtype=np.int64),
            "steps": np.array(self.steps, dtype=np.int64),
            "vehicles": np.array(res.vehicles, dtype=np.int64),
            "measurement_rows": np.array(self.measurement_rows, dtype=np.int64),
            "arrival_step": np.array(res.arrival_step, dtype=np.int64),
            "run": np.arange(res.runs, dtype=np.int64),
            "final_error": res.final_error(),
            "dead_reckoning_error": res.dead_reckoning_error(),
            "nees_full": np.where(res.nees_full_dof > 0, res.nees_full, np.nan),
            "nees_full_dof": res.nees_full_dof,
            "nees_vehicle": np.where(res.nees_vehicle_dof > 0, res.nees_vehicle, np.nan),
            "nees_vehicle_dof": res.nees_vehicle_dof,
        }


def evaluate(
    trajectory: Trajectory,
    scenario: Scenario,
    runs: int = 1000,
    seed: int = 1,
    keep: int = 1,
    progress: Callable[[int], None] | None = None,
    bound: bool = False,
) -> Evaluation:
    """Monte Carlo evaluation of ``trajectory`` on ``scenario``.

    Parameters
    ----------
    trajectory : Trajectory
        The plan (also the truth of every run); its ``dt`` must be the scenario's.
    scenario : Scenario
        Noise, sensors, horizon.
    runs : int
        Number of Monte Carlo runs, 2 to :data:`~planner.evaluation.errors.MAX_RUNS`.
    seed : int
        Seed of the noise draws (≥ 0).
    keep : int
        Runs whose full history is kept for figures (at most :data:`BLOCK`).
    progress : callable, optional
        Called with the number of runs just completed, after each block.
    bound : bool
        Also the posterior Cramér–Rao bound (``metrics["filters"]``).

    Returns
    -------
    Evaluation
        ``metrics`` holds the evaluator's part of ``metrics.json``:
        ``runs``, ``seed``, ``arrival_time_s``, ``deadline_met``, ``final_error``,
        ``predicted_final_rmse``, ``dead_reckoning_final_error``, ``anees``,
        ``gated_updates``, ``formation_error``
        (:func:`~planner.evaluation.metrics.evaluation_metrics`).

    Raises
    ------
    EvaluationError
        Bad ``runs``, ``seed`` or ``keep``, a trajectory on another clock than the
        scenario, or statistics that are not finite (the scenario's noise or
        initial covariance outside the numerically safe range).
    """
    runs = check_runs(runs)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise EvaluationError(f"seed: expected an integer ≥ 0, got {seed!r}")
    if isinstance(keep, bool) or not isinstance(keep, int | np.integer) or not 0 <= keep <= BLOCK:
        raise EvaluationError(f"keep: expected an integer in [0, {BLOCK}], got {keep!r}")
    if not math.isclose(trajectory.dt, scenario.dt, rel_tol=1e-9):
        raise EvaluationError(
            f"expected a trajectory with the scenario's dt = {scenario.dt:g} s, "
            f"got dt = {trajectory.dt:g} s"
        )
    config = derive(scenario).config
    blocks = _blocks(trajectory, scenario, config, runs, int(seed), keep, progress)
    result = MonteCarloSummary.merge(blocks, runs=runs)
    P_pred = predicted_covariance(trajectory, scenario)
    metrics = evaluation_metrics(
        result, trajectory, scenario, P_pred, runs=runs, seed=seed, bound=bound
    )
    return Evaluation(
        metrics=metrics,
        result=result,
        predicted_cov=P_pred,
        seed=int(seed),
        steps=trajectory.steps,
        measurement_rows=config.measurement_dim,
    )


def _blocks(
    trajectory: Trajectory,
    scenario: Scenario,
    config: FilterConfig,
    runs: int,
    seed: int,
    keep: int,
    progress: Callable[[int], None] | None,
) -> Iterator[MonteCarloSummary]:
    """Simulate the runs block by block, yielding each block's summary as it is done.

    Block b draws its noise from child b of ``SeedSequence(seed)``; its per-step
    arrays and draws are dropped before the next block is drawn.
    """
    moving = trajectory.moving()
    P0 = scenario.initial_covariance()
    root = np.random.SeedSequence(seed)
    for start in range(0, runs, BLOCK):
        n = min(BLOCK, runs - start)
        # spawn(1) per block yields the same children as one spawn(blocks) up front.
        (child,) = root.spawn(1)
        draws = montecarlo.draw_noise(
            np.random.default_rng(child),
            n,
            trajectory.steps,
            config.measurement_dim,
            vehicles=trajectory.n_vehicles,
            team=None if scenario.is_planar else config.team,
        )
        block = montecarlo.simulate(
            trajectory.states,
            trajectory.controls,
            moving,
            trajectory.arrival_step,
            config,
            draws,
            P0=P0,
            keep=keep if start == 0 else 0,
        )
        del draws
        try:
            summary = block.summary()
        except np.linalg.LinAlgError:  # NEES of a covariance that overflowed
            raise EvaluationError(
                f"{scenario.source}: the filter's covariance is not finite, its linearisation "
                "is broken: the noise or initial_cov is beyond the limits the scenario reader "
                "checks (planner.problem.scenario.noise_limits)"
            ) from None
        del block
        if progress is not None:
            progress(n)
        yield summary
