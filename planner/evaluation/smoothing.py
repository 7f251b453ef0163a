"""The batch smoother on a plan's Monte Carlo runs: the ``filters.smoother`` block of metrics.json.

The smoother (:func:`estimation.smoother.smooth_montecarlo`, GTSAM) sees the
same noisy odometry and measurements as the first runs of
:func:`planner.evaluation.montecarlo.evaluate` with the same ``runs`` and
``seed``: block 0 of that evaluation draws its noise from child 0 of
``SeedSequence(seed)``, ``min(BLOCK, runs)`` runs at once, and the smoother takes
the first ``smoother_runs`` of those draws.  It is slower than the filters, so
it runs on a subset (about 50 runs).  Needs ``coopnav[smoother]``.
"""

from __future__ import annotations

import numpy as np

from estimation import montecarlo
from planner.evaluation.errors import EvaluationError
from planner.evaluation.metrics import error_stats
from planner.evaluation.montecarlo import BLOCK
from planner.problem.derived import derive


def check_smoother_runs(
    smoother_runs: int, runs: int, name: str = "smoother_runs", scenario=None
) -> int:
    """``smoother_runs`` if the evaluation's first block has that many runs.

    The smoother sees block 0's draws, ``min(runs, BLOCK)`` runs; with
    ``scenario``, its team must also be the smoother's planar problem
    (:func:`estimation.smoother.planar_team`: unicycles, beacons at their altitude).

    Raises
    ------
    EvaluationError
        ``smoother_runs`` < 1 or more than that, or a team the smoother cannot
        take (the message starts with ``name``).
    """
    if scenario is not None:
        from estimation.smoother import planar_team

        config = derive(scenario).config
        try:
            planar_team(config.team, config.sensors)
        except ValueError as e:
            raise EvaluationError(f"{name}: {e}") from None
    most = min(int(runs), BLOCK)
    if not 1 <= smoother_runs <= most:
        raise EvaluationError(
            f"{name}: expected 1 to {most} (the first min(runs, {BLOCK}) of the Monte Carlo's "
            f"runs; runs = {runs}), got {smoother_runs}"
        )
    return int(smoother_runs)


def smooth_runs(
    trajectory,
    scenario,
    runs: int,
    seed: int,
    smoother_runs: int = 50,
    starts=None,
    max_iterations: int = 100,
    posterior_mean: bool = False,
    modes: bool = False,
) -> dict:
    """:func:`~estimation.smoother.smooth_montecarlo` on the first runs of the evaluation.

    ``runs`` and ``seed`` are the evaluation's (they fix its draws); ``starts``
    the smoother's initial guesses (default the scenario filter's estimates),
    ``max_iterations`` LM's cap per start; ``posterior_mean`` adds the posterior
    mean of the final poses (:mod:`estimation.posterior_mean`), over every mode
    the starts reach with ``modes`` (:func:`estimation.smoother.smooth_montecarlo`).
    """
    from estimation.smoother import smooth_montecarlo

    check_smoother_runs(smoother_runs, runs, scenario=scenario)
    config = derive(scenario).config
    (child,) = np.random.SeedSequence(int(seed)).spawn(1)
    draws = montecarlo.draw_noise(np.random.default_rng(child), min(BLOCK, int(runs)),
                                  trajectory.steps, config.measurement_dim,
                                  vehicles=trajectory.n_vehicles)  # fmt: skip
    return smooth_montecarlo(trajectory.states, trajectory.controls, trajectory.moving(),
                             trajectory.arrival_step, config, draws,
                             scenario.initial_covariance(), runs=smoother_runs,
                             starts=starts, max_iterations=max_iterations,
                             posterior_mean=posterior_mean, modes=modes)  # fmt: skip


def smoother_entry(trajectory, scenario, runs: int, seed: int, smoother_runs: int = 50) -> dict:
    """The ``filters.smoother`` block of metrics.json.

    The smoother's final errors [m] and ANEES (Pose2 tangent coordinates, 3N
    dof), the scenario filter's final errors on the same runs, and
    ``posterior_mean``: the posterior mean's final errors [m] and ANEES (state
    coordinates, 3N dof; :mod:`estimation.posterior_mean`).
    """
    out = smooth_runs(trajectory, scenario, runs, seed, smoother_runs, posterior_mean=True)
    return {
        "runs": out["runs"],
        "coordinates": out["coordinates"],
        "final_error": error_stats(out["final_error"]),
        "filter_final_error_same_runs": error_stats(out["filter_final_error"]),
        "anees": out["anees"],
        "anees_dof": out["nees_dof"],
        "posterior_mean": {
            "coordinates": out["posterior_mean_coordinates"],
            "final_error": error_stats(out["posterior_mean_final_error"]),
            "anees": out["posterior_mean_anees"],
            "anees_dof": out["nees_dof"],
        },
    }


def sweep_final_error(trajectory, scenario, runs: int, seed: int, smoother_runs: int = 50) -> float:
    """The smoother's mean final error [m] on the first ``smoother_runs`` runs of an evaluation.

    ``runs`` and ``seed`` are the evaluation's (:mod:`examples.filter_sweep` calls it).
    """
    out = smooth_runs(trajectory, scenario, runs, seed, smoother_runs)
    return float(out["mean_final_error"])
