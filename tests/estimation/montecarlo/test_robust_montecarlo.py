"""Issue 11 items 1, 8 and 12 (estimation side): bounded memory, finite metrics, checked inputs.

Each test here failed on the code before the fix: the evaluator concatenated every
block's per-step arrays (memory ∝ runs × steps), accepted any ``runs``, wrote NaN
into metrics.json, and the library took bad shapes and matrices silently or with
raw numpy errors.
"""

import dataclasses
import json
import tracemalloc

import numpy as np
import pytest

from estimation import ekf, montecarlo, sensors
from estimation.montecarlo.result import MonteCarloSummary
from estimation.rollout import FilterConfig, covariance_rollout
from planner import registry
from planner.app.cli import main
from planner.evaluation import errors
from planner.evaluation import montecarlo as evaluation
from planner.evaluation.metrics import EvaluationError, evaluation_metrics, non_finite
from planner.problem.filtering import filter_config
from planner.problem.scenario import load_scenario
from planner.problem.trajectory import Trajectory


@pytest.fixture(scope="module")
def thesis():
    scenario = load_scenario("thesis")
    return scenario, registry.get("straight")(scenario, seed=1, time_limit=5.0).trajectory


def _peak_bytes(trajectory, scenario, runs):
    tracemalloc.start()
    try:
        evaluation.evaluate(trajectory, scenario, runs=runs, seed=1)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.slow
def test_memory_does_not_grow_with_runs(thesis):
    # Before: every block's (runs, K+1, N) squared errors were concatenated, so
    # eight blocks took about eight times the memory of one (21 MB more per block here).
    scenario, trajectory = thesis
    one = _peak_bytes(trajectory, scenario, evaluation.BLOCK)
    eight = _peak_bytes(trajectory, scenario, 8 * evaluation.BLOCK)
    assert eight < 1.3 * one, (one, eight)


def _full_result(trajectory, scenario, runs, seed):
    """Every run of ``evaluate``'s blocks in one simulate call (the draws joined)."""
    config = filter_config(scenario)
    children = np.random.SeedSequence(seed).spawn(-(-runs // evaluation.BLOCK))
    parts = [
        montecarlo.draw_noise(
            np.random.default_rng(c),
            min(evaluation.BLOCK, runs - b * evaluation.BLOCK),
            trajectory.steps,
            config.measurement_dim,
            vehicles=trajectory.n_vehicles,
        )
        for b, c in enumerate(children)
    ]
    draws = montecarlo.NoiseDraws(
        *(
            np.concatenate([getattr(d, f) for d in parts])
            for f in ("odometry", "measurement", "initial")
        )
    )
    return montecarlo.simulate(
        trajectory.states,
        trajectory.controls,
        trajectory.moving(),
        trajectory.arrival_step,
        config,
        draws,
        P0=scenario.initial_covariance(),
    )


def test_streamed_statistics_equal_those_of_all_runs_at_once(thesis):
    # Reference: the statistics of one simulate over all runs, computed from the full arrays.
    scenario, trajectory = thesis
    scenario = dataclasses.replace(scenario, initial_cov=(4.0, 4.0, 1e-4) * 2)
    runs = evaluation.BLOCK + 37
    full = _full_result(trajectory, scenario, runs, seed=5)
    ev = evaluation.evaluate(trajectory, scenario, runs=runs, seed=5)
    got = ev.result
    np.testing.assert_allclose(got.final_error(), full.final_error(), rtol=1e-12)
    np.testing.assert_allclose(got.dead_reckoning_error(), full.dead_reckoning_error(), rtol=1e-12)
    nees_full, nees_vehicle = full.nees()
    dof_full, dof_vehicle = full.nees_dof()
    np.testing.assert_allclose(got.nees_full, nees_full, rtol=1e-12)
    np.testing.assert_allclose(got.nees_vehicle, nees_vehicle, rtol=1e-12)
    np.testing.assert_array_equal(got.nees_full_dof, dof_full)
    np.testing.assert_array_equal(got.nees_vehicle_dof, dof_vehicle)
    assert got.block_runs == (evaluation.BLOCK, 37)
    anees_full, anees_vehicle = got.anees()
    np.testing.assert_allclose(anees_full, nees_full.mean(), rtol=1e-12)
    np.testing.assert_allclose(anees_vehicle, nees_vehicle.mean(axis=0), rtol=1e-12)
    for row, dr in enumerate((False, True)):
        rms = [np.sqrt(np.mean(a**2)) for a in full.formation_errors(dr)]
        np.testing.assert_allclose(got.formation_rmse()[row], rms, rtol=1e-12)
    assert got.gated == int(full.gated.sum())
    assert got.runs == runs and ev.metrics["runs"] == runs


def test_summary_merge_checks_its_parts(thesis):
    scenario, trajectory = thesis
    part = evaluation.evaluate(trajectory, scenario, runs=2, seed=1).result
    with pytest.raises(ValueError, match="at least one block summary"):
        MonteCarloSummary.merge([])
    with pytest.raises(ValueError, match="expected 3 runs in all, got 2"):
        MonteCarloSummary.merge(iter([part]), runs=3)
    with pytest.raises(ValueError, match="expected 3 runs in all, got more"):
        MonteCarloSummary.merge([part, part], runs=3)
    assert MonteCarloSummary.merge([part, part]).runs == 4
    other = dataclasses.replace(part, truth=part.truth + 1.0)
    with pytest.raises(ValueError, match="one trajectory"):
        MonteCarloSummary.merge([part, other])
    with pytest.raises(
        ValueError, match=r"expected final errors, vehicle NEES and their dof \(R, 2\)"
    ):
        dataclasses.replace(part, final_errors=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"got \(\(2, 2\), \(2, 2\), \(3, 2\)"):
        dataclasses.replace(part, nees_vehicle=np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"block runs ≥ 1 summing to R = 2, got \(1,\)"):
        dataclasses.replace(part, block_runs=(1,))
    with pytest.raises(ValueError, match=r"block runs ≥ 1 summing to R = 2, got \(0, 2\)"):
        dataclasses.replace(part, block_runs=(0, 2))
    assert MonteCarloSummary.merge([part, part]).block_runs == (2, 2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"runs": errors.MAX_RUNS + 1}, r"runs: expected an integer in \[2, 10000000\]"),
        ({"runs": 1}, r"runs: expected an integer in \[2, "),
        ({"runs": 2.0}, r"runs: expected an integer"),
        ({"keep": evaluation.BLOCK + 1}, r"keep: expected an integer in \[0, 250\]"),
        ({"seed": -1}, r"seed: expected an integer ≥ 0, got -1"),
    ],
)
def test_evaluate_rejects_bad_arguments(thesis, kwargs, match):
    scenario, trajectory = thesis
    with pytest.raises(EvaluationError, match=match):
        evaluation.evaluate(trajectory, scenario, **{"runs": 2, **kwargs})


def test_huge_runs_is_refused_by_the_cli_before_any_work(tmp_path, capsys):
    # Before: --runs 1000000000 was accepted and grew by about 100 MB/s.
    code = main(["--planner", "straight", "--runs", "1000000000", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and not (tmp_path / "o").exists()
    assert err == "error: --runs: expected an integer in [2, 10000000], got 1000000000"


def test_evaluate_rejects_a_trajectory_on_another_clock(thesis):
    scenario, trajectory = thesis
    other = Trajectory(
        dt=0.2,
        states=trajectory.states,
        controls=trajectory.controls,
        arrival_step=trajectory.arrival_step,
        planner="test",
    )
    with pytest.raises(EvaluationError, match=r"scenario's dt = 0.1 s, got dt = 0.2 s"):
        evaluation.evaluate(other, scenario, runs=2)


def test_non_finite_metrics_are_an_error_naming_the_keys(thesis):
    scenario, trajectory = thesis
    ev = evaluation.evaluate(trajectory, scenario, runs=2, seed=1)
    bad = dataclasses.replace(ev.result, nees_full=np.full(2, np.nan))
    with pytest.raises(
        EvaluationError,
        match=r"not finite \(anees\.full, filters\.ekf\.anees\.full\); the noise or initial_cov",
    ):
        evaluation_metrics(bad, trajectory, scenario, ev.predicted_cov, runs=2, seed=1)
    assert list(non_finite({"a": [1.0, {"b": float("inf")}], "c": 2})) == ["a[1].b"]


@pytest.mark.parametrize("variance", ["1e300", "1e150"])
def test_huge_initial_covariance_never_writes_nan(tmp_path, capsys, variance):
    # Before: 15 NaN values in metrics.json (not JSON) and exit 0.  Now either the
    # input is refused in one line, or every value written is a finite number.
    sc = tmp_path / "huge.toml"
    sc.write_text(f"initial_cov = [{variance}, {variance}, 0.01, {variance}, {variance}, 0.01]\n")
    out = tmp_path / "o"
    code = main(["--scenario", str(sc), "--planner", "straight", "--runs", "2", "--out",
                 str(out), "--no-plots", "--quiet"])  # fmt: skip
    err = capsys.readouterr().err.strip()
    refused = code == 2 and len(err.splitlines()) == 1 and "huge.toml" in err and not out.exists()
    assert refused or (code == 0 and _strict_json(out / "metrics.json")), (code, err)


def _strict_json(path):
    """Whether ``path`` parses as JSON without the NaN/Infinity extensions."""

    def refuse(name):
        raise ValueError(name)

    try:
        json.loads(path.read_text(), parse_constant=refuse)
    except ValueError:
        return False
    return True


def test_metrics_json_is_strict_json(tmp_path):
    out = tmp_path / "o"
    assert main(["--planner", "straight", "--runs", "2", "--out", str(out), "--no-plots",
                 "--quiet"]) == 0  # fmt: skip
    assert _strict_json(out / "metrics.json")


def test_anees_bounds_rejects_zero_runs():
    # Before: anees_bounds(0, 6) returned (nan, nan).
    with pytest.raises(ValueError, match=r"expected integer runs ≥ 1 and dof > 0, got 0, 6"):
        montecarlo.anees_bounds(0, 6)
    with pytest.raises(ValueError, match=r"expected a level in \(0, 1\), got 1.5"):
        montecarlo.anees_bounds(10, 6, level=1.5)


# --------------------------------------------------------------------------- simulate's P0
def _tiny_problem():
    suite = sensors.SensorSuite.from_names(("range",))
    config = FilterConfig(dt=0.1, control_cov=np.eye(4) * 1e-2, sensors=suite)
    X = np.array([[0.0, 0.0, 0.0, 0.0, 300.0, 0.0]] * 3)
    X[:, [0, 3]] = [[0.0], [3.0], [6.0]]
    U = np.tile([30.0, 0.0, 30.0, 0.0], (2, 1))
    draws = montecarlo.draw_noise(np.random.default_rng(0), 3, 2, suite.dim)
    return X, U, np.ones((2, 2), dtype=bool), (2, 2), config, draws


@pytest.mark.parametrize(
    ("P0", "match"),
    [
        (np.diag([1.0, 1, 1, 1, 1, -1]), r"positive semi-definite P0, got the eigenvalue -1"),
        (np.eye(6) + np.triu(np.ones((6, 6)), 1), r"symmetric P0, got max \|P0 − P0ᵀ\| = 1"),
        (np.eye(5), r"expected a finite P0 of shape \(6, 6\), got \(5, 5\)"),
        (np.eye(6) * np.nan, r"expected a finite P0"),
    ],
)
def test_simulate_rejects_a_bad_initial_covariance(P0, match):
    # Before: an asymmetric or indefinite P0 was used as it stood (mean error 1.07e4 m).
    X, U, moving, arrival, config, draws = _tiny_problem()
    with pytest.raises(ValueError, match=match):
        montecarlo.simulate(X, U, moving, arrival, config, draws, P0=P0)


def test_simulate_takes_a_semi_definite_initial_covariance_with_round_off():
    X, U, moving, arrival, config, draws = _tiny_problem()
    A = np.random.default_rng(1).standard_normal((6, 3))
    P0 = A @ A.T  # rank 3: eigenvalues ±1e-16 of round-off
    res = montecarlo.simulate(X, U, moving, arrival, config, draws, P0=P0)
    assert np.isfinite(res.final_error()).all()


# --------------------------------------------------------------------------- ekf and rollout
RANGE = sensors.SensorSuite.from_names(("range",))
X6 = np.array([0.0, 0.0, 0.0, 100.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((X6, np.eye(5), np.zeros(4), 0.1, np.eye(4)), r"expected a covariance \(\.\.\., 6, 6\)"),
        ((X6, np.eye(6), np.zeros(4), 0.1, np.eye(3)), r"expected control_cov \(\.\.\., 4, 4\)"),
        ((X6, np.eye(6), np.zeros(3), 0.1, np.eye(4)), r"expected controls \(\.\.\., 4\)"),
    ],
)
def test_ekf_predict_names_the_wrong_shape(args, match):
    # Before: numpy's "matmul: Input operand 1 has a mismatch in its core dimension".
    with pytest.raises(ValueError, match=match):
        ekf.predict(*args)


@pytest.mark.parametrize(
    ("x", "P", "z", "active", "match"),
    [
        (X6, np.eye(5), np.zeros(1), True, r"expected a covariance \(\.\.\., 6, 6\)"),
        (X6, np.eye(6), np.zeros(2), True, r"expected a measurement \(\.\.\., 1\)"),
        (X6, np.eye(6), np.zeros(1), np.ones(3, bool), r"expected active rows broadcastable"),
        (X6[:3], np.eye(3), np.zeros(1), True, r"at least 2 vehicles for the sensors, got 1"),
    ],
)
def test_ekf_update_names_the_wrong_shape(x, P, z, active, match):
    with pytest.raises(ValueError, match=match):
        ekf.update(x, P, z, RANGE, active)


def test_covariance_rollout_names_the_wrong_shape():
    config = FilterConfig(dt=0.1, control_cov=np.eye(4) * 1e-2, sensors=RANGE)
    X = np.tile(X6, (3, 1))
    with pytest.raises(ValueError, match=r"controls \(\.\.\., K, 4\) .* got \(3, 6\) and \(2, 3\)"):
        covariance_rollout(X, np.ones((2, 3)), np.eye(6), config)
    with pytest.raises(ValueError, match=r"expected P0 \(\.\.\., 6, 6\), got \(4, 4\)"):
        covariance_rollout(X, np.ones((2, 4)), np.eye(4), config)
    with pytest.raises(ValueError, match=r"expected moving \(\.\.\., 2, 2\), got \(2, 3\)"):
        covariance_rollout(X, np.ones((2, 4)), np.eye(6), config, np.ones((2, 3), bool))


# --------------------------------------------------------------------------- NEES rank
def test_nees_on_support_is_the_solve_for_a_regular_and_the_pseudo_inverse_for_a_singular_p():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 4, 4))
    P = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(4)
    e = rng.normal(size=(5, 4))
    eps, dof = montecarlo.nees_on_support(e, P)
    assert np.allclose(eps, [ei @ np.linalg.solve(Pi, ei) for ei, Pi in zip(e, P, strict=True)])
    assert dof.tolist() == [4] * 5
    G = rng.normal(size=(5, 4, 2))  # rank 2, errors in its range (as odometry noise makes them)
    Ps = G @ G.transpose(0, 2, 1)
    es = np.einsum("rij,rj->ri", G, rng.normal(size=(5, 2)))
    eps, dof = montecarlo.nees_on_support(es, Ps)
    assert np.allclose(eps, [ei @ np.linalg.pinv(Pi) @ ei for ei, Pi in zip(es, Ps, strict=True)])
    assert dof.tolist() == [2] * 5
    eps, dof = montecarlo.nees_on_support(np.zeros((2, 3)), np.zeros((2, 3, 3)))
    assert eps.tolist() == [0.0, 0.0] and dof.tolist() == [0, 0]


@pytest.mark.parametrize(
    ("planner", "start_x", "dof", "has_nees"),
    [("rrt", 3990.0, 0, False), ("straight", 3998.0, 2, True)],
)
def test_a_vehicle_known_exactly_at_arrival_has_no_nees_not_a_traceback(
    tmp_path, capsys, planner, start_x, dof, has_nees
):
    # Before: np.linalg.solve raised "Singular matrix" (a traceback, exit 1) when a
    # vehicle arrived at step 0 (P = 0) or after one step (rank 2), start known exactly.
    path = tmp_path / "s.toml"
    path.write_text(
        f"[[vehicles]]\nstart = [{start_x}, 0.0, 0.0]\ngoal = [4000.0, 0.0]\n"
        "[[vehicles]]\nstart = [0.0, 300.0, 0.0]\ngoal = [4000.0, 300.0]\n"
        "[planners.rrt]\nmax_iterations = 300\n"
    )
    out = tmp_path / "o"
    args = ["--scenario", str(path), "--planner", planner, "--runs", "20", "--no-plots"]
    args += ["--time-limit", "60"]  # a backstop: the search is bounded by iterations
    assert main([*args, "--quiet", "--out", str(out)]) == 0
    an = json.loads((out / "metrics.json").read_text())["anees"]
    assert an["dof"]["vehicles"] == [dof, 3]
    assert an["dof"]["full"] == 3 + dof
    # a pose known exactly has no NEES (null), one step of odometry gives a rank-2 one
    assert (an["vehicles"][0] is not None) == has_nees
    assert (an["bounds95"]["vehicles"][0] is not None) == has_nees
    assert an["vehicles"][1] > 0 and an["full"] > 0
    assert "Singular" not in capsys.readouterr().err
