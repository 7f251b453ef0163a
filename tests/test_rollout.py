"""Reference tests of the covariance rollout, the planners' cost engine."""

import numpy as np
import pytest

from estimation import ekf, models
from estimation.rollout import FilterConfig, covariance_rollout, position_rmse
from planner.problem.trajectory import Trajectory

DT = 0.1
CONTROL_COV = np.diag([0.5**2, 0.003**2] * 2)


def config(use_bearing: bool = False, max_range: float = np.inf) -> FilterConfig:
    return FilterConfig(
        dt=DT,
        control_cov=CONTROL_COV,
        meas_cov=models.measurement_cov(1.0, 0.01, use_bearing),
        use_bearing=use_bearing,
        max_range=max_range,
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
        z = models.measurement_model(traj.states[k + 1], use_bearing)
        x, P, gated = ekf.update(x, P, z, cfg.meas_cov, use_bearing)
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
    rho = models.range_model(traj.states[1:])
    assert rho.min() < 250.0 < rho.max()
    P0 = np.diag([1.0, 1.0, 1e-4, 1.0, 1.0, 1e-4])

    def reference(max_range: float) -> np.ndarray:
        P = P0.copy()
        for k in range(traj.steps):
            F, G = models.pair_jacobians(traj.states[k], traj.controls[k], DT)
            P = F @ P @ F.T + G @ CONTROL_COV @ G.T
            if rho[k] <= max_range:
                H = models.range_jacobian(traj.states[k + 1])[None, :]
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
    np.testing.assert_allclose(position_rmse(P), [2.0, 3.0])
