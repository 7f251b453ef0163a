"""The replay is not a second filter: on the same inputs it equals the Monte Carlo kernel's run.

One EKF run of the compiled Monte Carlo (``mc_run``) along a synthetic truth,
with its odometry and measurement draws, against the replay kernel
(:func:`estimation.datasets.replay.run_filter`) fed what that run's filter
saw: the noisy controls, the noisy measurements at the steps they were taken
(at most one detection, a range and a bearing row, per step), the same
per-step control variance (``density · Δt = (σ Δt)²``) and no χ² gate.
"""

import numpy as np

from estimation import models
from estimation.datasets import mrclam, replay
from estimation.montecarlo import kernel

N, K, DT = 2, 300, 0.02


def _inputs(seed=3):
    rng = np.random.default_rng(seed)
    log = mrclam.MrclamLog("syn", (None,) * N, {3: (4.0, 3.0)}, {}, 0)  # only size, landmarks
    noise = replay.ReplayNoise(sigma_speed=0.2, sigma_turn_rate=0.3, sigma_range=0.05,
                               sigma_bearing=0.02, dt=DT)  # fmt: skip
    suite, lookup = replay.suite_for(log, noise)
    team = models.Team.uniform(N)
    U = np.column_stack([np.full(K, 0.5), 0.2 * np.sin(np.arange(K) / 40), np.full(K, 0.4),
                         np.full(K, -0.1)])  # fmt: skip
    moving = np.ones((K, N))
    X = np.empty((K + 1, 3 * N))
    X[0] = [0.0, 0.0, 0.3, 1.0, -2.0, 1.2]
    for k in range(K):
        X[k + 1] = models.team_step(X[k], U[k], DT)
    m = sum(c.rows for c in suite.components)
    z = np.stack([suite.h(X[k + 1], team) for k in range(K)])
    measured = np.zeros((K, m), dtype=bool)
    pairs = list(lookup.values())
    schedule = [(k, pairs[rng.integers(len(pairs))]) for k in range(K) if rng.random() < 0.4]
    for k, (a, b) in schedule:
        measured[k, [a, b]] = True
    sig_u = np.array([noise.sigma_speed, noise.sigma_turn_rate] * N)
    sig_z = np.sqrt(suite.variances())
    draws = (rng.standard_normal((1, K, 2 * N)), rng.standard_normal((1, K, m)))
    P0 = replay.initial_covariance(N, 0.1, 0.05)
    x0 = X[0] + np.sqrt(np.diag(P0)) * rng.standard_normal(3 * N)
    return locals()


def test_the_replay_kernel_equals_the_monte_carlo_run():
    v = _inputs()
    X, U, K_, suite, team = v["X"], v["U"], K, v["suite"], v["team"]
    truth = kernel.Truth(X, U, v["moving"], v["z"], v["measured"], np.array([K, K]))
    mc_noise = kernel.Noise(v["sig_u"], v["sig_z"], v["draws"][0], v["draws"][1],
                            v["x0"][None, :], v["P0"])  # fmt: skip
    out = kernel.allocate(1, K_, 1, N)
    kernel.run(truth, mc_noise, kernel.pack_rows(suite, DT, team, "ekf"),
               kernel.pack_team(team), out, "ekf")  # fmt: skip

    # what the Monte Carlo run's filter saw, as a log would give it
    T = DT * np.arange(K_ + 1)
    U_seen = U + v["sig_u"] * v["moving"].repeat(2, axis=1) * v["draws"][0][0]
    t_obs, rows, zs = [], [], []
    for k, (a, b) in v["schedule"]:
        t_obs.append(T[k + 1])
        rows.append((a, b))
        zs.append(v["z"][k, [a, b]] + v["sig_z"][[a, b]] * v["draws"][1][0, k, [a, b]])
    est, cov, dr, status = replay.run_filter(
        "ekf", suite, team, DT, T, U_seen, v["moving"], np.array(t_obs), np.array(rows),
        np.array(zs), np.ones(K_ + 1, dtype=bool), v["sig_u"] ** 2 * DT, v["x0"], v["P0"],
        np.inf,
    )  # fmt: skip
    assert (status == 0).all() and len(status) == len(v["schedule"]) > 50
    np.testing.assert_allclose(est, out.est_history[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(cov, out.cov_history[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(dr[-1], out.dr_arrival[0, 0], rtol=0, atol=1e-12)
    # and the run moved: the filter beat dead reckoning along the way
    err = np.linalg.norm((est - X)[:, :2], axis=1).mean()
    assert err < np.linalg.norm((dr - X)[:, :2], axis=1).mean()
