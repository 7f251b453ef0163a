"""Reference tests of the batched EKF steps in :mod:`estimation.ekf`.

The batched functions are compared with filterpy run by run on the same noise
draws, with a reference model written out here in scalar form (independent of
:mod:`estimation.models`), and with a plain Kalman filter on linear models.
"""

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation import ekf, models
from estimation.sensors import Bearing, Range, SensorSuite
from planner.problem.trajectory import Trajectory

DT = 0.1
SIGMA_V, SIGMA_W, SIGMA_RHO, SIGMA_BETA = 0.5, 0.003, 1.0, 0.01
CONTROL_COV = np.diag([SIGMA_V**2, SIGMA_W**2] * 2)


def curved_pair(steps: int, dt: float = DT, speed: float = 30.0) -> Trajectory:
    """Two vehicles weaving along sinusoids of different wavelength and phase."""
    s = speed * dt * np.arange(steps + 1)
    p1 = np.column_stack([s, 60.0 * np.sin(2 * np.pi * s / 615.38)])
    p2 = np.column_stack([s, 300.0 + 60.0 * np.sin(2 * np.pi * s / 666.67 + 1.0)])
    return Trajectory.from_positions(dt, (p1, p2), planner="test-curves")


# ------------------------------------------------------- scalar reference model


def ref_f(x, u, dt):
    out = np.array(x, dtype=float)
    for i in range(2):
        th = x[3 * i + 2]
        out[3 * i] += u[2 * i] * math.cos(th) * dt
        out[3 * i + 1] += u[2 * i] * math.sin(th) * dt
        out[3 * i + 2] += u[2 * i + 1] * dt
    return out


def ref_FG(x, u, dt):
    F, G = np.eye(6), np.zeros((6, 4))
    for i in range(2):
        th, v, r = x[3 * i + 2], u[2 * i], 3 * i
        F[r, r + 2] = -v * math.sin(th) * dt
        F[r + 1, r + 2] = v * math.cos(th) * dt
        G[r, 2 * i] = math.cos(th) * dt
        G[r + 1, 2 * i] = math.sin(th) * dt
        G[r + 2, 2 * i + 1] = dt
    return F, G


def ref_h(x, use_bearing):
    dx, dy = x[3] - x[0], x[4] - x[1]
    rho = math.hypot(dx, dy)
    if not use_bearing:
        return np.array([rho])
    b1 = math.atan2(dy, dx) - x[2]
    b2 = math.atan2(-dy, -dx) - x[5]
    return np.array([rho, *models.wrap_angle(np.array([b1, b2]))])


def ref_H(x, use_bearing):
    dx, dy = x[3] - x[0], x[4] - x[1]
    r2 = dx * dx + dy * dy
    rho = math.sqrt(r2)
    rows = [[-dx / rho, -dy / rho, 0, dx / rho, dy / rho, 0]]
    if use_bearing:
        rows.append([dy / r2, -dx / r2, -1, -dy / r2, dx / r2, 0])
        rows.append([dy / r2, -dx / r2, 0, -dy / r2, dx / r2, -1])
    return np.array(rows, dtype=float)


class PairEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the pair kinematics as the state transition."""

    def __init__(self, dim_z: int, dt: float) -> None:
        super().__init__(dim_x=6, dim_z=dim_z)
        self.dt = dt

    def predict_x(self, u=0):
        self.x = ref_f(self.x, u, self.dt)


def suite_of(use_bearing: bool, sigma_range: float = SIGMA_RHO, sigma_bearing: float = SIGMA_BETA):
    names = ("range", "bearing") if use_bearing else ("range",)
    return SensorSuite.from_names(names, sigma_range, sigma_bearing)


def bearing_residual(a, b):
    y = np.subtract(a, b)
    y[1:] = models.wrap_angle(y[1:])
    return y


def draw_problem(traj: Trajectory, runs: int, use_bearing: bool, seed: int):
    """Initial estimates, measured controls and measurements for ``runs`` runs."""
    rng = np.random.default_rng(seed)
    X, U = traj.states, traj.controls
    K = traj.steps
    P0 = np.diag([4.0, 4.0, 1e-4, 4.0, 4.0, 1e-4])
    x0 = X[0] + rng.normal(size=(runs, 6)) * np.sqrt(np.diag(P0))
    u_meas = U + rng.normal(size=(runs, K, 4)) * np.array([SIGMA_V, SIGMA_W] * 2)
    truth_z = np.array([ref_h(x, use_bearing) for x in X[1:]])  # (K, m)
    m = truth_z.shape[-1]
    sig = np.array([SIGMA_RHO, SIGMA_BETA, SIGMA_BETA][:m])
    z = truth_z + rng.normal(size=(runs, K, m)) * sig
    if use_bearing:
        z[..., 1:] = models.wrap_angle(z[..., 1:])
    R = np.diag(sig**2)
    return x0, P0, u_meas, z, R


@pytest.mark.parametrize("use_bearing", [False, True], ids=["range", "range+bearing"])
def test_batched_ekf_equals_filterpy_loop(use_bearing):
    traj = curved_pair(steps=300)
    runs = 4
    x0, P0, u_meas, z, R = draw_problem(traj, runs, use_bearing, seed=2024 + use_bearing)
    K = traj.steps
    suite = suite_of(use_bearing)
    np.testing.assert_allclose(suite.covariance(), R, rtol=1e-15)

    # Batched over runs.
    x = x0.copy()
    P = np.broadcast_to(P0, (runs, 6, 6)).copy()
    xs, Ps = np.empty((K, runs, 6)), np.empty((K, runs, 6, 6))
    for k in range(K):
        x, P = ekf.predict(x, P, u_meas[:, k], DT, CONTROL_COV)
        x, P, gated = ekf.update(x, P, z[:, k], suite)
        assert not gated.any()
        xs[k], Ps[k] = x, P

    # filterpy, one run at a time.
    residual = bearing_residual if use_bearing else np.subtract
    for r in range(runs):
        f = PairEKF(dim_z=R.shape[0], dt=DT)
        f.x = x0[r].copy()
        f.P = P0.copy()
        for k in range(K):
            F, G = ref_FG(f.x, u_meas[r, k], DT)
            f.F = F
            f.Q = G @ CONTROL_COV @ G.T
            f.predict(u=u_meas[r, k])
            f.update(
                z[r, k],
                HJacobian=ref_H,
                Hx=ref_h,
                R=R,
                args=(use_bearing,),
                hx_args=(use_bearing,),
                residual=residual,
            )
            np.testing.assert_allclose(xs[k, r], f.x, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(Ps[k, r], f.P, rtol=1e-9, atol=1e-12)

    # The comparison is not vacuous: the updates shrank P below pure propagation.
    P_prop = P0.copy()
    for k in range(K):
        F, G = ref_FG(traj.states[k], traj.controls[k], DT)
        P_prop = F @ P_prop @ F.T + G @ CONTROL_COV @ G.T
    assert np.trace(Ps[-1, 0]) < np.trace(P_prop)


# ------------------------------------------------------------ linear models


def thesis_1d_system():
    A, B, C = models.linear_1d_model()
    dt = 0.5
    F = np.eye(4) + A * dt  # exact: A is nilpotent (A² = 0)
    np.testing.assert_array_equal(A @ A, np.zeros((4, 4)))
    G = B * dt
    Sigma = np.diag([0.2**2, 0.3**2])
    R = np.diag([1.0, 0.1**2])
    return F, G, C, Sigma, R


def random_6d_system(rng):
    F = np.eye(6) + 0.1 * rng.normal(size=(6, 6))
    G = rng.normal(size=(6, 4))
    H = rng.normal(size=(2, 6))
    Sigma = np.diag(rng.uniform(0.1, 1.0, 4))
    L = rng.normal(size=(2, 2))
    R = L @ L.T + 0.5 * np.eye(2)
    return F, G, H, Sigma, R


@pytest.mark.parametrize("system", ["thesis-1d", "random-6d"])
def test_linear_model_equals_filterpy_kalman_filter(system):
    rng = np.random.default_rng(99)
    F, G, H, Sigma, R = thesis_1d_system() if system == "thesis-1d" else random_6d_system(rng)
    n, p, m = F.shape[0], G.shape[1], H.shape[0]
    runs, steps = 3, 120
    Q = G @ Sigma @ G.T

    # Truth, inputs and measurements.
    x_true = rng.normal(size=(runs, n))
    x0 = x_true + rng.normal(size=(runs, n))
    P0 = np.stack([np.diag(rng.uniform(0.5, 2.0, n)) for _ in range(runs)])
    u = rng.normal(size=(runs, steps, p))
    w = rng.multivariate_normal(np.zeros(p), Sigma, size=(runs, steps))
    v = rng.multivariate_normal(np.zeros(m), R, size=(runs, steps))
    zs = np.empty((runs, steps, m))
    for k in range(steps):
        x_true = x_true @ F.T + (u[:, k] + w[:, k]) @ G.T
        zs[:, k] = x_true @ H.T + v[:, k]

    # Batched: ekf.propagate_cov and ekf.gain_and_joseph with linear F, G, H.
    x, P = x0.copy(), P0.copy()
    hist = []
    for k in range(steps):
        x = x @ F.T + u[:, k] @ G.T
        P = ekf.propagate_cov(P, F, G, Sigma)
        Kg, P = ekf.gain_and_joseph(P, H, R)
        x = x + (Kg @ (zs[:, k] - x @ H.T)[..., None])[..., 0]
        hist.append((x.copy(), P.copy(), Kg.copy()))

    for r in range(runs):
        kf = KalmanFilter(dim_x=n, dim_z=m, dim_u=p)
        kf.x, kf.P = x0[r].copy(), P0[r].copy()
        kf.F, kf.B, kf.Q, kf.H, kf.R = F, G, Q, H, R
        for k in range(steps):
            kf.predict(u=u[r, k])
            kf.update(zs[r, k])
            xb, Pb, Kb = hist[k]
            np.testing.assert_allclose(xb[r], kf.x, rtol=1e-9, atol=1e-10)
            np.testing.assert_allclose(Pb[r], kf.P, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(Kb[r], kf.K, rtol=1e-9, atol=1e-12)


def test_joseph_equals_standard_form_for_optimal_gain():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(8, 6, 6))
    P = A @ np.swapaxes(A, -1, -2) + np.eye(6)
    H = rng.normal(size=(8, 3, 6))
    R = np.diag([1.0, 0.5, 0.2])
    K, P_new = ekf.gain_and_joseph(P, H, R)
    S = H @ P @ np.swapaxes(H, -1, -2) + R
    np.testing.assert_allclose(K, P @ np.swapaxes(H, -1, -2) @ np.linalg.inv(S), rtol=1e-9)
    # (I − K H) P  and  P − K S Kᵀ
    np.testing.assert_allclose(P_new, (np.eye(6) - K @ H) @ P, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(P_new, P - K @ S @ np.swapaxes(K, -1, -2), rtol=1e-9, atol=1e-10)


# ----------------------------------------------------- invariants (hypothesis)


def random_spd(rng, n, log10_lo, log10_hi):
    Qm, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Qm @ np.diag(10.0 ** rng.uniform(log10_lo, log10_hi, n)) @ Qm.T


def assert_spd(P):
    scale = np.abs(P).max()
    np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-12 * scale)
    assert np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    use_bearing=st.booleans(),
    log_spread=st.floats(0.0, 6.0),
    sigma_range=st.floats(0.05, 20.0),
)
def test_covariance_stays_spd_and_update_never_increases_trace(
    seed, use_bearing, log_spread, sigma_range
):
    rng = np.random.default_rng(seed)
    batch = 4
    x = np.column_stack(
        [
            rng.uniform(-500, 500, batch),
            rng.uniform(-500, 500, batch),
            rng.uniform(-np.pi, np.pi, batch),
            rng.uniform(-500, 500, batch),
            rng.uniform(-500, 500, batch) + 1000.0,
            rng.uniform(-np.pi, np.pi, batch),
        ]
    )
    P = np.stack([random_spd(rng, 6, -log_spread / 2, log_spread / 2) for _ in range(batch)])
    Sigma = np.diag(np.tile(10.0 ** rng.uniform(-4, 0, 2), 2))
    suite = suite_of(use_bearing, sigma_range, 10.0 ** rng.uniform(-3, -1))
    R = suite.covariance()
    for _ in range(10):
        u = np.column_stack(
            [
                rng.uniform(0, 40, batch),
                rng.uniform(-0.2, 0.2, batch),
                rng.uniform(0, 40, batch),
                rng.uniform(-0.2, 0.2, batch),
            ]
        )
        x, P_pred = ekf.predict(x, P, u, DT, Sigma)
        for b in range(batch):
            assert_spd(P_pred[b])
        h = suite.h(x)
        z = h + rng.normal(size=h.shape) * np.sqrt(np.diag(R))
        x, P, gated = ekf.update(x, P_pred, z, suite)
        assert not gated.any()
        tr_pred = np.trace(P_pred, axis1=-2, axis2=-1)
        tr_post = np.trace(P, axis1=-2, axis2=-1)
        assert (tr_post <= tr_pred * (1 + 1e-12)).all()
        assert (tr_post < tr_pred).all()  # a range update always informs
        for b in range(batch):
            assert_spd(P[b])


# ----------------------------------------------------------------- gating


@pytest.mark.parametrize("use_bearing", [False, True], ids=["range", "range+bearing"])
def test_gating_and_inactive_runs_keep_their_prior(use_bearing):
    rng = np.random.default_rng(3)
    x = np.array(
        [
            [100.0, 50.0, 0.3, 100.0, 50.0, -0.2],  # coincident: ρ = 0, gated
            [100.0, 50.0, 0.3, 100.0 + 5e-7, 50.0, -0.2],  # ρ < 1e-6, gated
            [100.0, 50.0, 0.3, 100.0 + 2e-6, 50.0, -0.2],  # just above: updated
            [0.0, 0.0, 0.0, 300.0, 400.0, 1.0],  # normal: updated
            [0.0, 0.0, 0.0, 300.0, 400.0, 1.0],  # normal but inactive
            [7.0, 7.0, 0.0, 7.0, 7.0, 1.0],  # coincident but inactive: not counted
        ]
    )
    P = np.stack([random_spd(rng, 6, -1, 1) for _ in range(len(x))])
    suite = suite_of(use_bearing, 1.0, 0.01)
    z = suite.h(x) + rng.normal(size=(len(x), suite.dim))
    active = np.array([True, True, True, True, False, False])

    x_new, P_new, gated = ekf.update(x, P, z, suite, active=active[:, None])

    np.testing.assert_array_equal(gated, [True, True, False, False, False, False])
    assert np.isfinite(x_new).all() and np.isfinite(P_new).all()
    for r in (0, 1, 4, 5):
        np.testing.assert_array_equal(x_new[r], x[r])
        np.testing.assert_array_equal(P_new[r], P[r])
    for r in (2, 3):
        assert np.trace(P_new[r]) < np.trace(P[r])
        assert not np.array_equal(x_new[r], x[r])
    # The updated runs equal updating them alone.
    x_alone, P_alone, g_alone = ekf.update(x[2:4], P[2:4], z[2:4], suite)
    np.testing.assert_array_equal(g_alone, [False, False])
    np.testing.assert_allclose(x_new[2:4], x_alone, rtol=1e-14)
    np.testing.assert_allclose(P_new[2:4], P_alone, rtol=1e-14)
    # Scalar `active=False` keeps every prior and counts nothing.
    x_off, P_off, g_off = ekf.update(x, P, z, suite, active=False)
    np.testing.assert_array_equal(x_off, x)
    np.testing.assert_array_equal(P_off, P)
    assert not g_off.any()


def test_bearing_residual_is_wrapped():
    # Vehicle 2 right behind vehicle 1: β1 sits at ±π, where a measurement of
    # −π + ε against a prediction of π − ε is a small residual, not a 2π one.
    rng = np.random.default_rng(6)
    x = np.array([[300.0, 0.0, 0.0, 0.0, 0.0, 0.0]] * 3)
    x[:, 4] = [1e-3, -1e-3, 0.0]  # predicted β1 just below +π, just above −π, at −π
    P = np.stack([random_spd(rng, 6, -1, 1) for _ in range(3)])
    suite = suite_of(True, 1.0, 0.01)
    h = suite.h(x)
    z = h + np.array([0.5, 0.004, 0.004])
    z[:, 1:] = models.wrap_angle(z[:, 1:])
    x_a, P_a, _ = ekf.update(x, P, z, suite)
    # The same measurement written with a different number of turns.
    x_b, P_b, _ = ekf.update(x, P, z + [0.0, 2 * np.pi, -4 * np.pi], suite)
    np.testing.assert_allclose(x_a, x_b, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(P_a, P_b, rtol=1e-12)
    # A small residual makes a small correction (≪ 2π·K).
    assert np.abs(x_a - x).max() < 1.0


def test_predict_matches_reference_model():
    rng = np.random.default_rng(8)
    x = rng.normal(size=(5, 6)) * [100, 100, 1, 100, 100, 1]
    u = rng.uniform(0, 1, size=(5, 4)) * [30, 0.1, 30, 0.1]
    P = np.stack([random_spd(rng, 6, -2, 2) for _ in range(5)])
    x_new, P_new = ekf.predict(x, P, u, DT, CONTROL_COV)
    for r in range(5):
        F, G = ref_FG(x[r], u[r], DT)
        np.testing.assert_allclose(x_new[r], ref_f(x[r], u[r], DT), rtol=1e-14)
        np.testing.assert_allclose(
            P_new[r], F @ P[r] @ F.T + G @ CONTROL_COV @ G.T, rtol=1e-12, atol=1e-14
        )


def test_gated_rows_are_left_out_and_the_other_pairs_update():
    # Three vehicles, ranges on (0, 1), (1, 2), (0, 2) and bearings on (1, 2); vehicles 0
    # and 1 within 1e-6 m: their range row is skipped (and counted), the rest update
    # exactly as a suite without that row.
    rng = np.random.default_rng(12)
    x = np.array([[100.0, 50.0, 0.3, 100.0 + 5e-7, 50.0, -0.2, 400.0, -100.0, 1.0]] * 2)
    x[1, 3] += 10.0  # run 1: all apart
    P = np.stack([random_spd(rng, 9, -1, 1) for _ in range(2)])
    ranges = Range(1.0, ((0, 1), (1, 2), (0, 2)))
    suite = SensorSuite((ranges, Bearing(0.01, ((1, 2),))))
    z = suite.h(x) + rng.normal(size=(2, suite.dim)) * np.sqrt(suite.variances())
    x_new, P_new, gated = ekf.update(x, P, z, suite)
    np.testing.assert_array_equal(gated, [True, False])
    rest = SensorSuite((Range(1.0, ((1, 2), (0, 2))), Bearing(0.01, ((1, 2),))))
    x_rest, P_rest, g_rest = ekf.update(x[:1], P[:1], z[:1, 1:], rest)
    assert not g_rest.any()
    np.testing.assert_allclose(x_new[:1], x_rest, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(P_new[:1], P_rest, rtol=1e-12, atol=1e-12)
    x_all, P_all, _ = ekf.update(x[1:], P[1:], z[1:], suite)
    np.testing.assert_array_equal(x_new[1:], x_all)
    np.testing.assert_array_equal(P_new[1:], P_all)
    assert np.trace(P_new[0]) < np.trace(P[0])
