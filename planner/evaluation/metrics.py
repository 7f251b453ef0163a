"""metrics.json: the one place that assembles it, for the CLI, the benchmark and the examples.

The keys are public (the output contract, docs/outputs.md: add keys, never rename):

- the run: ``planner``, ``scenario``, ``seed``, ``runs``, ``solved``, ``planning_time_s``;
- the plan: ``arrival_time_s`` [per vehicle], ``deadline_met``,
  ``predicted_final_rmse`` [per vehicle];
- the Monte Carlo: ``final_error`` and ``dead_reckoning_final_error`` [per vehicle:
  ``mean``, ``var``, ``rmse``, ``p50``, ``p95``, m], ``anees``, ``gated_updates``,
  ``formation_error``;
- per estimator: ``filters`` — ``{NAME: {coordinates, final_error_mean, final_error_rmse,
  anees, bound_final_rmse?}, "smoother": null}`` (the scenario's filter; the
  posterior Cramér–Rao bound when asked, :mod:`estimation.bound`; ``smoother``
  is filled by the batch smoother when it is run, ``null`` otherwise);
- the setting: ``noise``, ``measurements``, ``plan_info`` (the planner's JSON-able extras).

A plan that was not accepted still gets the run and plan keys, plus
``violations`` (why it was rejected), so that benchmarks can tabulate failures.

Every number in it is finite (``json.dumps(..., allow_nan=False)`` holds): statistics
that overflow raise :class:`EvaluationError` naming the keys, instead of writing
``NaN``, which is not JSON.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import asdict
from typing import TYPE_CHECKING, Any

import numpy as np

from estimation import layout
from estimation.montecarlo import anees_bounds
from estimation.montecarlo.result import MonteCarloSummary
from planner.evaluation.errors import EvaluationError
from planner.problem.filtering import predicted_covariance
from planner.problem.scenario import Scenario
from planner.problem.trajectory import Trajectory
from planner.registry import PlanResult

if TYPE_CHECKING:
    from planner.evaluation.montecarlo import Evaluation

__all__ = [
    "EvaluationError",
    "evaluation_metrics",
    "non_finite",
    "plan_metrics",
    "predicted_final_rmse",
]


def non_finite(value: Any, key: str = "") -> Iterator[str]:
    """Dotted keys (``final_error[0].mean``) of the floats in ``value`` that are NaN or ±inf."""
    if isinstance(value, float) and not math.isfinite(value):
        yield key
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from non_finite(v, f"{key}.{k}" if key else str(k))
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            yield from non_finite(v, f"{key}[{i}]")


def predicted_final_rmse(
    trajectory: Trajectory, scenario: Scenario, covariance: np.ndarray | None = None
) -> list[float]:
    """Predicted position RMSE of each vehicle at its own arrival [m].

    ``√(Pxx + Pyy)`` of vehicle i at step ``arrival_step[i]`` of the noise-free
    covariance rollout along the plan (:func:`estimation.layout.position_rmse`).

    Parameters
    ----------
    trajectory : Trajectory
    scenario : Scenario
    covariance : ndarray, shape (K+1, 3N, 3N), optional
        The rollout, if already computed (:func:`~planner.problem.filtering.predicted_covariance`).
    """
    P = predicted_covariance(trajectory, scenario) if covariance is None else covariance
    if trajectory.team is None:
        rmse = layout.position_rmse(P[np.asarray(trajectory.arrival_step)])  # (N, N)
        return [float(rmse[i, i]) for i in range(len(trajectory.arrival_step))]
    team = trajectory.team  # per vehicle: √ of the sum of its position variances (2-D or 3-D)
    return [
        float(np.sqrt(sum(P[a, p, p] for p in team.position_idx(i))))
        for i, a in enumerate(trajectory.arrival_step)
    ]


def error_stats(err: np.ndarray) -> list[dict[str, float]]:
    """Per-vehicle ``mean``, ``var``, ``rmse``, ``p50``, ``p95`` of errors (runs, N) [m]."""
    return [
        {
            "mean": float(e.mean()),
            "var": float(e.var()),
            "rmse": float(np.sqrt(np.mean(e**2))),
            "p50": float(np.percentile(e, 50)),
            "p95": float(np.percentile(e, 95)),
        }
        for e in err.T
    ]


def _formation(result: MonteCarloSummary) -> dict[str, list[float]]:
    """RMS common-mode and relative final errors, ``[EKF, dead reckoning]`` [m]."""
    rms = result.formation_rmse()  # rows [EKF, DR], columns [common, relative]
    return {"common_rmse": [float(v) for v in rms[:, 0]],
            "relative_rmse": [float(v) for v in rms[:, 1]]}  # fmt: skip


def evaluation_metrics(
    result: MonteCarloSummary,
    trajectory: Trajectory,
    scenario: Scenario,
    covariance: np.ndarray,
    *,
    runs: int,
    seed: int,
    bound: bool = False,
) -> dict[str, Any]:
    """The evaluator's part of metrics.json: plan timing, predicted and Monte Carlo errors.

    Parameters
    ----------
    result : MonteCarloSummary
        All runs.
    trajectory : Trajectory
        The evaluated plan.
    scenario : Scenario
    covariance : ndarray, shape (K+1, 3N, 3N)
        Predicted covariance along the plan.
    runs, seed : int
        As passed to the evaluation.
    bound : bool
        Add the posterior Cramér–Rao bound of each vehicle's final position
        (``filters.NAME.bound_final_rmse``).

    Raises
    ------
    EvaluationError
        A statistic is not finite (it names the keys).
    """
    anees_full, anees_vehicle = result.anees()
    dof_full, dof_vehicle = result.mean_dof()
    metrics = {
        "runs": runs,
        "seed": seed,
        "arrival_time_s": list(trajectory.arrival_time),
        "deadline_met": trajectory.deadline_met(scenario),
        "final_error": error_stats(result.final_error()),
        "predicted_final_rmse": predicted_final_rmse(trajectory, scenario, covariance),
        "dead_reckoning_final_error": error_stats(result.dead_reckoning_error()),
        "anees": _anees(
            runs, (anees_full, dof_full), list(zip(anees_vehicle, dof_vehicle, strict=True))
        ),
        "gated_updates": int(result.gated),
        "formation_error": _formation(result),
    }
    metrics["filters"] = {
        scenario.filter_kind: filter_entry(result, trajectory, scenario, metrics["anees"], bound),
        "smoother": None,
    }
    bad = list(non_finite(metrics))
    if bad:
        shown = ", ".join(bad[:3]) + (f" and {len(bad) - 3} more" if len(bad) > 3 else "")
        raise EvaluationError(
            f"{scenario.source}: the Monte Carlo statistics are not finite ({shown}); "
            "the noise or initial_cov values are outside the numerically safe range"
        )
    return metrics


def filter_entry(
    result: MonteCarloSummary,
    trajectory: Trajectory,
    scenario: Scenario,
    anees: dict[str, Any],
    bound: bool,
) -> dict[str, Any]:
    """One filter's block: its error coordinates, final errors [m], ANEES, and the bound.

    ``anees`` is the :func:`_anees` entry of the same runs (taken in the filter's
    own coordinates); ``bound_final_rmse`` is ``√(tr B_pp)`` of the posterior
    Cramér–Rao bound at each arrival [m] (:mod:`estimation.bound`).
    """
    from estimation import filters

    err = result.final_error()
    out: dict[str, Any] = {
        "coordinates": filters.get(scenario.filter_kind).coordinates,
        "final_error_mean": [float(v) for v in err.mean(axis=0)],
        "final_error_rmse": [float(v) for v in np.sqrt((err**2).mean(axis=0))],
        "anees": anees,
    }
    if bound:
        from estimation.bound import final_position_bound, posterior_crb
        from planner.problem.derived import derive

        config = derive(scenario).config
        B = posterior_crb(trajectory.states, trajectory.controls,
                          scenario.initial_covariance(), config, trajectory.moving())  # fmt: skip
        out["bound_final_rmse"] = final_position_bound(B, trajectory.arrival_step, config.team)
    return out


def jsonable_info(info: dict[str, Any]) -> dict[str, Any]:
    """The planner extras that JSON can hold (the tree, kept for the figure, is dropped)."""
    out = {}
    for key, value in info.items():
        if key == "tree":
            continue
        try:
            json.dumps(value)
        except TypeError:
            continue
        out[key] = value
    return out


def _anees(runs: int, full: tuple, vehicles: list[tuple]) -> dict[str, Any]:
    """The ``anees`` entry: values, their degrees of freedom and 95% chi-square bounds.

    ``dof`` is the rank of the covariance (:meth:`MonteCarloResult.nees_dof`),
    ``3N`` and ``3`` unless a state is known exactly; a NEES with no degree of
    freedom (a pose known exactly at its arrival) is ``null``, as are its bounds.
    """

    def one(value: float, dof: float) -> tuple[float | None, list[float] | None]:
        if dof == 0:
            return None, None
        return float(value), list(anees_bounds(runs, dof))

    full_value, full_bounds = one(*full)
    per = [one(v, d) for v, d in vehicles]
    return {
        "full": full_value,
        "vehicles": [v for v, _ in per],
        "dof": {"full": float(full[1]), "vehicles": [float(d) for _, d in vehicles]},
        "bounds95": {
            "full": full_bounds,
            "vehicle": list(anees_bounds(runs, layout.STATE_PER_VEHICLE)),
            "vehicles": [b for _, b in per],
        },
    }


def plan_metrics(
    planner: str,
    scenario: Scenario,
    seed: int,
    plan: PlanResult,
    evaluation: Evaluation | None = None,
) -> dict[str, Any]:
    """The metrics.json mapping of one plan (and its Monte Carlo evaluation, if any).

    Parameters
    ----------
    planner : str
        Registered planner name.
    scenario : Scenario
    seed : int
        Seed of planner and noise.
    plan : PlanResult
        What the planner returned.
    evaluation : Evaluation, optional
        :func:`~planner.evaluation.montecarlo.evaluate` of ``plan.trajectory``;
        without it only the run and plan keys are filled.
    """
    out: dict[str, Any] = {
        "planner": planner,
        "scenario": scenario.name,
        "filter": scenario.filter_kind,
        "seed": seed,
        "runs": 0,
        "solved": bool(plan.solved),
        "planning_time_s": plan.planning_time_s,
    }
    if evaluation is not None:
        out.update({k: v for k, v in evaluation.metrics.items() if k not in ("runs", "seed")})
        out["runs"] = evaluation.metrics["runs"]
    elif plan.trajectory is not None:
        out["arrival_time_s"] = list(plan.trajectory.arrival_time)
        out["deadline_met"] = plan.trajectory.deadline_met(scenario)
        out["predicted_final_rmse"] = predicted_final_rmse(plan.trajectory, scenario)
    if not plan.solved:
        out["violations"] = list(plan.info.get("violations", []))
    out["noise"] = asdict(scenario.noise)
    out["measurements"] = list(scenario.sensors.measurements)
    out["plan_info"] = jsonable_info(plan.info)
    return out
