"""Reference tests of the covariance rollout, the planners' cost engine."""

import dataclasses

import numpy as np
import pytest

from estimation import ekf, layout, models
from estimation.rollout import FilterConfig, covariance_rollout
from estimation.sensors import Bearing, Range, SensorSuite
from planner.problem.trajectory import Trajectory

DT = 0.1
CONTROL_COV = np.diag([0.5**2, 0.003**2] * 2)


def config(use_bearing: bool = False, max_range: float = np.inf) -> FilterConfig:
    names = ("range", "bearing") if use_bearing else ("range",)
    return FilterConfig(
        dt=DT,
        control_cov=CONTROL_COV,
        sensors=SensorSuite.from_names(names, 1.0, 0.01, max_range=max_range),
    )


def weaving_pair(
    steps: int, amp: float, phase: float, gap: float = 300.0, hold1: int = 0
) -> Trajectory:
    """Two sinusoidal paths; vehicle 1 stops ``hold1`` steps before vehicle 2."""
    s = 30.0 * DT * np.arange(steps + 1)
    p1 = np.column_stack([s, amp * np.sin(2 * np.pi * s / 615.38)])
    p2 = np.column_stack([s, gap + amp * np.sin(2 * np.pi * s / 615.38 + phase)])
    return Trajectory.from_positions(DT, (p1[: steps + 1 - hold1], p2))


def random_P0(rng, n: int) -> np.ndarray:
    A = rng.normal(size=(n, 6, 6))
    return A @ np.swapaxes(A, -1, -2) * 0.5 + np.eye(6) * 1e-3


@pytest.mark.parametrize("use_bearing", [False, True], ids=["range", "range+bearing"])
def test_batched_over_candidates_equals_loop(use_bearing):
    rng = np.random.default_rng(21)
    cands = [weaving_pair(150, amp, ph) for amp, ph in [(0, 0), (40, 1.0), (80, 3.0), (20, 2.0)]]
    X = np.stack([c.states for c in cands])
    U = np.stack([c.controls for c in cands])
    P0 = random_P0(rng, len(cands))
    moving = np.stack([c.moving() for c in cands])
    cfg = config(use_bearing)

    batched = covariance_rollout(X, U, P0, cfg, moving=moving)
    batched_hist = covariance_rollout(X, U, P0, cfg, moving=moving, history=True)
    assert batched.shape == (4, 6, 6) and batched_hist.shape == (4, 151, 6, 6)
    for c in range(len(cands)):
        one = covariance_rollout(X[c], U[c], P0[c], cfg, moving=moving[c])
        np.testing.assert_allclose(batched[c], one, rtol=1e-12, atol=1e-15)
    # A shared P0 broadcasts over the candidates.
    shared = covariance_rollout(X, U, P0[0], cfg)
    np.testing.assert_allclose(shared[1], covariance_rollout(X[1], U[1], P0[0], cfg), rtol=1e-12)
    # The candidates differ, so the batch is not trivially one rollout repeated.
    assert not np.allclose(batched[0], batched[2])


def test_history_ends_at_final_and_starts_at_P0():
    rng = np.random.default_rng(22)
    traj = weaving_pair(120, 50.0, 1.5)
    P0 = random_P0(rng, 1)[0]
    cfg = config(True)
    final = covariance_rollout(traj.states, traj.controls, P0, cfg)
    hist = covariance_rollout(traj.states, traj.controls, P0, cfg, history=True)
    assert hist.shape == (121, 6, 6)
    np.testing.assert_array_equal(hist[-1], final)
    np.testing.assert_array_equal(hist[0], P0)
    # Prefix property: rolling out the first k steps gives history[k].
    k = 37
    np.testing.assert_allclose(
        covariance_rollout(traj.states[: k + 1], traj.controls[:k], P0, cfg), hist[k], rtol=1e-13
    )


@pytest.mark.parametrize("use_bearing", [False, True], ids=["range", "range+bearing"])
def test_equals_zero_noise_ekf_along_nominal(use_bearing):
    traj = weaving_pair(200, 60.0, 2.0, hold1=30)
    cfg = config(use_bearing)
    moving = traj.moving()
    P0 = np.diag([1.0, 1.0, 1e-4, 1.0, 1.0, 1e-4])
    hist = covariance_rollout(traj.states, traj.controls, P0, cfg, moving=moving, history=True)

    # The EKF fed the nominal controls and noise-free measurements stays on the nominal
    # states, so its Jacobians and its covariance are the rollout's.
    x, P = traj.states[0].copy(), P0.copy()
    for k in range(traj.steps):
        x, P = ekf.predict(x, P, traj.controls[k], DT, cfg.step_control_cov(moving[k]))
        z = cfg.sensors.h(traj.states[k + 1])
        x, P, gated = ekf.update(x, P, z, cfg.sensors)
        assert not gated
        np.testing.assert_allclose(x, traj.states[k + 1], rtol=0, atol=1e-9)
        np.testing.assert_allclose(P, hist[k + 1], rtol=1e-10, atol=1e-14)


def test_moving_mask_zeroes_odometry_noise_while_holding():
    traj = weaving_pair(100, 30.0, 0.5, hold1=40)
    arrive1 = traj.arrival_step[0]
    assert arrive1 == 60 and traj.arrival_step[1] == 100
    moving = traj.moving()
    np.testing.assert_array_equal(moving[:, 0], np.arange(100) < 60)
    assert moving[:, 1].all()
    P0 = np.diag([1.0, 1.0, 1e-4, 1.0, 1.0, 1e-4])
    # No measurements, so only the odometry noise moves P.
    cfg = config(max_range=1.0)
    held = covariance_rollout(traj.states, traj.controls, P0, cfg, moving=moving, history=True)
    free = covariance_rollout(traj.states, traj.controls, P0, cfg, history=True)

    v1 = slice(0, 3)
    # Holding (zero speed, zero noise): vehicle 1's block is frozen from its arrival on.
    for k in range(arrive1, 101):
        np.testing.assert_array_equal(held[k, v1, v1], held[arrive1, v1, v1])
    # Before arrival the mask changes nothing; afterwards the unmasked rollout keeps growing.
    np.testing.assert_array_equal(held[: arrive1 + 1], free[: arrive1 + 1])
    assert np.trace(free[-1, v1, v1]) > np.trace(held[-1, v1, v1])
    # Vehicle 2 is under way throughout and its block is the same either way.
    np.testing.assert_allclose(held[:, 3:, 3:], free[:, 3:, 3:], rtol=1e-13)

    # step_control_cov itself: rows and columns of a holding vehicle are zero.
    q = cfg.step_control_cov(np.array([False, True]))
    np.testing.assert_array_equal(q[:2, :], 0.0)
    np.testing.assert_array_equal(q[:, :2], 0.0)
    np.testing.assert_array_equal(q[2:, 2:], CONTROL_COV[2:, 2:])
    np.testing.assert_array_equal(cfg.step_control_cov(np.array([True, True])), CONTROL_COV)
    # An all-true mask is the same as no mask.
    all_moving = np.ones((100, 2), dtype=bool)
    np.testing.assert_array_equal(
        covariance_rollout(traj.states, traj.controls, P0, config(), moving=all_moving),
        covariance_rollout(traj.states, traj.controls, P0, config()),
    )


def test_max_range_disables_updates():
    # Out of phase: the separation swings between 300 − 2·80 and 300 + 2·80 m.
    traj = weaving_pair(200, 80.0, np.pi)
    rho = Range().h(traj.states[1:])[:, 0]
    assert rho.min() < 250.0 < rho.max()
    P0 = np.diag([1.0, 1.0, 1e-4, 1.0, 1.0, 1e-4])

    def reference(max_range: float) -> np.ndarray:
        P = P0.copy()
        for k in range(traj.steps):
            F, G = models.team_jacobians(traj.states[k], traj.controls[k], DT)
            P = F @ P @ F.T + G @ CONTROL_COV @ G.T
            if rho[k] <= max_range:
                H = Range().jacobian(traj.states[k + 1])
                S = H @ P @ H.T + 1.0
                Kg = P @ H.T / S
                P = (np.eye(6) - Kg @ H) @ P @ (np.eye(6) - Kg @ H).T + Kg @ Kg.T * 1.0
        return P

    for max_range in (1.0, 250.0, 1e9):
        got = covariance_rollout(traj.states, traj.controls, P0, config(max_range=max_range))
        np.testing.assert_allclose(got, reference(max_range), rtol=1e-10, atol=1e-14)
    never = covariance_rollout(traj.states, traj.controls, P0, config(max_range=1.0))
    partly = covariance_rollout(traj.states, traj.controls, P0, config(max_range=250.0))
    always = covariance_rollout(traj.states, traj.controls, P0, config())
    assert np.trace(always) < np.trace(partly) < np.trace(never)


def test_rejects_mismatched_lengths_and_rmse():
    traj = weaving_pair(20, 10.0, 0.0)
    with pytest.raises(ValueError, match=r"expected states with 20 rows for 19 controls, got 21"):
        covariance_rollout(traj.states, traj.controls[:-1], np.eye(6), config())
    P = np.diag([1.0, 3.0, 9.0, 4.0, 5.0, 9.0])
    np.testing.assert_allclose(layout.position_rmse(P), [2.0, 3.0])


def test_three_vehicles_equal_the_zero_noise_ekf():
    # The rollout reads the team size from the arrays: three vehicles, ranges on two pairs.
    t = np.arange(150) * DT
    U = np.zeros((150, 6))
    U[:, [0, 2, 4]] = 30.0
    U[:, 1], U[:, 5] = 0.1 * np.cos(0.3 * t), -0.08 * np.sin(0.2 * t)
    X = [np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0, -200.0, 150.0, 0.2])]
    for u in U:
        X.append(models.team_step(X[-1], u, DT))
    X = np.array(X)
    cfg = FilterConfig(
        dt=DT,
        control_cov=np.diag([0.25, 9e-6] * 3),
        sensors=SensorSuite((Range(1.0, ((0, 1), (1, 2))), Bearing(0.01, ((0, 2),)))),
    )
    P0 = np.diag([1.0, 1.0, 1e-4] * 3)
    hist = covariance_rollout(X, U, P0, cfg, history=True)
    assert hist.shape == (151, 9, 9)
    x, P = X[0].copy(), P0.copy()
    for k in range(150):
        x, P = ekf.predict(x, P, U[k], DT, cfg.control_cov)
        x, P, gated = ekf.update(x, P, cfg.sensors.h(X[k + 1]), cfg.sensors)
        assert not gated
        np.testing.assert_allclose(P, hist[k + 1], rtol=1e-10, atol=1e-14)
    # the ranges tie the team together: the relative errors shrink below dead reckoning
    blind = covariance_rollout(X, U, P0, replace_range(cfg, 1.0))
    assert (layout.position_var(hist[-1]) < layout.position_var(blind)).all()


def replace_range(cfg: FilterConfig, max_range: float) -> FilterConfig:
    return dataclasses.replace(cfg, sensors=dataclasses.replace(cfg.sensors, max_range=max_range))


def test_on_clock_keeps_the_information_per_second():
    cfg = config(use_bearing=True, max_range=500.0)
    coarse = cfg.on_clock(2.0)
    assert coarse.dt == 2.0 and coarse.max_range == 500.0 and coarse.use_bearing
    np.testing.assert_array_equal(coarse.control_cov, CONTROL_COV * (DT / 2.0))
    np.testing.assert_array_equal(coarse.meas_cov, cfg.meas_cov * (2.0 / DT))
    # what planner/costs did by hand before, bit for bit
    np.testing.assert_array_equal(coarse.meas_cov, np.diag([1.0, 1e-4, 1e-4]) * (2.0 / DT))


def test_filter_config_derives_the_sensor_view_and_refuses_bad_input():
    cfg = config(use_bearing=True, max_range=250.0)
    assert (cfg.vehicles, cfg.measurement_dim, cfg.use_bearing, cfg.max_range) == (
        2,
        3,
        True,
        250.0,
    )
    np.testing.assert_allclose(cfg.meas_cov, np.diag([1.0, 1e-4, 1e-4]), rtol=1e-15)
    suite = SensorSuite.from_names(("range",))
    with pytest.raises(ValueError, match="positive finite number"):
        FilterConfig(dt=0.0, control_cov=CONTROL_COV, sensors=suite)
    with pytest.raises(ValueError, match=r"control_cov with shape \(2N, 2N\), got \(4,\)"):
        FilterConfig(dt=DT, control_cov=np.ones(4), sensors=suite)
    with pytest.raises(ValueError, match="positive multiple of 2, got 3"):
        FilterConfig(dt=DT, control_cov=np.eye(3), sensors=suite)
    with pytest.raises(ValueError, match="expected sensors as a SensorSuite"):
        FilterConfig(dt=DT, control_cov=CONTROL_COV, sensors=Range())
    with pytest.raises(ValueError, match="measure vehicle 2, but control_cov is for 2 vehicles"):
        FilterConfig(dt=DT, control_cov=CONTROL_COV, sensors=SensorSuite((Range(1.0, ((0, 2),)),)))
