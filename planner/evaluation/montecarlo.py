"""Trajectory + Scenario → Monte Carlo metrics (the evaluator every planner feeds).

Runs :func:`estimation.montecarlo.simulate` in fixed blocks of :data:`BLOCK`
runs, each block with its own child of ``SeedSequence(seed)``, so the results
depend only on the seed and the number of runs (not on how the work is split)
and progress can be reported between blocks.  Each block is reduced to its
:class:`~estimation.montecarlo.result.MonteCarloSummary` as soon as it is done,
and its per-step arrays and noise draws are dropped: the memory is that of one
block plus 16 N bytes a run (the final errors, which the percentiles need), so
``runs`` is bounded by :data:`MAX_RUNS` (0.32 GB of final errors for two vehicles).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from estimation import montecarlo
from estimation.montecarlo.result import MonteCarloSummary
from planner.evaluation.errors import EvaluationError
from planner.evaluation.metrics import evaluation_metrics
from planner.problem.filtering import filter_config, predicted_covariance
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory

#: Runs per block; fixed so that a seed always yields the same draws.
BLOCK = 250
#: Most runs one evaluation takes: the per-run final errors it keeps are 16 N bytes a run.
MAX_RUNS = 10_000_000


@dataclass(frozen=True)
class Evaluation:
    """Metrics plus the arrays the figures need."""

    metrics: dict
    result: MonteCarloSummary
    predicted_cov: np.ndarray


def check_runs(runs: object, name: str = "runs") -> int:
    """``runs`` if it is an integer in [2, :data:`MAX_RUNS`].

    Raises
    ------
    EvaluationError
        Otherwise (a ``ValueError``), the message starting with ``name``.
    """
    if (
        isinstance(runs, bool)
        or not isinstance(runs, int | np.integer)
        or not (2 <= runs <= MAX_RUNS)
    ):
        raise EvaluationError(f"{name}: expected an integer in [2, {MAX_RUNS}], got {runs!r}")
    return int(runs)


def evaluate(
    trajectory: Trajectory,
    scenario: Scenario,
    runs: int = 1000,
    seed: int = 1,
    keep: int = 1,
    progress: Callable[[int], None] | None = None,
) -> Evaluation:
    """Monte Carlo evaluation of ``trajectory`` on ``scenario``.

    Parameters
    ----------
    trajectory : Trajectory
        The plan (also the truth of every run); its ``dt`` must be the scenario's.
    scenario : Scenario
        Noise, sensors, horizon.
    runs : int
        Number of Monte Carlo runs, 2 to :data:`MAX_RUNS`.
    seed : int
        Seed of the noise draws (≥ 0).
    keep : int
        Runs whose full history is kept for figures (at most :data:`BLOCK`).
    progress : callable, optional
        Called with the number of runs just completed, after each block.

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
    blocks = _blocks(trajectory, scenario, runs, int(seed), keep, progress)
    result = MonteCarloSummary.merge(blocks, runs=runs)
    P_pred = predicted_covariance(trajectory, scenario)
    metrics = evaluation_metrics(result, trajectory, scenario, P_pred, runs=runs, seed=seed)
    return Evaluation(metrics=metrics, result=result, predicted_cov=P_pred)


def _blocks(
    trajectory: Trajectory,
    scenario: Scenario,
    runs: int,
    seed: int,
    keep: int,
    progress: Callable[[int], None] | None,
) -> Iterator[MonteCarloSummary]:
    """Simulate the runs block by block, yielding each block's summary as it is done.

    Block b draws its noise from child b of ``SeedSequence(seed)``; its per-step
    arrays and draws are dropped before the next block is drawn.
    """
    config = filter_config(scenario)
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
        summary = block.summary()
        del block
        if progress is not None:
            progress(n)
        yield summary
