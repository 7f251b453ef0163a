"""Issue 21 item 16 and the kernel spin: the kernel is called on slices of bounded work.

Before, one kernel call took a whole block (250 runs): 275 beacons spent more than
150 s in it, and Ctrl-C, which Python handles only between calls, could not stop
it.  Now each call takes at most ``workload.CALL_OPERATIONS`` (one run at least),
the results are those of one call bit for bit, and non-finite inputs, which the
kernel would carry into its eigen-clip, are refused before it starts.
"""

import dataclasses
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimation import montecarlo, workload
from estimation.montecarlo import kernel
from planner import registry
from planner.evaluation.montecarlo import evaluate
from planner.problem.filtering import filter_config
from planner.problem.scenario import Beacon, load_scenario, noise_limits

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def thesis():
    scenario = load_scenario("thesis")
    return scenario, registry.get("straight")(scenario, seed=1, time_limit=5.0).trajectory


def _simulate(scenario, trajectory, runs, keep=2, states=None):
    config = filter_config(scenario)
    draws = montecarlo.draw_noise(
        np.random.default_rng(7), runs, trajectory.steps, config.measurement_dim, vehicles=2
    )
    states = trajectory.states if states is None else states
    return montecarlo.simulate(
        states, trajectory.controls, trajectory.moving(), trajectory.arrival_step,
        config, draws, P0=scenario.initial_covariance(), keep=keep,
    )  # fmt: skip


@pytest.fixture()
def calls(monkeypatch):
    """The runs of every kernel call, in order."""
    seen = []
    real = kernel.run

    def counted(truth, noise, *rest):
        seen.append(noise.x0.shape[0])
        real(truth, noise, *rest)

    monkeypatch.setattr(kernel, "run", counted)
    return seen


def test_a_block_is_split_into_calls_of_bounded_work_with_the_same_results(
    thesis, calls, monkeypatch
):
    scenario, trajectory = thesis
    scenario = dataclasses.replace(
        scenario, initial_cov=(4.0, 4.0, 1e-4) * 2,
        beacons=(Beacon((2000.0, 600.0), 1500.0, 2.0),),
    )  # fmt: skip
    whole = _simulate(scenario, trajectory, 7)
    assert calls == [7]
    rows = filter_config(scenario).measurement_dim
    per_run = workload.run_operations(6, rows, trajectory.steps)
    monkeypatch.setattr(workload, "CALL_OPERATIONS", 3 * per_run)  # three runs a call
    calls.clear()
    sliced = _simulate(scenario, trajectory, 7)
    assert calls == [3, 3, 1]
    for f in dataclasses.fields(whole):
        a, b = getattr(whole, f.name), getattr(sliced, f.name)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=f.name)


def test_every_call_is_within_the_work_of_a_call_or_one_run():
    # The limit itself: the calls of a heavy scenario (70 beacons, every one heard).
    for states, rows, steps in ((6, 141, 1400), (6, 1, 1400), (24, 56, 1400), (6, 3, 100_000)):
        per_call = workload.runs_per_call(states, rows, steps)
        cost = per_call * workload.run_operations(states, rows, steps)
        assert per_call == 1 or cost <= workload.CALL_OPERATIONS
        assert (per_call + 1) * workload.run_operations(states, rows, steps) > (
            workload.CALL_OPERATIONS
        )


def test_ctrl_c_between_calls_stops_the_monte_carlo(thesis, calls, monkeypatch):
    scenario, trajectory = thesis
    real = kernel.run
    monkeypatch.setattr(workload, "CALL_OPERATIONS", 1.0)  # one run a call

    def first_then_ctrl_c(truth, noise, *rest):
        real(truth, noise, *rest)
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C during the first call

    monkeypatch.setattr(kernel, "run", first_then_ctrl_c)
    with pytest.raises(KeyboardInterrupt):
        _simulate(scenario, trajectory, 20)


#: plan.py with every kernel call announced on stderr (``kernel RUNS``) before it starts.
ANNOUNCED = (
    "import sys\nfrom estimation.montecarlo import kernel\nreal = kernel.run\n"
    "def run(truth, noise, *rest):\n"
    "    print('kernel', noise.x0.shape[0], file=sys.stderr, flush=True)\n"
    "    real(truth, noise, *rest)\n"
    "kernel.run = run\nfrom planner.app.cli import main\nsys.exit(main(sys.argv[1:]))\n"
)


@pytest.mark.slow
def test_ctrl_c_in_a_heavy_monte_carlo_waits_for_one_run_only(tmp_path):
    # A real process and signal: 70 beacons, all heard, one block of 250 runs.
    # Before, the block was one kernel call: Ctrl-C waited for all 250 runs (minutes).
    sc = tmp_path / "beacons.toml"
    sc.write_text("".join(
        f"[[beacons]]\nposition = [{(k % 25) * 160.0}, {-900 + (k // 25) * 200.0}]\n"
        "max_range = 1e9\nsigma_range = 3.0\n"
        for k in range(70)
    ))  # fmt: skip
    cmd = [sys.executable, "-c", ANNOUNCED, "--scenario", str(sc), "--planner", "straight",
           "--runs", "250", "--out", str(tmp_path / "o"), "--no-plots", "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    first = proc.stderr.readline()
    assert first.startswith("kernel "), first
    proc.send_signal(signal.SIGINT)  # during the first call
    rest = proc.communicate(timeout=120)[1]  # a backstop only: one run is about a second
    assert first == "kernel 1\n"  # the call under way holds one run, not the block
    assert rest == "interrupted\n" and proc.returncode == 130  # no call after it
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("bad", ["states", "sigma"])
def test_non_finite_inputs_never_reach_the_kernel(thesis, calls, bad):
    scenario, trajectory = thesis
    states = trajectory.states.copy()
    if bad == "states":
        states[5, 0] = np.nan
    else:
        scenario = dataclasses.replace(
            scenario, noise=dataclasses.replace(scenario.noise, sigma_speed=math.inf)
        )
    with pytest.raises(ValueError, match="expected finite"):
        _simulate(scenario, trajectory, 3, states=states)
    assert calls == []


def test_at_the_scenario_limits_the_covariance_stays_finite(thesis):
    # The reader's physical limits (noise_limits) keep P finite over the horizon:
    # every noise level and initial variance at its limit at once.
    scenario, trajectory = thesis
    limit = {key: lim for key, _, lim, _ in noise_limits(scenario)}
    worst = dataclasses.replace(
        scenario,
        noise=dataclasses.replace(
            scenario.noise,
            sigma_speed=limit["noise.sigma_speed"],
            sigma_turn_rate=limit["noise.sigma_turn_rate"],
            sigma_range=limit["noise.sigma_range"],
            sigma_bearing=limit["noise.sigma_bearing"],
        ),
    )
    span = math.hypot(5000.0, 2300.0)
    worst = dataclasses.replace(worst, initial_cov=(span**2, span**2, math.pi**2) * 2)
    assert all(value == lim for _, value, lim, _ in noise_limits(worst))
    result = evaluate(trajectory, worst, runs=4, seed=1)  # EvaluationError if not finite
    assert np.isfinite(result.predicted_cov).all()
    assert np.isfinite(result.result.cov_history).all()
    assert np.isfinite(result.result.nees_full).all()


def test_a_scenario_built_in_code_beyond_the_limits_is_an_evaluation_error(thesis):
    # Issue 21 item 5 for the library: the reader refuses these values; a scenario
    # built in code skips the reader, and the NEES raised LinAlgError.
    from planner.evaluation.errors import EvaluationError

    scenario, trajectory = thesis
    absurd = dataclasses.replace(scenario, initial_cov=(1e308, 1e308, 1.0) * 2)
    with pytest.raises(EvaluationError, match="linearisation is broken|not finite"):
        evaluate(trajectory, absurd, runs=2, seed=1)
