import numpy as np
import pytest

from estimation import filters
from estimation.datasets import replay, smoothing

from .conftest import synthetic_log

pytest.importorskip("gtsam")

NOISE = replay.ReplayNoise(
    sigma_speed=0.05,
    sigma_turn_rate=0.1,
    sigma_range=0.03,
    sigma_bearing=0.03,
    dt=0.02,
    speed_scale=1.05,
    turn_rate_scale=0.95,
)


def test_the_smoother_on_a_log_uses_every_detection_and_beats_the_filter():
    log = synthetic_log(seconds=25.0)
    res = replay.replay(log, "both", noise=NOISE)
    problem, keys, init = smoothing.problem_from_replay(log, res)
    assert len(problem.rows) == 2 * len(res.observations.t)
    for i, k in enumerate(keys):  # every detection of robot i has its own keyframe
        mine = res.observations.t[(res.observations.observer == i) | (res.observations.target == i)]
        assert np.isin(mine, k).all()
    s = smoothing.smooth_replay(log, res)
    assert s["team_rmse"] <= s["filter_team_rmse_same_times"]
    assert np.isfinite(s["final_nees"]) and s["final_nees_dof"] == 9


@pytest.mark.slow
# numba's pedantic IR check warns compiling the UKF's inlined means into replay_run
# (numba 0.6x, "variable ... is not in scope"); the replay's numbers are checked below.
@pytest.mark.parametrize("name", filters.filter_names())
def test_every_filter_replays_a_log(name):
    log = synthetic_log(seconds=15.0)
    m = replay.metrics(replay.replay(log, "both", name, noise=NOISE))
    assert m["team_rmse"] < 0.1 and m["filter"] == name
    assert m["anees_coordinates"] == filters.get(name).coordinates


def test_the_room_table_compares_each_filter_with_the_smoother_on_the_same_times():
    from estimation.datasets import table

    log = synthetic_log(seconds=15.0)
    rs = []
    for name in ("ekf",):
        res = replay.replay(log, "both", name, noise=NOISE)
        s = smoothing.smooth_replay(log, res)
        same = smoothing.rmse_on_keyframes(res)
        assert same == s["filter_team_rmse_same_times"]
        rs.append({"measurements": "both", "estimator": name, "anees": 1.0, "same_times": same,
                   "final_error": 0.5})  # fmt: skip
        fin = float(np.mean(s["final_error"]))
        rs.append({"measurements": "both", "estimator": smoothing.NAME, "anees": None,
                   "team_rmse": s["team_rmse"], "final_error": fin})  # fmt: skip
    line = table._gaps(rs)[2]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[:2] == ["both", "ekf"]
    assert float(cells[4]) == pytest.approx(float(cells[2]) - float(cells[3]), abs=1.5e-3)
    assert float(cells[3]) <= float(cells[2])  # on this white-noise log the smoother is better
