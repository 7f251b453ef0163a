"""Issue 10 item 2: plan.py's runs.npz, every run's final errors and NEES.

metrics.json must follow from runs.npz (error statistics and ANEES to 1e-12
relative), the file belongs to the output set (written with --no-plots, replaced
by the next run), and its run index pairs runs of two plans on the same noise
draws exactly as the evaluator's module docstring states.
"""

import dataclasses
import json

import numpy as np
import pytest

from estimation.montecarlo import anees_bounds
from planner import registry
from planner.app.cli import main
from planner.evaluation import montecarlo as evaluation
from planner.problem.filtering import filter_config
from planner.problem.scenario import load_scenario
from planner.problem.trajectory import Trajectory

RTOL = 1e-12

#: Vehicle 1 starts in its goal disk with no initial_cov: its pose is known exactly
#: at its arrival (step 0), a NEES with 0 degrees of freedom.
KNOWN_AT_ARRIVAL = (
    "[[vehicles]]\nstart = [3990.0, 0.0, 0.0]\ngoal = [4000.0, 0.0]\n"
    "[[vehicles]]\nstart = [0.0, 300.0, 0.0]\ngoal = [4000.0, 300.0]\n"
    "[planners.rrt]\nmax_iterations = 300\n"
)


def _plan(out, scenario, planner, runs, *extra):
    args = ["--scenario", scenario, "--planner", planner, "--runs", str(runs), "--out", str(out)]
    args += ["--time-limit", "60", "--quiet", *extra]  # the time limit is a backstop only
    assert main(args) == 0


def _load(out):
    with np.load(out / "runs.npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _close(got, expected):
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=0.0)


@pytest.fixture(scope="module", params=["thesis-straight", "known-at-arrival-rrt"])
def written(request, tmp_path_factory):
    """(scenario source, arrays of runs.npz, metrics.json, trajectory.json) of one plan.py run."""
    tmp = tmp_path_factory.mktemp("runs")
    if request.param == "thesis-straight":
        source, planner, runs = "thesis", "straight", evaluation.BLOCK + 37  # a partial block
    else:
        (tmp / "s.toml").write_text(KNOWN_AT_ARRIVAL)
        source, planner, runs = str(tmp / "s.toml"), "rrt", 20
    _plan(tmp / "o", source, planner, runs, "--seed", "7", "--no-plots")
    metrics = json.loads((tmp / "o" / "metrics.json").read_text())
    trajectory = json.loads((tmp / "o" / "trajectory.json").read_text())
    return source, _load(tmp / "o"), metrics, trajectory


def test_runs_npz_is_numeric_with_the_documented_keys_and_shapes(written):
    source, z, m, t = written
    runs, n = m["runs"], len(m["final_error"])
    shapes = {k: v.shape for k, v in z.items()}
    assert shapes == {
        **dict.fromkeys(["seed", "runs", "block", "steps", "vehicles", "measurement_rows"], ()),
        "arrival_step": (n,),
        "run": (runs,),
        **dict.fromkeys(["final_error", "dead_reckoning_error"], (runs, n)),
        **dict.fromkeys(["nees_full", "nees_full_dof"], (runs,)),
        **dict.fromkeys(["nees_vehicle", "nees_vehicle_dof"], (runs, n)),
    }
    assert all(v.dtype.kind in "fiu" for v in z.values())  # nothing to unpickle
    assert (int(z["seed"]), int(z["runs"]), int(z["vehicles"])) == (m["seed"], runs, n)
    assert int(z["block"]) == evaluation.BLOCK
    assert z["arrival_step"].tolist() == t["arrival_step"]
    assert int(z["steps"]) == len(t["controls"])
    assert int(z["measurement_rows"]) == filter_config(load_scenario(source)).measurement_dim
    assert z["run"].tolist() == list(range(runs))
    # NaN exactly where a NEES has no degree of freedom
    for name in ("nees_full", "nees_vehicle"):
        nees, dof = z[name], z[f"{name}_dof"]
        np.testing.assert_array_equal(np.isnan(nees), dof == 0)
        assert np.all(nees[dof > 0] > 0)
    assert np.all(np.isfinite(z["final_error"])) and np.all(np.isfinite(z["dead_reckoning_error"]))


def test_runs_npz_matches_metrics_json(written):
    _, z, m, _ = written
    runs = int(z["runs"])
    for key, errors in (("final_error", z["final_error"]),
                        ("dead_reckoning_final_error", z["dead_reckoning_error"])):  # fmt: skip
        for i, e in enumerate(errors.T):
            got = m[key][i]
            _close(got["mean"], np.sum(e) / runs)
            _close(got["var"], np.sum((e - np.sum(e) / runs) ** 2) / runs)
            _close(got["rmse"], np.sqrt(np.sum(e**2) / runs))
            _close(got["p50"], np.quantile(e, 0.50))
            _close(got["p95"], np.quantile(e, 0.95))
    an = m["anees"]
    dof_full = z["nees_full_dof"].mean()
    dof_vehicles = z["nees_vehicle_dof"].mean(axis=0)
    _close(an["dof"]["full"], dof_full)
    _close(an["dof"]["vehicles"], dof_vehicles)
    _close(an["full"], np.nansum(z["nees_full"]) / runs)
    _close(an["bounds95"]["full"], anees_bounds(runs, float(dof_full)))
    for i, (nees, dof) in enumerate(zip(z["nees_vehicle"].T, dof_vehicles, strict=True)):
        if np.all(np.isnan(nees)):  # no degree of freedom in any run: null in metrics.json
            assert an["vehicles"][i] is None and an["bounds95"]["vehicles"][i] is None
        else:
            _close(an["vehicles"][i], np.nansum(nees) / runs)
            _close(an["bounds95"]["vehicles"][i], anees_bounds(runs, float(dof)))


def test_a_nees_with_no_degree_of_freedom_is_nan(written):
    source, z, m, _ = written
    # the scenario that has one (vehicle 1 known exactly at step 0); the thesis has none
    expected = [True, False] if source.endswith(".toml") else [False, False]
    assert np.all(np.isnan(z["nees_vehicle"]), axis=0).tolist() == expected
    assert [v is None for v in m["anees"]["vehicles"]] == expected
    assert not np.any(np.isnan(z["nees_full"]))


def test_no_plots_writes_runs_npz_and_a_second_run_replaces_it(tmp_path):
    out = tmp_path / "o"
    _plan(out, "thesis", "straight", 3, "--seed", "3", "--no-plots")
    assert sorted(p.name for p in out.iterdir()) == [
        ".coopnav-set",
        "metrics.json",
        "runs.npz",
        "trajectory.json",
    ]
    first = _load(out)
    _plan(out, "thesis", "straight", 4, "--seed", "4", "--no-plots")
    second = _load(out)
    assert sorted(p.name for p in out.iterdir()) == [
        ".coopnav-set",
        "metrics.json",
        "runs.npz",
        "trajectory.json",
    ]
    assert (int(first["seed"]), int(first["runs"])) == (3, 3)
    assert (int(second["seed"]), int(second["runs"])) == (4, 4)
    m = json.loads((out / "metrics.json").read_text())
    _close(m["final_error"][0]["mean"], second["final_error"][:, 0].mean())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # nothing left beside it


# ---------------------------------------------------------------- pairing on the same draws
@pytest.fixture(scope="module")
def straight():
    scenario = load_scenario("thesis")
    return scenario, registry.get("straight")(scenario, seed=1, time_limit=5.0).trajectory


def _shifted(trajectory, dx):
    """The plan moved by ``dx`` along x: another plan with the same K, N and m."""
    states = trajectory.states.copy()
    states[:, 0::3] += dx
    return dataclasses.replace(trajectory, states=states)


def _errors(trajectory, scenario, runs, seed=2):
    arrays = evaluation.evaluate(trajectory, scenario, runs=runs, seed=seed).run_arrays()
    return arrays["final_error"], arrays["dead_reckoning_error"]


def test_run_r_of_two_plans_with_the_same_steps_and_rows_uses_the_same_draws(straight):
    # Range measurements and the kinematics do not see a translation of the whole
    # team, so on the same draws the shifted plan's errors are the original's.
    scenario, trajectory = straight
    shifted = _shifted(trajectory, 500.0)
    assert isinstance(shifted, Trajectory) and shifted.steps == trajectory.steps
    runs = evaluation.BLOCK + 20
    original, moved = _errors(trajectory, scenario, runs), _errors(shifted, scenario, runs)
    for a, b in zip(original, moved, strict=True):  # EKF, dead reckoning
        np.testing.assert_allclose(b, a, rtol=1e-8)


def test_run_r_shares_its_measurement_draws_only_when_its_block_holds_as_many_runs(
    straight,
):
    scenario, trajectory = straight
    block = evaluation.BLOCK
    ekf_s, dr_s = _errors(trajectory, scenario, block + 20)
    ekf_l, dr_l = _errors(trajectory, scenario, 2 * block)
    np.testing.assert_array_equal(ekf_s[:block], ekf_l[:block])  # block 0 full in both
    # block 1 holds 20 runs, then 250: the measurement draws move, the odometry does
    # not (it comes first), and with P0 = 0 dead reckoning uses the odometry alone
    assert not np.any(ekf_s[block:] == ekf_l[block : block + 20])
    assert scenario.initial_cov is None
    np.testing.assert_array_equal(dr_s[block:], dr_l[block : block + 20])


def test_another_number_of_measurement_rows_shares_only_the_odometry(straight):
    # With P0 = 0 (the thesis has no initial_cov) dead reckoning uses the odometry
    # draws alone: it is the same run by run, while the EKF's measurement draws differ.
    scenario, trajectory = straight
    assert scenario.initial_cov is None
    bearing = dataclasses.replace(
        scenario, sensors=dataclasses.replace(scenario.sensors, measurements=("range", "bearing"))
    )
    assert filter_config(bearing).measurement_dim != filter_config(scenario).measurement_dim
    ekf, dr = _errors(trajectory, scenario, 30)
    ekf_b, dr_b = _errors(trajectory, bearing, 30)
    np.testing.assert_array_equal(dr_b, dr)
    assert not np.any(ekf_b == ekf)
