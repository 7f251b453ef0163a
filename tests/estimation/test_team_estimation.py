"""Reference tests of the estimation layer for teams of N vehicles with links and beacons.

The numba kernel and the batched numpy EKF are held to a filterpy
``ExtendedKalmanFilter`` per-run loop (the helpers of ``test_montecarlo``) for
three vehicles measuring range on some pairs only (one with its own
``max_range``) and ranging to a beacon heard part of the time; the beacon
range's Jacobian to finite differences; the covariance to stay symmetric
positive definite with beacons (hypothesis) and PSD when a range is far more
precise than float64 can resolve (issue 11 item 6).
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from estimation import ekf, montecarlo, psd
from estimation.models import Team
from estimation.montecarlo import kernel
from estimation.rollout import FilterConfig, covariance_rollout
from estimation.sensors import BeaconRange, Bearing, Range, SensorSuite, sensor_kinds
from estimation.testing import (
    check_component_jacobian,
    check_engine,
    numpy_ekf,
    random_state,
    three_vehicles,
)
from planner.families import make_family
from planner.problem.filtering import filter_config
from planner.problem.scenario import load_scenario
from planner.testing import weaving_pair

DT = 0.1

P0_3 = np.diag([4.0, 4.0, 1e-4, 9.0, 9.0, 4e-4, 1.0, 1.0, 1e-4])
BEACON = BeaconRange(0.5, (400.0, -150.0), (0, 2), max_range=300.0)


def team_config(bearing: bool = False) -> FilterConfig:
    """Range on (0, 1) without limit and on (1, 2) up to 450 m (no (0, 2) link), one beacon."""
    comps = (Range(1.0, ((0, 1), (1, 2)), max_range=(np.inf, 450.0)), BEACON)
    if bearing:
        comps += (Bearing(0.01, ((0, 1),)),)
    return FilterConfig(dt=DT, control_cov=np.diag([0.25, 9e-6] * 3), sensors=SensorSuite(comps))


@pytest.mark.parametrize("bearing", [False, True], ids=["links+beacon", "links+beacon+bearing"])
def test_team_with_links_and_a_beacon_equals_numpy_ekf_and_filterpy(bearing):
    X, U, moving, arrival = three_vehicles()
    cfg = team_config(bearing)
    draws = montecarlo.draw_noise(np.random.default_rng(8), 3, len(U), cfg.measurement_dim, 3)
    res, _, _, _, active = check_engine(X, U, moving, arrival, cfg, draws, P0_3)
    # Not vacuous: the (1, 2) link and both beacon rows are on for part of the path only,
    # the (0, 1) link always; the beacon makes the team's mean (common mode) observable.
    rows = {"ρ01": 0, "ρ12": 1, "b0": 2, "b2": 3}
    assert active[:, rows["ρ01"]].all()
    for r in ("ρ12", "b0", "b2"):
        assert 10 < active[:, rows[r]].sum() < len(U) - 10, r
    blind = dataclasses.replace(cfg, sensors=SensorSuite(cfg.sensors.components[:1]))
    no_beacon = montecarlo.simulate(X, U, moving, arrival, blind, _without_beacon(draws), P0=P0_3)
    common, _ = res.formation_errors()
    common_nb, _ = no_beacon.formation_errors()
    assert np.mean(common**2) < np.mean(common_nb**2)


def _without_beacon(draws: montecarlo.NoiseDraws) -> montecarlo.NoiseDraws:
    return montecarlo.NoiseDraws(draws.odometry, draws.measurement[..., :2], draws.initial)


def test_two_vehicles_without_beacon_are_unchanged():
    # The thesis preset through filter_config (two vehicles, one range, no limit): the
    # kernel equals the numpy EKF path to 1e-9, and the PSD floor never fires there.
    scenario = load_scenario("thesis")
    traj = make_family("sine-outphase", scenario)[0]
    cfg = filter_config(scenario)
    assert cfg.sensors.dim == 1 and not cfg.sensors.beacons
    k = 300
    X, U, mov = traj.states[: k + 1], traj.controls[:k], traj.moving()[:k]
    draws = montecarlo.draw_noise(np.random.default_rng(3), 4, k, 1)
    P0 = scenario.initial_covariance()
    res = montecarlo.simulate(X, U, mov, (k, k), cfg, draws, P0=P0, keep=4)
    xs, Ps, _ = numpy_ekf(X, U, mov, dataclasses.replace(cfg, dt=DT), draws, P0)
    np.testing.assert_allclose(res.est_history, np.swapaxes(xs, 0, 1), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.cov_history, np.swapaxes(Ps, 0, 1), rtol=1e-9, atol=1e-12)
    H = cfg.sensors.jacobian(X[1:])
    assert not psd.lost_rows(Ps[1:, 0], Ps[:-1, 0], H).any()


def test_beacon_range_jacobian_matches_finite_differences():
    rng = np.random.default_rng(4)
    for sensor in (BeaconRange(1.0, (120.0, -40.0), (0, 2)), BeaconRange(2.0, (0.0, 0.0), (1,))):
        for _ in range(20):
            check_component_jacobian(sensor, random_state(rng, 3))
    # the analytic values: ρ = ‖b − p_i‖, ∂ρ/∂p_i = (p_i − b)/ρ, nothing on θ or other vehicles
    x = np.array([3.0, 4.0, 0.7, 10.0, 10.0, 0.0])
    b = BeaconRange(1.0, (0.0, 0.0), (0, 1))
    np.testing.assert_allclose(b.h(x), [5.0, np.hypot(10, 10)])
    np.testing.assert_allclose(b.jacobian(x)[0], [0.6, 0.8, 0, 0, 0, 0])
    np.testing.assert_allclose(b.row_distance(x), b.h(x))


def test_suite_rows_with_per_pair_ranges_and_a_beacon():
    suite = SensorSuite(
        (Range(1.0, ((0, 1), (1, 2)), max_range=(100.0, 300.0)), BEACON), max_range=250.0
    )
    np.testing.assert_array_equal(suite.row_max_range(), [100.0, 250.0, 250.0, 250.0])
    np.testing.assert_array_equal(suite.row_pairs(), [[0, 1], [1, 2], [0, 0], [2, 2]])
    np.testing.assert_array_equal(
        suite.anchors(), [[0, 0, 0], [0, 0, 0], [400, -150, 0], [400, -150, 0]]
    )
    assert suite.beacons == (BEACON,) and suite.vehicles_needed == 3
    x = np.array([400.0, 0.0, 0.0, 400.0, 150.0, 0.0, 400.0, -150.0 + 5e-7, 0.0])
    # ρ01 = 150 > 100; ρ12 = 300 > 250; vehicle 0 150 m from the beacon; vehicle 2 on it
    np.testing.assert_allclose(suite.row_distance(x), [150.0, 300.0, 150.0, 5e-7])
    np.testing.assert_array_equal(suite.in_range(x), [False, False, True, True])
    np.testing.assert_array_equal(suite.gated(x), [False, False, False, True])
    np.testing.assert_array_equal(suite.usable(x), [False, False, True, False])
    kinds, idx, par = kernel.pack_rows(suite, DT, Team.uniform(3))[:3]
    ids = list(sensor_kinds().values())
    assert [ids[k].name for k in kinds] == ["range", "range", "beacon range", "beacon range"]
    np.testing.assert_array_equal(idx[:, 0], [0, 3, 0, 6])  # observers' positions
    np.testing.assert_array_equal(idx[:, 2], [3, 6, -1, -1])  # targets': none for a beacon
    np.testing.assert_array_equal(par[:, :3], suite.anchors())
    np.testing.assert_array_equal(par[:, 3:], 0.0)  # ground vehicles at altitude 0
    # a bearing pair's two rows share its max_range; from_names keeps today's "no limit"
    both = Bearing(0.01, ((0, 1), (1, 2)), max_range=(10.0, 20.0))
    np.testing.assert_array_equal(both.row_max_range(), [10.0, 10.0, 20.0, 20.0])
    assert np.isinf(SensorSuite.from_names(("range", "bearing")).row_max_range()).all()


# ----------------------------------------------------- SPD with beacons (hypothesis)
coord = st.floats(-2000.0, 2000.0, allow_nan=False)
pos_var = st.floats(1e-2, 1e4)


@settings(max_examples=60, deadline=None)
@given(
    x=st.lists(coord, min_size=6, max_size=6),
    var=st.lists(pos_var, min_size=3, max_size=3),
    b=st.tuples(coord, coord),
    sigma=st.floats(1e-2, 10.0),
)
def test_update_keeps_covariance_spd_with_beacons(x, var, b, sigma):
    xs = np.array([x[0], x[1], 0.3, x[2], x[3], -1.0, x[4], x[5], 2.0])
    suite = SensorSuite((Range(1.0, ((0, 1), (0, 2), (1, 2))), BeaconRange(sigma, b, (0, 1, 2))))
    assume(suite.row_distance(xs).min() >= 1.0)  # lines of sight defined (gate tested above)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(9, 9))
    P = A @ A.T * 1e-3 + np.diag(np.repeat(var, 3) * np.tile([1, 1, 1e-6], 3))
    z = suite.h(xs) + rng.normal(size=suite.dim)
    x1, P1, _ = ekf.update(xs, P, z, suite)
    np.testing.assert_array_equal(P1, P1.T)
    assert np.linalg.eigvalsh(P1).min() > 0
    assert np.trace(P1) <= np.trace(P) * (1 + 1e-12)


def test_rollout_with_beacon_equals_kernel_covariance_at_zero_noise():
    # With zero noise draws the kernel's estimate is the truth, so its covariance is the
    # covariance rollout's along the nominal states (H at X[k+1], same rows taken).
    X, U, moving, arrival = three_vehicles(120)
    cfg = team_config()
    zero = montecarlo.NoiseDraws(
        np.zeros((1, 120, 6)), np.zeros((1, 120, cfg.measurement_dim)), np.zeros((1, 9))
    )
    res = montecarlo.simulate(X, U, moving, arrival, cfg, zero, P0=P0_3, keep=1)
    roll = covariance_rollout(X, U, P0_3, cfg, moving=moving, history=True)
    np.testing.assert_allclose(res.cov_history[0], roll, rtol=1e-9, atol=1e-12)


# ----------------------------------------------------- issue 11 item 6: tiny noise
@pytest.mark.parametrize("sigma", [1e-9, 1e-7])
def test_tiny_range_noise_keeps_the_covariance_psd(sigma):
    # Before: σρ = 1e-9 m left P with eigenvalues ≈ −2e-15 (NEES −1e24).  Now the
    # kernel and the numpy EKF floor P when an update exhausts float64 (estimation.psd).
    traj = weaving_pair(steps=200, hold1=0)
    cfg = FilterConfig(
        dt=DT,
        control_cov=np.diag([0.5**2, 0.003**2] * 2),
        sensors=SensorSuite((Range(sigma),)),
    )
    P0 = np.diag([4.0, 4.0, 1e-4, 9.0, 9.0, 4e-4])
    draws = montecarlo.draw_noise(np.random.default_rng(5), 6, traj.steps, 1)
    res = montecarlo.simulate(
        traj.states, traj.controls, traj.moving(), traj.arrival_step, cfg, draws, P0=P0, keep=6
    )
    _, Ps, _ = numpy_ekf(traj.states, traj.controls, traj.moving(), cfg, draws, P0)
    # (old code: smallest eigenvalue −1.4e-14 in the kernel, −1.4e-13 in numpy; one NEES < 0)
    for name, P in (("kernel", res.cov_history), ("numpy", Ps)):
        assert np.linalg.eigvalsh(P).min() > 0, name
    e = res.est_final - traj.states[-1]
    nees = np.einsum("ri,ri->r", e, np.linalg.solve(res.cov_final, e[..., None])[..., 0])
    assert (nees > 0).all()


def test_eigen_floor_and_keep_psd():
    # A covariance with one eigenvalue at −1e-15: the floor raises it to τ and leaves the
    # others; keep_psd touches only the runs whose row variance was lost.
    rng = np.random.default_rng(6)
    V = np.linalg.qr(rng.normal(size=(6, 6)))[0]
    lam = np.array([-1e-15, 1e-3, 1.0, 4.0, 9.0, 100.0])
    P = (V * lam) @ V.T
    F = psd.eigen_floor(P)
    tau = psd.PSD_RTOL * np.diag(P).max()
    got = np.linalg.eigvalsh(F)  # reconstruction round-off ≈ ε · 100 = 2e-14
    np.testing.assert_allclose(got, np.r_[tau, lam[1:]], rtol=1e-9, atol=1e-13)
    assert got[0] > 0.9 * tau
    h = V[:, :1].T  # the direction of the lost eigenvalue, prior variance 1 there
    prior = (V * np.abs(lam).clip(1.0)) @ V.T
    assert psd.lost_rows(P, prior, h).item()
    good = (V * np.abs(lam)) @ V.T
    out = psd.keep_psd(np.stack([P, good]), np.stack([prior, prior]), np.stack([h, 0 * h]))
    np.testing.assert_array_equal(out[1], good)
    assert np.linalg.eigvalsh(out[0]).min() > 0


# ----------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: BeaconRange(0.0, (0, 0)), "beacon range: expected sigma as a positive finite"),
        (lambda: BeaconRange(np.inf, (0, 0)), "expected sigma as a positive finite number"),
        (lambda: BeaconRange(1e200, (0, 0)), "sigma whose square is a positive finite float64"),
        (lambda: Range(1e-170), "range: expected sigma whose square is a positive finite"),
        (
            lambda: BeaconRange(1.0, (0.0,)),
            r"position as two or three finite numbers \(x, y\[, z\]\)",
        ),
        (lambda: BeaconRange(1.0, (0.0, 1.0, 2.0, 3.0)), "position as two or three finite"),
        (lambda: BeaconRange(1.0, (0.0, np.nan)), "position as two or three finite numbers"),
        (lambda: BeaconRange(1.0, (0.0, 0.0, np.inf)), "position as two or three finite numbers"),
        (lambda: BeaconRange(1.0, "ab"), "position as two or three finite numbers"),
        (lambda: BeaconRange(1.0, (0, 0), ()), "vehicles as a non-empty sequence"),
        (lambda: BeaconRange(1.0, (0, 0), (0, -1)), "vehicles as a non-empty sequence"),
        (lambda: BeaconRange(1.0, (0, 0), (1, 1)), r"each vehicle once, got \(1, 1\)"),
        (lambda: BeaconRange(1.0, (0, 0), max_range=0.0), "max_range as a positive number"),
        (lambda: BeaconRange(1.0, (0, 0), max_range=np.nan), "max_range as a positive number"),
        (lambda: Range(1.0, max_range=-5.0), "range: expected max_range as a positive number"),
        (lambda: Range(1.0, max_range=True), "expected max_range as a positive number"),
        (
            lambda: Range(1.0, ((0, 1), (1, 2)), max_range=(10.0,)),
            r"one number or one per pair \(2\), got 1 values",
        ),
        (
            lambda: Bearing(0.01, ((0, 1),), max_range=(0.0,)),
            "bearing: expected max_range as a positive number",
        ),
        (lambda: BeaconRange(1.0, (0, 0), (3,)).h(np.zeros(9)), "at least 4 vehicles"),
    ],
)
def test_bad_beacons_and_ranges_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()
