"""The smoother block of metrics.json sees the evaluation's own noise."""

from pathlib import Path

import numpy as np
import pytest

from planner import load_scenario
from planner.evaluation.errors import EvaluationError
from planner.evaluation.montecarlo import evaluate
from planner.evaluation.smoothing import check_smoother_runs, smooth_runs, smoother_entry
from planner.families import make_family


def test_the_smoother_runs_are_within_the_first_block():
    # the smoother sees block 0 of the evaluation: at most min(runs, 250) runs, not silently fewer
    assert check_smoother_runs(20, 20) == 20 and check_smoother_runs(250, 1000) == 250
    for n, runs in ((21, 20), (251, 1000), (0, 20)):
        with pytest.raises(EvaluationError, match=r"^--smoother-runs: expected 1 to \d+ .* got"):
            check_smoother_runs(n, runs, "--smoother-runs")


def test_the_smoother_refuses_a_team_it_cannot_take_before_any_work():
    # before: --smoother-runs on an airplane team was a traceback after the Monte Carlo
    air = load_scenario(Path(__file__).parents[3] / "examples" / "scenarios" / "air_pair.toml")
    says = r"^--smoother-runs: the smoother is planar \(Pose2\); vehicle 1 is a 'dubins-airplane'"
    with pytest.raises(EvaluationError, match=says):
        check_smoother_runs(2, 20, "--smoother-runs", air)
    assert check_smoother_runs(2, 20, "--smoother-runs", load_scenario("thesis")) == 2


@pytest.mark.slow
def test_the_smoother_runs_on_the_evaluations_draws():
    pytest.importorskip("gtsam")
    sc = load_scenario("thesis")
    traj, _ = make_family("straight", sc)
    ev = evaluate(traj, sc, runs=20, seed=3)
    out = smooth_runs(traj, sc, runs=20, seed=3, smoother_runs=1)
    # the filter's final errors on the smoothed run are the evaluation's run 0, bit for bit
    np.testing.assert_array_equal(out["filter_final_error"][0], ev.result.final_error()[0])
    assert out["final_error"].shape == (1, 2) and np.isfinite(out["final_error"]).all()
    block = smoother_entry(traj, sc, runs=20, seed=3, smoother_runs=1)
    assert block["runs"] == 1 and len(block["final_error"]) == 2
    assert len(block["posterior_mean"]["final_error"]) == 2 and block["posterior_mean"]["anees"] > 0
