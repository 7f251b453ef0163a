"""The posterior Cramér–Rao bound (estimation.bound) against a Kalman filter and the Monte Carlo."""

import numpy as np
import pytest

from estimation import montecarlo
from estimation.bound import (
    final_position_bound,
    posterior_crb,
    sample_truths,
    sampled_posterior_crb,
)
from estimation.rollout import FilterConfig
from estimation.sensors import Compass, SensorSuite
from estimation.testing import numpy_rollout
from planner.testing import weaving_pair

P0 = np.diag([4.0, 4.0, 2e-3, 9.0, 9.0, 4e-3])


def config(name="ekf"):
    suite = SensorSuite.from_names(("range", "bearing"), 1.0, 0.01)
    return FilterConfig(0.1, np.diag([0.5**2, 0.003**2] * 2), suite, filter=name)


def test_the_bound_is_the_kalman_filter_linearised_at_the_truth():
    traj = weaving_pair()
    B = posterior_crb(traj.states, traj.controls, P0, config(), traj.moving())
    ref = numpy_rollout(traj.states, traj.controls, P0, config(), traj.moving(), history=True)
    np.testing.assert_allclose(B, ref, rtol=1e-9, atol=1e-12)


def test_on_a_linear_model_the_bound_is_the_scalar_kalman_filter():
    # vehicles at rest, headings θ_k = θ_{k−1} + ω Δt, a compass z = θ: linear and Gaussian
    K, dt, sw, sc = 50, 0.1, 0.01, 0.02
    cfg = FilterConfig(dt, np.diag([0.0, sw**2] * 2), SensorSuite((Compass(sc, (0, 1)),)))
    X = np.zeros((K + 1, 6))
    X[:, 3] = 500.0
    B = posterior_crb(X, np.zeros((K, 4)), np.diag([0, 0, 0.04, 0, 0, 0.09]), cfg)
    for th, p in ((2, 0.04), (5, 0.09)):
        for k in range(K):
            p += (sw * dt) ** 2
            p = p * sc**2 / (p + sc**2)
            np.testing.assert_allclose(B[k + 1, th, th], p, rtol=1e-12)


@pytest.mark.parametrize("name", ["ekf", "ukf", "inekf"])
def test_no_filter_beats_the_bound(name):
    traj = weaving_pair()
    cfg = config(name)
    runs = 400
    draws = montecarlo.draw_noise(np.random.default_rng(9), runs, traj.steps, cfg.measurement_dim)
    res = montecarlo.simulate(
        traj.states, traj.controls, traj.moving(), traj.arrival_step, cfg, draws, P0=P0, keep=0
    )
    mse = (res.final_error() ** 2).mean(axis=0)
    B = posterior_crb(traj.states, traj.controls, P0, cfg, traj.moving())
    bound = np.square(final_position_bound(B, traj.arrival_step, cfg.team))
    # the MSE of 400 runs of a 2-dof error is within ±20 % of its mean (≈ 3 σ)
    assert np.all(mse >= 0.8 * bound), (mse, bound)


def test_bad_shapes_are_refused():
    traj = weaving_pair()
    with pytest.raises(ValueError, match="expected states"):
        posterior_crb(traj.states[:-1], traj.controls, P0, config())
    with pytest.raises(ValueError, match="expected P0"):
        posterior_crb(traj.states, traj.controls, np.eye(3), config())


def dense_van_trees(truths, flown, P0, cfg, k_end):
    """``E[G] J⁻¹ E[G]ᵀ`` at step ``k_end`` with θ = (x0, w_0..w_{k_end−1}) built explicitly."""
    from estimation import models

    M, n, q = truths.shape[0], truths.shape[2], flown.shape[2]
    dim = n + q * k_end
    Su = cfg.control_cov
    J = np.zeros((dim, dim))
    J[:n, :n] = np.linalg.inv(P0)
    for k in range(k_end):
        J[n + q * k : n + q * (k + 1), n + q * k : n + q * (k + 1)] = np.linalg.inv(Su)
    R = cfg.sensors.covariance()
    Gbar = np.zeros((n, dim))
    for r in range(M):
        G = np.zeros((n, dim))
        G[:, :n] = np.eye(n)
        for k in range(k_end):
            F, Gam = models.team_jacobians(truths[r, k], flown[r, k], cfg.dt)
            G = F @ G
            G[:, n + q * k : n + q * (k + 1)] += Gam
            H = cfg.sensors.jacobian(truths[r, k + 1])
            J += (H @ G).T @ np.linalg.solve(R, H @ G) / M
        Gbar += G / M
    return Gbar @ np.linalg.solve(J, Gbar.T)


def test_the_sampled_bound_is_the_van_trees_bound_built_densely():
    # every row taken (no range limit), all vehicles moving: θ = (x0, w) has a proper prior
    traj = weaving_pair()
    cfg = config()
    K = 25
    X, U = traj.states[: K + 1], traj.controls[:K]
    truths = sample_truths(X, U, P0, cfg, np.ones((K, 2), bool), 4, np.random.default_rng(3))
    B = sampled_posterior_crb(X, U, P0, cfg, truths=truths)
    for k in (1, 10, K):
        ref = dense_van_trees(truths[0], truths[1], P0, cfg, k)
        np.testing.assert_allclose(B[k], ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
    # the truths do spread: the sampled bound is not the one at the nominal truth
    assert not np.allclose(B[K], posterior_crb(X, U, P0, cfg)[K], rtol=1e-3)


def test_copies_of_the_nominal_truth_give_the_bound_at_the_truth():
    traj = weaving_pair()
    cfg = config()
    X, U, mv = traj.states, traj.controls, traj.moving()
    M = 3
    same = (np.repeat(X[None], M, axis=0), np.repeat(U[None], M, axis=0))
    B = sampled_posterior_crb(X, U, P0, cfg, mv, truths=same)
    ref = posterior_crb(X, U, P0, cfg, mv)
    np.testing.assert_allclose(B, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_the_sampled_bound_refuses_bad_input():
    traj = weaving_pair()
    with pytest.raises(ValueError, match="samples: expected at least 1"):
        sampled_posterior_crb(traj.states, traj.controls, P0, config(), samples=0)
    with pytest.raises(ValueError, match="truths: expected"):
        sampled_posterior_crb(traj.states, traj.controls, P0, config(),
                              truths=(traj.states, traj.controls))  # fmt: skip
    with pytest.raises(ValueError, match="expected P0"):
        sampled_posterior_crb(traj.states, traj.controls, np.eye(3), config())


def test_an_airplane_team_is_bounded_in_its_own_state():
    # before: the rows and H were taken for unicycles, (K, 8) airplane states refused
    # (a traceback from `coopnav plan --bound` on examples/scenarios/air_pair.toml)
    from pathlib import Path

    from planner import load_scenario
    from planner.families import make_family
    from planner.problem.filtering import filter_config

    sc = load_scenario(Path(__file__).parents[2] / "examples" / "scenarios" / "air_pair.toml")
    traj, _ = make_family("straight", sc)
    cfg = filter_config(sc)
    P0 = np.diag([4.0, 4.0, 1.0, 2e-3] * 2)
    B = posterior_crb(traj.states, traj.controls, P0, cfg, traj.moving())
    ref = numpy_rollout(traj.states, traj.controls, P0, cfg, traj.moving(), history=True)
    np.testing.assert_allclose(B, ref, rtol=1e-9, atol=1e-12)
    assert len(final_position_bound(B, traj.arrival_step, cfg.team)) == 2
