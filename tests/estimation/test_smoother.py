"""The GTSAM smoother against an independent least-squares solution, and against the EKF."""

import numpy as np
import pytest
from scipy.optimize import least_squares

from estimation import montecarlo, sensors, smoother
from estimation.models import team_step, wrap_angle
from estimation.rollout import FilterConfig

pytest.importorskip("gtsam")


def _case(K=30, runs=6, seed=3):
    dt = 0.1
    suite = sensors.SensorSuite(
        (
            sensors.Range(0.3, ((0, 1),)),
            sensors.Bearing(0.02, ((0, 1),)),
            sensors.BeaconRange(0.3, (40.0, 20.0), (0, 1)),
            sensors.BeaconBearing(0.02, (40.0, 20.0), (0, 1)),
        )
    )
    cfg = FilterConfig(dt=dt, control_cov=np.diag([0.2**2, 0.02**2] * 2), sensors=suite)
    X = np.zeros((K + 1, 6))
    X[0] = [0, 0, 0.1, 0, 15, -0.1]
    U = np.tile([5.0, 0.05, 5.0, -0.05], (K, 1))
    for k in range(K):
        X[k + 1] = team_step(X[k], U[k], dt)
    draws = montecarlo.draw_noise(np.random.default_rng(seed), runs, K, suite.dim, 2)
    return X, U, np.ones((K, 2), bool), cfg, draws, np.diag([0.5, 0.5, 0.01] * 2)


# ---- an independent implementation of the same least-squares problem (numpy + scipy)
def _compose_inv(a, b):
    """a⁻¹ b of Pose2s (x, y, θ)."""
    c, s = np.cos(a[2]), np.sin(a[2])
    d = b[:2] - a[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], wrap_angle(b[2] - a[2])])


def _log(p):
    """Pose2 logarithm (x, y, θ) → (V⁻¹ t, θ)."""
    th = p[2]
    if abs(th) < 1e-10:
        return p.copy()
    a, b = np.sin(th) / th, (1 - np.cos(th)) / th
    V = np.array([[a, -b], [b, a]])
    return np.concatenate([np.linalg.solve(V, p[:2]), [th]])


def _whiten(cov):
    return np.linalg.inv(np.linalg.cholesky(cov))


def _residuals(problem):
    N = problem.robots
    sizes = [len(d) + 1 for d in problem.deltas]
    beacons = sorted({r.beacon for r in problem.rows if r.j < 0})
    off = np.cumsum([0] + [3 * s for s in sizes])
    Wd = [[_whiten(c) for c in cs] for cs in problem.covs]
    W0 = [
        _whiten(
            problem.P0[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] + smoother.VARIANCE_FLOOR * np.eye(3)
        )
        for i in range(N)
    ]

    def pose(v, i, k):
        return v[off[i] + 3 * k : off[i] + 3 * k + 3]

    def point(v, b):
        return v[off[-1] + 2 * beacons.index(b) : off[-1] + 2 * beacons.index(b) + 2]

    def f(v):
        out = []
        for i in range(N):
            out.append(W0[i] @ _log(_compose_inv(problem.x0[3 * i : 3 * i + 3], pose(v, i, 0))))
            for k, d in enumerate(problem.deltas[i]):
                rel = _compose_inv(pose(v, i, k), pose(v, i, k + 1))
                out.append(Wd[i][k] @ _log(_compose_inv(d, rel)))
        for b in beacons:
            out.append((point(v, b) - np.array(b)) / smoother.BEACON_SIGMA)
        for r in problem.rows:
            a = pose(v, r.i, r.ki)
            t = pose(v, r.j, r.kj)[:2] if r.j >= 0 else point(v, r.beacon)
            d = t - a[:2]
            if "range" in r.kind:
                e = np.hypot(*d) - r.z
            else:
                e = wrap_angle(np.arctan2(d[1], d[0]) - a[2] - r.z)
            out.append(np.atleast_1d(e / r.sigma))
        return np.concatenate(out)

    def pack(poses):
        return np.concatenate(
            [np.asarray(p).reshape(-1) for p in poses] + [np.array(b) for b in beacons]
        )

    return f, pack, off


def test_the_smoother_equals_an_independent_least_squares_solution():
    X, U, moving, cfg, draws, P0 = _case(K=25, runs=1)
    problem, x0, _ = smoother.montecarlo_problem(X, U, moving, cfg, draws, P0, 0)
    init = tuple(
        smoother.dead_reckoning(x0[3 * i : 3 * i + 3], d) for i, d in enumerate(problem.deltas)
    )
    sol = smoother.solve(problem, init)
    f, pack, off = _residuals(problem)
    lsq = least_squares(f, pack(init), xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
    assert lsq.success
    for i, p in enumerate(sol.poses):
        q = lsq.x[off[i] : off[i + 1]].reshape(-1, 3)
        np.testing.assert_allclose(p[:, :2], q[:, :2], atol=1e-6)
        np.testing.assert_allclose(wrap_angle(p[:, 2] - q[:, 2]), 0.0, atol=1e-6)
    # the cost GTSAM reports is half the squared whitened residual norm
    assert sol.final_error == pytest.approx(0.5 * np.sum(f(pack(sol.poses)) ** 2), rel=1e-9)


@pytest.mark.slow
def test_the_smoother_is_at_least_as_good_as_the_ekf():
    X, U, moving, cfg, draws, P0 = _case(K=60, runs=8)
    out = smoother.smooth_montecarlo(X, U, moving, (60, 60), cfg, draws, P0, runs=8)
    assert out["final_error"].shape == (8, 2) and out["nees"].shape == (8,)
    # at the final pose, smoothing and filtering use the same data: equal up to linearisation
    assert out["mean_final_error"] <= 1.05 * out["filter_mean_final_error"]
    assert 0 < out["anees"] < 3 * out["nees_dof"]


def test_back_reckoning_ends_at_the_final_pose_and_follows_the_odometry():
    X, U, moving, cfg, draws, P0 = _case(K=12, runs=1)
    problem, x0, _ = smoother.montecarlo_problem(X, U, moving, cfg, draws, P0, 0)
    d = problem.deltas[0]
    fwd = smoother.dead_reckoning(x0[:3], d)
    back = smoother.back_reckoning(fwd[-1], d)
    np.testing.assert_allclose(back[:, :2], fwd[:, :2], atol=1e-9)
    np.testing.assert_allclose(wrap_angle(back[:, 2] - fwd[:, 2]), 0.0, atol=1e-12)


def test_solve_best_keeps_the_start_of_the_lowest_cost():
    X, U, moving, cfg, draws, P0 = _case(K=20, runs=1)
    problem, x0, _ = smoother.montecarlo_problem(X, U, moving, cfg, draws, P0, 0)
    good = tuple(
        smoother.dead_reckoning(x0[3 * i : 3 * i + 3], d) for i, d in enumerate(problem.deltas)
    )
    bad = tuple(p + [40.0, -30.0, 2.5] for p in good)  # far off, and turned round
    sols = [smoother.solve(problem, g, max_iterations=3, marginals=False) for g in (bad, good)]
    best = smoother.solve_best(problem, [bad, good], max_iterations=3, marginals=False)
    costs = [s.final_error for s in sols]
    assert costs[0] != costs[1]
    assert best.objectives == pytest.approx(costs, rel=1e-12)
    assert best.start == int(np.argmin(costs)) and best.final_error == min(costs)
    np.testing.assert_array_equal(best.poses[0], sols[best.start].poses[0])
    # every start's solution is kept, in the order given
    assert len(best.candidates) == 2
    for got, sol in zip(best.candidates, sols, strict=True):
        np.testing.assert_array_equal(got[1], sol.poses[1])


def test_solve_best_and_the_starts_refuse_bad_input():
    X, U, moving, cfg, draws, P0 = _case(K=5, runs=1)
    problem, _, _ = smoother.montecarlo_problem(X, U, moving, cfg, draws, P0, 0)
    with pytest.raises(ValueError, match="at least one initial guess"):
        smoother.solve_best(problem, [])
    with pytest.raises(ValueError, match="smoother start: unknown filter 'kalman'"):
        smoother.smooth_montecarlo(X, U, moving, (5, 5), cfg, draws, P0, runs=1, starts=["kalman"])


def test_a_path_turned_about_its_start_follows_the_same_odometry():
    X, U, moving, cfg, draws, P0 = _case(K=12, runs=1)
    problem, x0, _ = smoother.montecarlo_problem(X, U, moving, cfg, draws, P0, 0)
    paths = tuple(
        smoother.dead_reckoning(x0[3 * i : 3 * i + 3], d) for i, d in enumerate(problem.deltas)
    )
    turned = smoother.rotate_about_start(paths, [0.3, -1.2])
    for i, (p, q) in enumerate(zip(paths, turned, strict=True)):
        np.testing.assert_array_equal(q[0, :2], p[0, :2])
        start = q[0].copy()
        np.testing.assert_allclose(wrap_angle(start[2] - p[0, 2]), [0.3, -1.2][i], atol=1e-12)
        again = smoother.dead_reckoning(start, problem.deltas[i])  # the same relative motions
        np.testing.assert_allclose(q[:, :2], again[:, :2], atol=1e-9)
        np.testing.assert_allclose(wrap_angle(q[:, 2] - again[:, 2]), 0.0, atol=1e-12)
    # the mirror reflects the paths' mean initial heading error about the prior's mean
    mirror = smoother.mirrored(turned, x0)
    before = wrap_angle(np.array([p[0, 2] for p in turned]) - x0[2::3])
    after = wrap_angle(np.array([p[0, 2] for p in mirror]) - x0[2::3])
    np.testing.assert_allclose(after.mean(), -before.mean(), atol=1e-12)
    np.testing.assert_allclose(after - after.mean(), before - before.mean(), atol=1e-12)
