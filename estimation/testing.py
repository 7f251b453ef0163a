"""Plain-numpy oracles and conformance checks that the compiled code is held to.

Importable (``from estimation import testing``) so that a part written outside
coopnav — a vehicle model, a sensor kind, a filter — can be checked by the same
suites the built-in parts pass.  Nothing here is used by the product.

* :func:`numpy_ekf` — the batched numpy EKF loop (:mod:`estimation.ekf`) on the
  standard-normal draws of a Monte Carlo, the reference of the compiled kernel;
* :func:`filterpy_run` — one run of filterpy's ``ExtendedKalmanFilter`` on the same draws;
* :func:`check_engine` — the compiled Monte Carlo equals both, at 1e-9;
* :func:`random_state`, :func:`central_diff`, :func:`check_component_jacobian`.
"""

from __future__ import annotations

import itertools

import numpy as np

from estimation import ekf, layout, models, montecarlo
from estimation.sensors import Range, SensorSuite

#: Central-difference step: balances round-off (coordinates up to 3 km) against
#: truncation (ranges ≥ 1 m).
FD_STEP = 1e-4


def random_state(rng: np.random.Generator, n: int, min_range: float = 1.0) -> np.ndarray:
    """N vehicles with positions in a few km, any heading, all ≥ ``min_range`` apart [m]."""
    far = SensorSuite((Range(1.0, tuple(itertools.combinations(range(n), 2))),))
    while True:
        x = np.column_stack([rng.uniform(-2000, 2000, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        if far.row_distance(x.reshape(-1)).min() >= min_range:
            return x.reshape(-1)


def central_diff(f, x: np.ndarray, wrap: np.ndarray, step: float = FD_STEP) -> np.ndarray:
    """∂f/∂x by central differences, shape (m, x.size); rows in ``wrap`` are angles."""
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = step
        diff = f(x + e) - f(x - e)
        diff[wrap] = models.wrap_angle(diff[wrap])
        cols.append(diff / (2 * step))
    return np.stack(cols, axis=-1)


def check_component_jacobian(sensor, x: np.ndarray) -> None:
    """A sensor component's analytic Jacobian equals central differences of its ``h``."""
    H = sensor.jacobian(x)
    assert H.shape == (sensor.rows, x.size)
    fd = central_diff(sensor.h, x, np.full(sensor.rows, sensor.wrapped))
    np.testing.assert_allclose(H, fd, rtol=1e-5, atol=1e-7)


def scaled_inputs(states, controls, moving, cfg, draws, P0):
    """The initial estimates, measured controls and measurements the draws stand for."""
    mov = np.repeat(moving.astype(float), 2, axis=-1)  # (K, 2N)
    sig_u = np.sqrt(np.diag(cfg.control_cov))
    u_meas = controls + sig_u * mov * draws.odometry  # (R, K, 2N)
    sig_z = np.sqrt(cfg.sensors.variances())
    z = cfg.sensors.h(states[1:]) + sig_z * draws.measurement
    L0 = np.linalg.cholesky(P0) if P0.any() else np.zeros_like(P0)
    x0 = states[0] + draws.initial @ L0.T
    active = cfg.sensors.in_range(states[1:])  # (K, m)
    return x0, u_meas, z, active


def numpy_ekf(states, controls, moving, cfg, draws, P0):
    """Batched :mod:`estimation.ekf` predict/update; histories (K+1, R, 3N), (K+1, R, 3N, 3N)."""
    x0, u_meas, z, active = scaled_inputs(states, controls, moving, cfg, draws, P0)
    x = x0.copy()
    P = np.broadcast_to(P0, (draws.runs,) + P0.shape).copy()
    xs, Ps, gated = [x], [P], np.zeros(draws.runs, dtype=int)
    for k in range(len(controls)):
        x, P = ekf.predict(x, P, u_meas[:, k], cfg.dt, cfg.step_control_cov(moving[k]))
        x, P, g = ekf.update(x, P, z[:, k], cfg.sensors, active=active[k])
        gated += g
        xs.append(x)
        Ps.append(P)
    return np.stack(xs), np.stack(Ps), gated


def wrapped_difference(suite, rows, a, b):
    """``a − b`` on the suite's ``rows``, angle rows wrapped."""
    y = np.subtract(a, b)
    w = suite.wrapped()[rows]
    y[w] = models.wrap_angle(y[w])
    return y


def filterpy_run(controls, moving, cfg, x0, u_meas, z, active, P0):
    """One run with filterpy's EKF on the active rows; histories (K+1, 3N), (K+1, 3N, 3N)."""
    from filterpy.kalman import ExtendedKalmanFilter

    dt = cfg.dt

    class TeamEKF(ExtendedKalmanFilter):
        def predict_x(self, u=0):
            self.x = models.team_step(self.x, u, dt)

    suite, R = cfg.sensors, cfg.meas_cov
    f = TeamEKF(dim_x=x0.size, dim_z=suite.dim)
    f.x, f.P = x0.copy(), P0.copy()
    xs, Ps = [f.x.copy()], [f.P.copy()]
    for k in range(len(controls)):
        F, G = models.team_jacobians(f.x, u_meas[k], dt)
        f.F, f.Q = F, G @ cfg.step_control_cov(moving[k]) @ G.T
        f.predict(u=u_meas[k])
        rows = np.flatnonzero(active[k])
        if rows.size:
            f.update(
                z[k, rows],
                HJacobian=lambda x, rows=rows: suite.jacobian(x)[rows],
                Hx=lambda x, rows=rows: suite.h(x)[rows],
                R=R[np.ix_(rows, rows)],
                residual=lambda a, b, rows=rows: wrapped_difference(suite, rows, a, b),
            )
        xs.append(f.x.copy())
        Ps.append(f.P.copy())
    return np.stack(xs), np.stack(Ps)


def check_engine(states, controls, moving, arrival, cfg, draws, P0):
    """The kernel equals the batched numpy EKF and a filterpy loop on the same draws."""
    res = montecarlo.simulate(states, controls, moving, arrival, cfg, draws, P0=P0, keep=draws.runs)
    x0, u_meas, z, active = scaled_inputs(states, controls, moving, cfg, draws, P0)

    # numpy EKF, batched over runs.
    xs, Ps, gated = numpy_ekf(states, controls, moving, cfg, draws, P0)
    xs, Ps = np.swapaxes(xs, 0, 1), np.swapaxes(Ps, 0, 1)  # (R, K+1, ...)
    np.testing.assert_allclose(res.est_history, xs, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.cov_history, Ps, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(res.gated, gated)
    np.testing.assert_allclose(res.est_final, xs[:, -1], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.cov_final, Ps[:, -1], rtol=1e-9, atol=1e-12)
    for i, a in enumerate(arrival):
        np.testing.assert_allclose(res.est_arrival[:, i], xs[:, a], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(res.cov_arrival[:, i], Ps[:, a], rtol=1e-9, atol=1e-12)

    # filterpy, one run at a time.
    for r in range(draws.runs):
        fx, fP = filterpy_run(controls, moving, cfg, x0[r], u_meas[r], z[r], active, P0)
        np.testing.assert_allclose(res.est_history[r], fx, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(res.cov_history[r], fP, rtol=1e-9, atol=1e-12)

    # Squared errors and final errors follow from the estimates.
    pos = layout.position_idx(len(arrival))
    for i, a in enumerate(arrival):
        e2 = ((res.est_history[..., pos[i]] - states[:, pos[i]]) ** 2).sum(-1)
        np.testing.assert_allclose(res.sq_error[..., i], e2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.final_error()[:, i], np.sqrt(e2[:, a]), rtol=1e-9)
    return res, z, u_meas, xs, active


def three_vehicles(steps: int = 250, dt: float = 0.1):
    """Vehicle 0 weaves between 1 (300 m left) and 2 (250 m right, arrives 30 steps early)."""
    t = np.arange(steps) * dt
    U = np.zeros((steps, 6))
    U[:, [0, 2, 4]] = 30.0
    U[:, 1] = 0.12 * np.cos(2 * np.pi * 0.05 * t)
    U[:, 3] = -0.08 * np.sin(2 * np.pi * 0.03 * t)
    moving = np.ones((steps, 3), dtype=bool)
    moving[steps - 30 :, 2] = False
    U[~np.repeat(moving, 2, axis=1)] = 0.0
    X = [np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0, 40.0, -250.0, 0.0])]
    for u in U:
        X.append(models.team_step(X[-1], u, dt))
    return np.array(X), U, moving, (steps, steps, steps - 30)


def numpy_rollout(states, controls, P0, config, moving=None, history=False):
    """The covariance-only rollout in plain numpy (dense ``F``, ``G``, ``H``): the oracle.

    For k = 0..K−1: ``P ← F P Fᵀ + G Σu Gᵀ`` at ``(X[k], U[k])``, then the Joseph
    update with ``H`` at ``X[k+1]`` on the usable rows (no PSD floor).  What
    :func:`estimation.rollout.covariance_rollout` computes, compiled.
    """
    X = np.asarray(states, dtype=float)
    U = np.asarray(controls, dtype=float)
    n = X.shape[-1]
    K = U.shape[-2]
    F, G = models.team_jacobians(X[..., :-1, :], U, config.dt, config.team)
    nxt = X[..., 1:, :]
    sensors = config.sensors
    H = np.where(sensors.usable(nxt)[..., None], sensors.jacobian(nxt), 0.0)
    R = sensors.covariance()
    Qk = None if moving is None else config.step_control_cov(moving)
    P = np.broadcast_to(np.asarray(P0, dtype=float), X.shape[:-2] + (n, n)).copy()
    out = np.empty(X.shape[:-2] + (K + 1, n, n)) if history else None
    if history:
        out[..., 0, :, :] = P
    for k in range(K):
        q = config.control_cov if Qk is None else Qk[..., k, :, :]
        P = ekf.propagate_cov(P, F[..., k, :, :], G[..., k, :, :], q)
        _, P = ekf.gain_and_joseph(P, H[..., k, :, :], R)
        if history:
            out[..., k + 1, :, :] = P
    return out if history else P
