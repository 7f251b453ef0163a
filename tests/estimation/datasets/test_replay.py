import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimation.datasets import calibrate, mrclam, replay

from .conftest import synthetic_log

ROOT = Path(__file__).resolve().parents[3]
NOISE = replay.ReplayNoise(
    sigma_speed=0.05, sigma_turn_rate=0.1, sigma_range=0.03, sigma_bearing=0.03, dt=0.02
)


@pytest.fixture(scope="module")
def log():
    return synthetic_log()


def test_the_replay_beats_dead_reckoning_and_uses_every_measurement(log):
    m = replay.metrics(replay.replay(log, "both", noise=NOISE))
    assert m["team_rmse"] < 0.5 * m["dead_reckoning_team_rmse"]
    assert m["team_rmse"] < 0.1
    assert m["gated"] == 0 and m["measurements_used"] == sum(
        len(r.measurements) for r in log.robots
    )
    assert m["used_by_kind"]["robots"] > 0 and m["used_by_kind"]["landmarks"] > 0
    only = replay.metrics(replay.replay(log, "robots", noise=NOISE))
    assert only["used_by_kind"]["landmarks"] == 0


def test_the_grid_step_does_not_matter(log):
    # each measurement at its own stamp; the grid only bounds the Euler steps
    a = replay.replay(log, "both", noise=NOISE, step=0.02)
    b = replay.replay(log, "both", noise=NOISE, step=0.01)
    ea, eb = a.est, b.est[::2]
    assert len(ea) == len(eb)
    assert np.abs(ea - eb).max() < 5e-3
    np.testing.assert_allclose(a.cov[-1], b.cov[::2][-1], rtol=0.05, atol=1e-6)


def test_an_outlier_is_gated_and_counted():
    bad = synthetic_log(outlier=True)
    m = replay.metrics(replay.replay(bad, "both", noise=NOISE))
    assert m["gated"] >= 1
    off = replay.metrics(replay.replay(bad, "both", noise=NOISE, gate=1.0))
    assert off["gated"] == 0 and off["measurements_used"] == m["measurements_used"] + m["gated"]


def test_calibration_recovers_the_camera_noise(log):
    noise, report = calibrate.calibrate(log, search=False)
    # the synthetic camera noise is 0.02 m and 0.02 rad
    assert noise.sigma_range == pytest.approx(0.02, rel=0.2)
    assert noise.sigma_bearing == pytest.approx(0.02, rel=0.2)
    assert noise.sigma_speed > 0 and noise.sigma_turn_rate > 0
    # the synthetic robots drive 1.05 and turn 0.95 times what they are told
    assert noise.speed_scale == pytest.approx(1.05, abs=0.01)
    assert noise.turn_rate_scale == pytest.approx(0.95, abs=0.01)
    assert set(report["camera"]) == {"robots", "landmarks"}


def test_a_noise_table_round_trips_and_bad_ones_are_refused(tmp_path):
    p = tmp_path / "noise.toml"
    p.write_text(NOISE.to_toml("measured"))
    assert replay.ReplayNoise.read(p) == NOISE
    p.write_text(NOISE.to_toml().replace("[noise]", "[noise]\nsigma_foo = 1"))
    with pytest.raises(ValueError, match="unknown key"):
        replay.ReplayNoise.read(p)
    with pytest.raises(ValueError, match="sigma_range"):
        replay.ReplayNoise(sigma_range=-1.0)
    # read by the scenario's table reader: the scenario's σ rule and message style
    p.write_text(NOISE.to_toml().replace("sigma_range = 0.03", "sigma_range = 1e-200"))
    with pytest.raises(ValueError, match=r"noise.toml: noise.sigma_range: expected sigma whose"):
        replay.ReplayNoise.read(p)
    p.write_text(NOISE.to_toml().replace("detection_interval = 0.0", "detection_interval = -1"))
    with pytest.raises(ValueError, match=r"noise.detection_interval: expected a non-negative"):
        replay.ReplayNoise.read(p)
    p.write_text("dt = 0.05\n[noise]\ndetection_interval = 1.5\n")  # the rest: defaults
    assert replay.ReplayNoise.read(p) == replay.ReplayNoise(dt=0.05, detection_interval=1.5)


def _cli(*args):
    return subprocess.run(
        [sys.executable, str(ROOT / "examples/real_data.py"), *map(str, args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )


@pytest.mark.slow
def test_the_command_writes_its_outputs_and_refuses_bad_input(tmp_path, synthetic_dir):
    noise = tmp_path / "noise.toml"
    r = _cli("calibrate", synthetic_dir, "--out", noise)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    r = _cli(synthetic_dir, "--noise", noise, "--seconds", 20, "--out", out)
    assert r.returncode == 0, r.stderr
    data = json.loads((out / "real_data.json").read_text())
    for key in (
        "team_rmse",
        "dead_reckoning_team_rmse",
        "anees",
        "anees_dof",
        "gated",
        "measurements_used",
    ):
        assert key in data
    assert len(data["robots"]) == 3 and (out / "real_data.png").stat().st_size > 0
    for bad in (
        [tmp_path / "none", "--out", tmp_path / "o2"],
        [synthetic_dir, "--filter", "nope", "--out", tmp_path / "o3"],
        [synthetic_dir, "--noise", tmp_path / "none.toml", "--out", tmp_path / "o4"],
    ):
        r = _cli(*bad)
        assert r.returncode == 2 and r.stderr.startswith("error: ") and "Traceback" not in r.stderr
        assert not Path(bad[-1]).exists()


def test_the_mrclam6_excerpt_replays(mrclam6_excerpt):
    m = replay.metrics(replay.replay(mrclam.load(mrclam6_excerpt), "both"))
    assert m["team_rmse"] < m["dead_reckoning_team_rmse"]


def test_the_detection_correlation_tells_white_from_persistent_camera_errors(log):
    white = calibrate.detection_correlation(log)
    assert abs(white["range"]) < 0.2 and abs(white["bearing"]) < 0.2 and white["pairs"] > 100
    rng = np.random.default_rng(5)
    robots = []
    for r in log.robots:  # a constant range error per target (σ 0.1 m) on top of the white one
        m = r.measurements.copy()
        for s in np.unique(m[:, 1]):
            m[m[:, 1] == s, 2] += 0.1 * rng.standard_normal()
        robots.append(mrclam.RobotLog(r.subject, r.odometry, m, r.groundtruth))
    held = mrclam.MrclamLog(log.name, tuple(robots), log.landmarks, log.barcodes, 0)
    rho = calibrate.detection_correlation(held)
    assert rho["range"] > 0.8 and abs(rho["bearing"]) < 0.2


def test_the_consistency_search_keeps_what_it_measured(log):
    measured, _ = calibrate.calibrate(log, search=False)
    chosen, rows = calibrate.consistency(
        log, measured, intervals=(0.0, 1.0), speed=(1.0,), turn=(1.0, 3.0), camera=(1.0, 3.0),
        sets=("robots", "both"),
    )  # fmt: skip
    assert len(rows) == 8
    good = [r for r in rows if r["consistent"]]
    best = min(good, key=lambda r: r["rmse"]) if good else min(rows, key=lambda r: r["score"])
    keys = ("interval", "k_speed", "k_turn", "k_camera")
    assert chosen == calibrate.inflated(measured, *(best[k] for k in keys))
    # a row's numbers are the replay's with that setting
    m = replay.metrics(replay.replay(log, "both", noise=chosen))
    assert m["anees"] == best["both"]["anees"] and m["team_rmse"] == best["both"]["team_rmse"]
    assert m["thinned"] > 0 if chosen.detection_interval > 0 else m["thinned"] == 0
    assert best["consistent"] == all(
        abs(np.log(best[k]["anees"] / 3)) <= np.log(calibrate.CONSISTENT)
        for k in ("robots", "both")
    )


def test_thinning_keeps_one_detection_of_a_target_per_interval():
    t = [0.0, 0.1, 0.2, 0.3, 0.6, 1.1, 1.2]
    s = [7, 8, 8, 7, 7, 7, 7]
    m = np.column_stack([t, s, np.ones(7), np.zeros(7)])
    np.testing.assert_array_equal(replay.thin(m, 0.5), [1, 1, 0, 0, 1, 1, 0])
    assert replay.thin(m, 0.0).all()
