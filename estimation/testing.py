"""Plain-numpy oracles and conformance checks that the compiled code is held to.

Importable (``from estimation import testing``) so that a part written outside
coopnav — a vehicle model, a sensor kind, a filter — can be checked by the same
suites the built-in parts pass.  Nothing here is used by the product.

* :func:`numpy_ekf` — the batched numpy EKF loop (:mod:`estimation.ekf`) on the
  standard-normal draws of a Monte Carlo, the reference of the compiled kernel;
* :func:`filterpy_run` — one run of filterpy's ``ExtendedKalmanFilter`` on the same draws;
* :func:`filterpy_ukf_run` — one run of filterpy's ``UnscentedKalmanFilter`` (the ``ukf``'s oracle);
* :func:`numpy_inekf_run` — one run of a dense numpy right-invariant EKF (the ``inekf``'s oracle);
* :func:`check_engine` — the compiled Monte Carlo equals both, at 1e-9;
* :func:`random_state`, :func:`central_diff`, :func:`check_component_jacobian`.
"""

from __future__ import annotations

import itertools

import numpy as np

from estimation import ekf, models, montecarlo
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
    per = [m.control_dim() for m in cfg.team.models]
    mov = np.repeat(moving.astype(float), per, axis=-1)  # (K, q)
    sig_u = np.sqrt(np.diag(cfg.control_cov))
    u_meas = controls + sig_u * mov * draws.odometry  # (R, K, q)
    sig_z = np.sqrt(cfg.sensors.variances())
    z = cfg.sensors.h(states[1:], cfg.team) + sig_z * draws.measurement
    L0 = np.linalg.cholesky(P0) if P0.any() else np.zeros_like(P0)
    x0 = states[0] + draws.initial @ L0.T
    active = cfg.sensors.in_range(states[1:], cfg.team)  # (K, m)
    return x0, u_meas, z, active


def numpy_ekf(states, controls, moving, cfg, draws, P0):
    """Batched :mod:`estimation.ekf` predict/update; histories (K+1, R, 3N), (K+1, R, 3N, 3N)."""
    x0, u_meas, z, active = scaled_inputs(states, controls, moving, cfg, draws, P0)
    x = x0.copy()
    P = np.broadcast_to(P0, (draws.runs,) + P0.shape).copy()
    xs, Ps, gated = [x], [P], np.zeros(draws.runs, dtype=int)
    for k in range(len(controls)):
        x, P = ekf.predict(x, P, u_meas[:, k], cfg.dt, cfg.step_control_cov(moving[k]), cfg.team)
        x, P, g = ekf.update(x, P, z[:, k], cfg.sensors, active=active[k], team=cfg.team)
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

    dt, team = cfg.dt, cfg.team

    class TeamEKF(ExtendedKalmanFilter):
        def predict_x(self, u=0):
            self.x = models.team_step(self.x, u, dt, team)

    suite, R = cfg.sensors, cfg.meas_cov
    f = TeamEKF(dim_x=x0.size, dim_z=suite.dim)
    f.x, f.P = x0.copy(), P0.copy()
    xs, Ps = [f.x.copy()], [f.P.copy()]
    for k in range(len(controls)):
        F, G = models.team_jacobians(f.x, u_meas[k], dt, team)
        f.F, f.Q = F, G @ cfg.step_control_cov(moving[k]) @ G.T
        f.predict(u=u_meas[k])
        rows = np.flatnonzero(active[k])
        if rows.size:
            f.update(
                z[k, rows],
                HJacobian=lambda x, rows=rows: suite.jacobian(x, team)[rows],
                Hx=lambda x, rows=rows: suite.h(x, team)[rows],
                R=R[np.ix_(rows, rows)],
                residual=lambda a, b, rows=rows: wrapped_difference(suite, rows, a, b),
            )
        xs.append(f.x.copy())
        Ps.append(f.P.copy())
    return np.stack(xs), np.stack(Ps)


def filterpy_ukf_run(controls, moving, cfg, x0, u_meas, z, active, P0, params=(1.0, 2.0, 0.0)):
    """One run with filterpy's ``UnscentedKalmanFilter``: the oracle of the ``ukf`` part.

    ``MerweScaledSigmaPoints(n, *params)`` with a Cholesky square root, the
    state's angles averaged by the circular mean in the tangent space at the
    central sigma point
    and their residuals wrapped, the angle rows likewise; odometry noise additive,
    ``Q = G Σu Gᵀ`` with ``G`` at the prior (as the EKF's).  Histories
    (K+1, 3N), (K+1, 3N, 3N).  Written here with numpy, independently of
    :mod:`estimation.filters.ukf`.
    """
    from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

    dt, suite, R = cfg.dt, cfg.sensors, cfg.meas_cov
    n = x0.size
    angles = np.flatnonzero(cfg.team.angle_mask())

    def circular(sig, W, cols):
        m = W @ sig
        for a in cols:  # about the central point, in its tangent space
            m[a] = sig[0, a] + W @ models.wrap_angle(sig[:, a] - sig[0, a])
        return m

    def wrapped(d, cols):
        d = np.array(d, dtype=float)
        d[cols] = models.wrap_angle(d[cols])
        return d

    points = MerweScaledSigmaPoints(
        n, *params, sqrt_method=lambda M: np.linalg.cholesky(M).T
    )  # fmt: skip
    f = UnscentedKalmanFilter(
        dim_x=n, dim_z=suite.dim, dt=dt, hx=None, fx=lambda x, dt, u: models.team_step(x, u, dt),
        points=points, x_mean_fn=lambda sig, W: circular(sig, W, angles),
        residual_x=lambda a, b: wrapped(a - b, angles),
    )  # fmt: skip
    f.x, f.P = x0.copy(), P0.copy()
    xs, Ps = [f.x.copy()], [f.P.copy()]
    for k in range(len(controls)):
        _, G = models.team_jacobians(f.x, u_meas[k], dt)
        f.Q = G @ cfg.step_control_cov(moving[k]) @ G.T
        f.predict(u=u_meas[k])
        rows = np.flatnonzero(active[k])
        if rows.size:
            wr = np.flatnonzero(suite.wrapped()[rows])
            f.z_mean = lambda sig, W, wr=wr: circular(sig, W, wr)
            f.residual_z = lambda a, b, wr=wr: wrapped(a - b, wr)
            f.update(z[k, rows], R=R[np.ix_(rows, rows)], hx=lambda x, rows=rows: suite.h(x)[rows])
        xs.append(f.x.copy())
        Ps.append(f.P.copy())
    return np.stack(xs), np.stack(Ps)


def _se2_frame(x: np.ndarray) -> np.ndarray:
    """``A(x̂)`` of the invariant coordinates, dense: ``x̂ − x ≈ A ξ`` (one block per pose)."""
    A = np.eye(x.size)
    for i in range(x.size // 3):
        A[3 * i, 3 * i + 2] = -x[3 * i + 1]
        A[3 * i + 1, 3 * i + 2] = x[3 * i]
    return A


def _se2_exp_left(xi: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``exp(ξ) X`` per pose by the matrix exponential of the twist (scipy), an oracle."""
    from scipy.linalg import expm

    out = x.copy()
    for i in range(x.size // 3):
        rx, ry, phi = xi[3 * i : 3 * i + 3]
        T = expm(np.array([[0.0, -phi, rx], [phi, 0.0, ry], [0.0, 0.0, 0.0]]))
        c, s = np.cos(x[3 * i + 2]), np.sin(x[3 * i + 2])
        X = np.array([[c, -s, x[3 * i]], [s, c, x[3 * i + 1]], [0.0, 0.0, 1.0]])
        Y = T @ X
        out[3 * i : 3 * i + 2] = Y[:2, 2]
        out[3 * i + 2] = x[3 * i + 2] + phi
    return out


def numpy_inekf_run(controls, moving, cfg, x0, u_meas, z, active, P0, iterations=1):
    """One run of a right-invariant EKF in dense numpy: the oracle of ``inekf``, ``inekf-iter``.

    ``P_ξ = A⁻¹ P0 A⁻ᵀ``; predict ``P ← A'⁻¹ (F A P Aᵀ Fᵀ + G Σu Gᵀ) A'⁻ᵀ``;
    update from ``ξ_0 = 0``, ``iterations`` times: ``X_i = exp(ξ_i) X̂`` by
    scipy's ``expm``, ``H_i = H(X_i) A(X_i)``, ``K_i = P H_iᵀ (H_i P H_iᵀ + R)⁻¹``,
    ``ξ_{i+1} = K_i (z − h(X_i) + H_i ξ_i)``; then ``X̂ ← exp(ξ) X̂`` and the Joseph
    form with the last ``H_i``, ``K_i`` (one iteration: the plain InEKF).
    Histories of the estimate and of ``A P_ξ Aᵀ`` (state coordinates).
    """
    dt, suite, R = cfg.dt, cfg.sensors, cfg.meas_cov
    x = x0.copy()
    A = _se2_frame(x)
    P = np.linalg.solve(A, np.linalg.solve(A, P0).T).T
    xs, Ps = [x.copy()], [A @ P @ A.T]
    for k in range(len(controls)):
        F, G = models.team_jacobians(x, u_meas[k], dt)
        x1 = models.team_step(x, u_meas[k], dt)
        M = (
            F @ _se2_frame(x) @ P @ _se2_frame(x).T @ F.T
            + G @ cfg.step_control_cov(moving[k]) @ G.T
        )
        A1 = _se2_frame(x1)
        P = np.linalg.solve(A1, np.linalg.solve(A1, M).T).T
        x = x1
        rows = np.flatnonzero(active[k])
        if rows.size:
            Rr = R[np.ix_(rows, rows)]
            xi = np.zeros(x.size)
            for it in range(iterations):
                xi_pt = _se2_exp_left(xi, x) if it else x
                H = suite.jacobian(xi_pt)[rows] @ _se2_frame(xi_pt)
                y = wrapped_difference(suite, rows, z[k, rows], suite.h(xi_pt)[rows]) + H @ xi
                S = H @ P @ H.T + Rr
                K = np.linalg.solve(S, H @ P).T
                xi = K @ y
            IKH = np.eye(x.size) - K @ H
            P = IKH @ P @ IKH.T + K @ Rr @ K.T  # Joseph
            x = _se2_exp_left(xi, x)
        A = _se2_frame(x)
        xs.append(x.copy())
        Ps.append(A @ P @ A.T)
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
    for i, a in enumerate(arrival):
        p = list(cfg.team.position_idx(i))
        e2 = ((res.est_history[..., p] - states[:, p]) ** 2).sum(-1)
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
    H = np.where(
        sensors.usable(nxt, config.team)[..., None], sensors.jacobian(nxt, config.team), 0.0
    )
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


# --------------------------------------------------------------------------- conformance
def _team_state(rng: np.random.Generator, team, spread: float = 2000.0) -> np.ndarray:
    """A joint state of ``team``: positions within ``spread`` m, angles anywhere."""
    x = rng.uniform(-spread, spread, team.state_dim)
    x[team.angle_mask()] = rng.uniform(-np.pi, np.pi, int(team.angle_mask().sum()))
    return x


def check_vehicle_model(model, seed: int = 0, dt: float = 0.1) -> None:
    """A vehicle model conforms: Jacobians, compiled equals numpy, OMPL interpolation.

    * ``team_jacobians`` equal central differences of ``team_step`` (rtol 1e-6);
    * the compiled ``model_step`` / ``model_jacobian`` of the generated kernels
      equal the numpy front at 1e-9;
    * flying a full-rate level turn with the step stays within 5 % of the radius
      of the model's OMPL space's interpolation of the same arc, and the model's
      ``ompl_write`` / ``ompl_read`` round-trip its state block;
    * its ``steering`` names distinct controls after the speed, each ``"lateral"``
      or ``"vertical"``, the turn rate (control 1) lateral; its ``control_limits``
      give one positive bound per control and moving sample, the speed's
      ``max_speed`` and the turn rate's ``max_turn_rate``.
    """
    from estimation import compiled

    _check_steering(model)

    team = models.Team((model, model))
    rng = np.random.default_rng(seed)
    x = _team_state(rng, team)
    u = rng.uniform(0.5, 30.0, team.control_dim)
    F, G = models.team_jacobians(x, u, dt, team)
    wrap = np.zeros(team.state_dim, dtype=bool)  # states are not wrapped by the step
    fd_x = central_diff(lambda z: models.team_step(z, u, dt, team), x, wrap, 1e-6)
    fd_u = central_diff(lambda w: models.team_step(x, w, dt, team), u, wrap, 1e-6)
    np.testing.assert_allclose(F, fd_x, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(G, fd_u, rtol=1e-6, atol=1e-8)
    # compiled == numpy
    k = compiled.kernels()
    which = list(models._all_models()).index(model.name)
    out = x.copy()
    for a, c in zip(team.state_offsets, team.control_offsets, strict=True):
        k.model_step(which, x, int(a), u, int(c), dt, out)
    np.testing.assert_allclose(out, models.team_step(x, u, dt, team), rtol=1e-9, atol=1e-9)
    fv = np.zeros(len(model.state_entries))
    gv = np.zeros(len(model.control_entries))
    k.model_jacobian(which, x, 0, u, 0, dt, fv, gv)
    for e, (r, s) in enumerate(model.state_entries):
        np.testing.assert_allclose(fv[e], F[r, s], rtol=1e-9, atol=1e-12)
    for e, (r, s) in enumerate(model.control_entries):
        np.testing.assert_allclose(gv[e] * dt, G[r, s], rtol=1e-9, atol=1e-12)
    _check_ompl_arc(model, dt)


def _check_steering(model) -> None:
    """The model's steering controls and control limits are well formed (see above)."""
    q = model.control_dim()
    offsets = [j for j, _ in model.steering]
    assert len(set(offsets)) == len(offsets) and all(1 <= j < q for j in offsets), offsets
    assert all(kind in ("lateral", "vertical") for _, kind in model.steering), model.steering
    assert (1, "lateral") in model.steering
    v = np.array([0.0, 12.5, 30.0])
    limits = model.control_limits(v, 30.0, 0.15, **model.limit_keys)
    assert limits.shape == (3, q)
    assert np.all(limits[1:] > 0) and np.all(limits >= 0)
    np.testing.assert_array_equal(limits[:, 0], 30.0)
    np.testing.assert_array_equal(limits[:, 1], 0.15)


def _check_ompl_arc(model, dt: float) -> None:
    """A full-rate left turn flown by the step lies near the OMPL space's interpolated path.

    The space's turning radius is taken 5 % below ``v / ω`` so that the Euler end
    point (a little off the exact arc) is reached by a short, nearly circular
    path rather than a loop; the midpoints then agree within 5 % of the radius.
    """
    v, w_max = 30.0, 0.1
    radius = 0.95 * v / w_max
    space = model.ompl_space(radius)
    one = models.Team((model,))
    x0 = np.zeros(one.state_dim)
    u = np.zeros(one.control_dim)
    u[0], u[1] = v, w_max  # speed and turn rate are a model's first two controls
    xs = [x0]
    for _ in range(int(round(np.pi / 2 / w_max / dt))):  # a quarter turn
        xs.append(models.team_step(xs[-1], u, dt, one))
    a, b = space.allocState(), space.allocState()
    for st, x in ((a, xs[0]), (b, xs[-1])):
        model.ompl_write(st, x)
        np.testing.assert_allclose(model.ompl_read(st), x, rtol=0, atol=1e-12)
    mid = space.allocState()
    space.interpolate(a, b, 0.5, mid)
    half = xs[len(xs) // 2]
    pos = list(model.position)
    gap = float(np.linalg.norm(np.asarray(model.ompl_read(mid))[pos] - half[pos]))
    assert gap <= 0.05 * radius, f"{model.name}: the step is {gap:.3g} m off OMPL's path"


def mixed_team(n: int, altitude: float = 35.0) -> models.Team:
    """``n`` vehicles alternating airplane, ground vehicle, airplane, … (ground at ``altitude``)."""
    from estimation.models.airplane import DubinsAirplane
    from estimation.models.unicycle import Unicycle

    ms = tuple(DubinsAirplane if i % 2 == 0 else Unicycle for i in range(n))
    return models.Team(ms, tuple(altitude if m is Unicycle else 0.0 for m in ms))


def random_team_state(rng: np.random.Generator, team, min_range: float = 1.0) -> np.ndarray:
    """A joint state of ``team``: positions in a few km (altitudes to 1 km), all ≥ ``min_range``."""
    pairs = tuple(itertools.combinations(range(team.size), 2))
    far = SensorSuite((Range(1.0, pairs),)) if pairs else None
    while True:
        x = _team_state(rng, team)
        for i in range(team.size):
            if team.has_altitude(i):
                x[team.position_idx(i)[2]] = rng.uniform(0.0, 1000.0)
        if far is None or far.row_distance(x, team).min() >= min_range:
            return x


def check_sensor(sensor, seed: int = 0, n: int | None = None, team=None) -> None:
    """A sensor component conforms: Jacobian equals dual numbers and differences; compiled.

    * ``jacobian`` equals exact derivatives of ``evaluate`` by the dual numbers of
      :mod:`estimation.observability.dual` (rtol 1e-9) and central differences of
      ``h`` (rtol 1e-5);
    * the compiled ``row_value`` / ``row_gradient`` equal ``h`` / ``jacobian`` at 1e-9.

    On ``team`` (default: ``n`` unicycles, at least two; :func:`mixed_team` for
    airplanes and ground vehicles together).
    """
    from estimation import compiled
    from estimation.observability import dual
    from estimation.sensors import SensorSuite

    n = sensor.vehicles_needed if n is None else n
    team = models.Team.uniform(max(n, 2)) if team is None else team
    x = random_team_state(np.random.default_rng(seed), team, min_range=50.0)
    H = sensor.jacobian(x, team)
    assert H.shape == (sensor.rows, x.size)
    exact = np.zeros_like(H)
    for k in range(x.size):
        z = [dual.Dual(float(v), 1.0 if i == k else 0.0, 1) for i, v in enumerate(x)]
        for r, val in enumerate(sensor.evaluate(z, team)):
            exact[r, k] = dual.split(val, 1)[1] if isinstance(val, dual.Dual) else 0.0
    np.testing.assert_allclose(H, exact, rtol=1e-9, atol=1e-12)
    fd = central_diff(lambda y: sensor.h(y, team), x, np.full(sensor.rows, sensor.wrapped))
    np.testing.assert_allclose(H, fd, rtol=1e-5, atol=1e-7)
    suite = SensorSuite((sensor,))
    kern = compiled.kernels()
    kinds, idx, par, cols, ncols = compiled.pack_rows(suite, 0.1, team)[:5]
    g = np.zeros((1, cols.shape[1]))
    h = sensor.h(x, team)
    for j in range(suite.dim):
        v = kern.row_value(kinds[j], x, idx, par, j)
        if sensor.wrapped:
            v = models.wrap_angle(v)
        np.testing.assert_allclose(v, h[j], rtol=1e-9, atol=1e-12)
        kern.row_gradient(kinds[j], x, idx, par, j, g, 0)
        dense = np.zeros(x.size)
        dense[cols[j, : ncols[j]]] = g[0, : ncols[j]]
        np.testing.assert_allclose(dense, H[j], rtol=1e-9, atol=1e-12)


def check_filter(name: str, seed: int = 0, runs: int = 200) -> None:
    """A filter conforms on the compiled engines (Monte Carlo and rollout).

    * on a linear model — the headings with a compass, vehicles at rest (``v = 0``:
      ``θ_k = θ_{k−1} + ω Δt``, ``z = θ``) — its heading estimates and variances equal
      the scalar Kalman filter's on the same draws (1e-9);
    * its covariance rollout stays symmetric positive semi-definite;
    * its ANEES on a small Monte Carlo of the weaving pair, taken in the filter's
      own error coordinates, lies within the 99.9 % chi-square bounds.  For
      ``"ekf"`` the rollout also equals :func:`numpy_rollout` at 1e-9 (the other
      filters have their own oracles: :func:`filterpy_ukf_run`, :func:`numpy_inekf_run`).
    """
    from estimation.montecarlo.result import anees_bounds
    from estimation.rollout import FilterConfig, covariance_rollout
    from estimation.sensors import Compass, Range, SensorSuite

    dt, K = 0.1, 200
    rng = np.random.default_rng(seed)
    # ---- linear: headings with a compass
    sw, sc = 0.01, 0.02
    cfg = FilterConfig(
        dt, np.diag([0.5**2, sw**2] * 2), SensorSuite((Compass(sc, (0, 1)),)), filter=name
    )
    U = np.zeros((K, 4))
    U[:, [1, 3]] = [0.05, -0.03]
    X = [np.array([0.0, 0.0, 0.3, 500.0, 0.0, -1.0])]
    for u in U:
        X.append(models.team_step(X[-1], u, dt))
    X = np.array(X)
    draws = montecarlo.draw_noise(rng, 3, K, 2)
    P0 = np.diag([1.0, 1.0, 0.04, 1.0, 1.0, 0.09])
    res = montecarlo.simulate(X, U, np.ones((K, 2), bool), (K, K), cfg, draws, P0=P0, keep=3)
    x0 = X[0] + draws.initial @ np.sqrt(P0).T
    for i, th in enumerate((2, 5)):
        m, p = x0[:, th].copy(), np.full(3, P0[th, th])
        for k in range(K):
            m += (U[k, 2 * i + 1] + sw * draws.odometry[:, k, 2 * i + 1]) * dt  # predict
            p += (sw * dt) ** 2
            z = X[k + 1, th] + sc * draws.measurement[:, k, i]
            gain = p / (p + sc**2)  # update
            m += gain * models.wrap_angle(z - models.wrap_angle(m))
            p = (1 - gain) ** 2 * p + gain**2 * sc**2
            np.testing.assert_allclose(res.est_history[:, k + 1, th], m, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(res.cov_history[:, k + 1, th, th], p, rtol=1e-9)
    # ---- a weaving pair with range: PSD rollout, ANEES
    t = np.arange(K) * dt
    U = np.zeros((K, 4))
    U[:, [0, 2]] = 30.0
    U[:, 1] = 0.12 * np.cos(2 * np.pi * 0.05 * t)
    U[:, 3] = -0.08 * np.sin(2 * np.pi * 0.03 * t)
    Xs = [np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0])]
    for u in U:
        Xs.append(models.team_step(Xs[-1], u, dt))
    X = np.array(Xs)
    cfg = FilterConfig(dt, np.diag([0.5**2, 0.003**2] * 2), SensorSuite((Range(1.0),)), filter=name)
    P0 = np.diag([4.0, 4.0, 1e-4, 9.0, 9.0, 4e-4])
    hist = covariance_rollout(X, U, P0, cfg, history=True)
    assert np.allclose(hist, np.swapaxes(hist, -1, -2), rtol=0, atol=1e-9 * np.abs(hist).max())
    assert np.linalg.eigvalsh(hist).min() >= -1e-9 * np.abs(hist).max()
    if name == "ekf":
        ref = numpy_rollout(X, U, P0, cfg, history=True)
        np.testing.assert_allclose(hist, ref, rtol=1e-9, atol=1e-12)
    draws = montecarlo.draw_noise(rng, runs, K, 1)
    mc = montecarlo.simulate(X, U, np.ones((K, 2), bool), (K, K), cfg, draws, P0=P0)
    summary = mc.summary()
    anees = summary.anees()[0]
    lo, hi = anees_bounds(runs, summary.mean_dof()[0], level=0.999)
    assert lo <= anees <= hi, f"{name}: ANEES {anees:.3g} outside [{lo:.3g}, {hi:.3g}]"
