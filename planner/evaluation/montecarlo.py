"""Trajectory + Scenario → Monte Carlo metrics (the evaluator every planner feeds).

Runs :func:`estimation.montecarlo.simulate` in fixed blocks of runs, each block
with its own child of ``SeedSequence(seed)``, so the results depend only on the
seed and the number of runs (not on how the work is split) and progress can be
reported between blocks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from estimation import montecarlo
from estimation.montecarlo import MonteCarloResult
from planner.evaluation.metrics import evaluation_metrics
from planner.problem.filtering import filter_config, predicted_covariance
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory

#: Runs per block; fixed so that a seed always yields the same draws.
BLOCK = 250


@dataclass(frozen=True)
class Evaluation:
    """Metrics plus the arrays the figures need."""

    metrics: dict
    result: MonteCarloResult
    predicted_cov: np.ndarray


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
        The plan (also the truth of every run).
    scenario : Scenario
        Noise, sensors, horizon.
    runs : int
        Number of Monte Carlo runs (≥ 2).
    seed : int
        Seed of the noise draws.
    keep : int
        Runs whose full history is kept for figures.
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
    """
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 2:
        raise ValueError(f"runs must be an integer ≥ 2, got {runs!r}")
    config = filter_config(scenario)
    moving = trajectory.moving()
    P0 = scenario.initial_covariance()
    children = np.random.SeedSequence(seed).spawn((runs + BLOCK - 1) // BLOCK)
    parts: list[MonteCarloResult] = []
    for b, child in enumerate(children):
        n = min(BLOCK, runs - b * BLOCK)
        draws = montecarlo.draw_noise(
            np.random.default_rng(child),
            n,
            trajectory.steps,
            config.measurement_dim,
            vehicles=trajectory.n_vehicles,
        )
        parts.append(
            montecarlo.simulate(
                trajectory.states,
                trajectory.controls,
                moving,
                trajectory.arrival_step,
                config,
                draws,
                P0=P0,
                keep=keep if b == 0 else 0,
            )
        )
        if progress is not None:
            progress(n)
    result = _concat(parts)
    P_pred = predicted_covariance(trajectory, scenario)
    metrics = evaluation_metrics(result, trajectory, scenario, P_pred, runs=runs, seed=seed)
    return Evaluation(metrics=metrics, result=result, predicted_cov=P_pred)


#: MonteCarloResult fields that hold one row per run (the rest are shared or run 1's).
_PER_RUN = ("est_arrival", "cov_arrival", "dr_arrival", "est_final", "cov_final",
            "sq_error", "dr_sq_error", "gated")  # fmt: skip


def _concat(parts: list[MonteCarloResult]) -> MonteCarloResult:
    """Join the blocks' results along the run axis."""
    per_run = {k: np.concatenate([getattr(p, k) for p in parts], axis=0) for k in _PER_RUN}
    return replace(parts[0], **per_run)
