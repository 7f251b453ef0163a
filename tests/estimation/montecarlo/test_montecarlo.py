"""Reference tests of the numba Monte Carlo engine.

The engine is held, on the same standard-normal draws, to the numpy EKF steps of
:mod:`estimation.ekf` and to a filterpy per-run loop, and its dead reckoning to
a plain integration of the same odometry.
"""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats

from estimation import compiled, ekf, layout, models, montecarlo
from estimation.montecarlo.result import chi2_quantile
from estimation.rollout import FilterConfig
from estimation.sensors import Bearing, Range, SensorSuite
from estimation.testing import check_engine, numpy_ekf, scaled_inputs, three_vehicles
from planner.problem.trajectory import Trajectory
from planner.testing import weaving_pair

DT = 0.1
CONTROL_COV = np.diag([0.5**2, 0.003**2] * 2)
P0 = np.diag([4.0, 4.0, 1e-4, 9.0, 9.0, 4e-4])


def config(use_bearing: bool, max_range: float = 1e9) -> FilterConfig:
    names = ("range", "bearing") if use_bearing else ("range",)
    return FilterConfig(
        dt=DT,
        control_cov=CONTROL_COV,
        sensors=SensorSuite.from_names(names, 1.0, 0.01, max_range=max_range),
    )


def run(traj, cfg, draws, P0=P0, keep=None):
    return montecarlo.simulate(
        traj.states,
        traj.controls,
        traj.moving(),
        traj.arrival_step,
        cfg,
        draws,
        P0=P0,
        keep=draws.runs if keep is None else keep,
    )


CASES = {
    "range": (False, 1e9, False),
    "range+bearing": (True, 1e9, False),
    "range+bearing-in-line": (True, 1e9, True),  # a bearing crosses ±π
    "range-max_range": (False, 300.0, False),  # updates only on part of the path
}


@pytest.mark.parametrize("case", list(CASES))
def test_engine_equals_numpy_ekf_and_filterpy(case):
    use_bearing, max_range, in_line = CASES[case]
    traj = weaving_pair(in_line=in_line)
    cfg = config(use_bearing, max_range)
    draws = montecarlo.draw_noise(np.random.default_rng(31), 4, traj.steps, cfg.measurement_dim)
    states, controls, moving = traj.states, traj.controls, traj.moving()
    res, z, u_meas, xs, active = check_engine(
        states, controls, moving, traj.arrival_step, cfg, draws, P0
    )
    # The cases are not vacuous: the updates inform, max_range cuts part of the path,
    # and in line the measured and predicted β12 straddle ±π (residuals need wrapping).
    assert res.final_error().mean() < res.dead_reckoning_error().mean()
    taken = active.all(axis=1).sum()
    assert (0 < taken < traj.steps) == (max_range < 1e9)
    x_pred = models.team_step(xs[:, :-1], u_meas, DT)
    raw = z[..., 1:] - cfg.sensors.h(x_pred)[..., 1:] if use_bearing else np.zeros(1)
    assert ((np.abs(raw) > np.pi).sum() > 10) == in_line


@pytest.mark.parametrize("bearing", [False, True], ids=["ranges", "ranges+bearing"])
def test_three_vehicles_engine_equals_numpy_ekf_and_filterpy(bearing):
    # The layout is general: N = 3 from the arrays, ranges on two pairs, and a
    # max_range that drops the (0, 2) rows while keeping (0, 1), so updates take
    # only some of the rows.
    X, U, moving, arrival = three_vehicles()
    comps = (Range(1.0, ((0, 1), (0, 2))),) + ((Bearing(0.01, ((0, 1),)),) if bearing else ())
    cfg = FilterConfig(
        dt=DT,
        control_cov=np.diag([0.25, 9e-6] * 3),
        sensors=SensorSuite(comps, max_range=290.0),
    )
    P0_3 = np.diag([4.0, 4.0, 1e-4, 9.0, 9.0, 4e-4, 1.0, 1.0, 1e-4])
    draws = montecarlo.draw_noise(
        np.random.default_rng(7), 3, len(U), cfg.measurement_dim, vehicles=3
    )
    assert draws.odometry.shape == (3, len(U), 6) and draws.initial.shape == (3, 9)
    res, _, _, _, active = check_engine(X, U, moving, arrival, cfg, draws, P0_3)
    assert res.sq_error.shape == (3, len(U) + 1, 3) and res.est_arrival.shape == (3, 3, 9)
    partly = active.any(axis=1) & ~active.all(axis=1)
    assert partly.sum() > 10 and active.all(axis=1).sum() > 10
    # every vehicle is better off than dead reckoning on average, vehicle 2 too
    assert (res.final_error().mean(axis=0) < res.dead_reckoning_error().mean(axis=0)).all()


def test_kernel_compiles_once():
    # One specialisation serves range, range+bearing, three vehicles, read-only and
    # strided inputs, float32 draws and an integer dt: nothing here compiles again
    # (a read-only Trajectory array made numba compile a second kernel before).
    traj = weaving_pair(steps=40, hold1=5)
    for cfg in (config(False), config(True)):
        draws = montecarlo.draw_noise(np.random.default_rng(1), 2, 40, cfg.measurement_dim)
        run(traj, cfg, draws, P0)
    assert not traj.states.flags.writeable  # the Trajectory's arrays are frozen
    wide = np.zeros((41, 12))
    wide[:, ::2] = traj.states  # a strided view
    odd = montecarlo.NoiseDraws(
        draws.odometry.astype(np.float32), draws.measurement[:, :, :1].copy(), draws.initial
    )
    montecarlo.simulate(
        wide[:, ::2], traj.controls, traj.moving(), traj.arrival_step,
        FilterConfig(dt=1, control_cov=CONTROL_COV, sensors=config(False).sensors), odd,
    )  # fmt: skip
    X, U, moving, arrival = three_vehicles(40)
    cfg3 = FilterConfig(
        dt=DT, control_cov=np.eye(6) * 1e-2, sensors=SensorSuite((Range(1.0, ((0, 1), (1, 2))),))
    )
    montecarlo.simulate(
        X, U, moving, arrival, cfg3, montecarlo.draw_noise(np.random.default_rng(2), 2, 40, 2, 3)
    )
    assert len(compiled.kernels().mc_run.signatures) == 1


def test_dead_reckoning_is_the_odometry_integration():
    traj = weaving_pair()
    cfg = config(False)
    draws = montecarlo.draw_noise(np.random.default_rng(32), 6, traj.steps, 1)
    res = run(traj, cfg, draws, keep=0)
    x0, u_meas, _, _ = scaled_inputs(traj.states, traj.controls, traj.moving(), cfg, draws, P0)
    x = x0.copy()
    dr = [x]
    for k in range(traj.steps):
        x = models.team_step(x, u_meas[:, k], DT)
        dr.append(x)
    dr = np.stack(dr, axis=1)  # (R, K+1, 6)
    pos = layout.position_idx(2)
    for i, a in enumerate(traj.arrival_step):
        np.testing.assert_allclose(res.dr_arrival[:, i], dr[:, a], rtol=1e-12, atol=1e-9)
        e2 = ((dr[..., pos[i]] - traj.states[:, pos[i]]) ** 2).sum(-1)
        np.testing.assert_allclose(res.dr_sq_error[..., i], e2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.dead_reckoning_error()[:, i], np.sqrt(e2[:, a]), rtol=1e-9)
    # Holding vehicle 1 accrues no odometry error after its arrival.
    a1 = traj.arrival_step[0]
    np.testing.assert_array_equal(
        dr[:, a1:, :3], np.broadcast_to(dr[:, a1 : a1 + 1, :3], dr[:, a1:, :3].shape)
    )
    # Without any update the EKF estimate is the dead-reckoning estimate.
    blind = run(traj, config(False, max_range=1.0), draws, keep=0)
    np.testing.assert_allclose(blind.est_arrival, res.dr_arrival, rtol=1e-12, atol=1e-9)
    # With updates the range-aided filter beats dead reckoning on average.
    assert res.final_error().mean() < res.dead_reckoning_error().mean()


def test_same_seed_same_results_different_seed_different_draws():
    traj = weaving_pair(steps=120, hold1=10)
    cfg = config(True)

    def go(seed):
        draws = montecarlo.draw_noise(np.random.default_rng(seed), 8, traj.steps, 3)
        return draws, run(traj, cfg, draws, keep=2)

    d1, r1 = go(5)
    d2, r2 = go(5)
    d3, r3 = go(6)
    for name in ("odometry", "measurement", "initial"):
        np.testing.assert_array_equal(getattr(d1, name), getattr(d2, name))
        assert not np.array_equal(getattr(d1, name), getattr(d3, name))
    for name in ("est_arrival", "cov_arrival", "dr_arrival", "est_final", "sq_error", "gated"):
        np.testing.assert_array_equal(getattr(r1, name), getattr(r2, name))
    assert not np.array_equal(r1.est_arrival, r3.est_arrival)
    assert not np.array_equal(r1.final_error(), r3.final_error())


def test_gated_updates_are_counted():
    # The vehicles pass within 5e-7 m of each other at step 50.  With zero noise the
    # estimate is the truth, so the predicted range there is below the gate and the
    # update is skipped; everywhere else it is taken.
    k = np.arange(101)
    p1 = np.column_stack([3.0 * k, np.zeros(101)])
    p2 = np.column_stack([300.0 - 3.0 * k, np.full(101, 5e-7)])
    traj = Trajectory.from_positions(DT, (p1, p2))
    rho = Range().h(traj.states)[:, 0]
    assert 0 < rho[50] < ekf.MIN_PREDICTED_RANGE
    assert (np.delete(rho, 50) > 1.0).all()
    cfg = config(False)
    zero = montecarlo.NoiseDraws(np.zeros((2, 100, 4)), np.zeros((2, 100, 1)), np.zeros((2, 6)))
    res = run(traj, cfg, zero, P0=np.zeros((6, 6)))
    np.testing.assert_array_equal(res.gated, [1, 1])
    _, _, gated = numpy_ekf(traj.states, traj.controls, traj.moving(), cfg, zero, np.zeros((6, 6)))
    np.testing.assert_array_equal(gated, [1, 1])
    np.testing.assert_allclose(res.est_history[0], traj.states, atol=1e-9)


def test_gated_rows_of_one_pair_leave_the_other_pairs_updating():
    # Vehicles 0 and 1 pass within 5e-7 m at step 50 while vehicle 2 flies 200 m away:
    # at that step only the (0, 1) range row is skipped (and the update counted as
    # gated); the (0, 2) row still updates, in the kernel as in the numpy EKF.
    k = np.arange(101)
    X = np.zeros((101, 9))
    X[:, 0], X[:, 3], X[:, 4] = 3.0 * k, 300.0 - 3.0 * k, 5e-7
    X[:, 5] = np.pi
    X[:, 6], X[:, 7] = 3.0 * k, 200.0
    U = np.tile([30.0, 0.0, 30.0, 0.0, 30.0, 0.0], (100, 1))
    moving = np.ones((100, 3), dtype=bool)
    np.testing.assert_allclose(models.team_step(X[:-1], U, DT), X[1:], atol=1e-9)
    cfg = FilterConfig(
        dt=DT,
        control_cov=np.diag([0.25, 9e-6] * 3),
        sensors=SensorSuite((Range(1.0, ((0, 1), (0, 2))),)),
    )
    P0_3 = np.diag([1.0, 1.0, 1e-4] * 3)
    zero = montecarlo.NoiseDraws(np.zeros((2, 100, 6)), np.zeros((2, 100, 2)), np.zeros((2, 9)))
    res = montecarlo.simulate(X, U, moving, (100, 100, 100), cfg, zero, P0=P0_3, keep=2)
    np.testing.assert_array_equal(res.gated, [1, 1])
    xs, Ps, gated = numpy_ekf(X, U, moving, cfg, zero, P0_3)
    np.testing.assert_array_equal(gated, [1, 1])
    np.testing.assert_allclose(res.cov_history, np.swapaxes(Ps, 0, 1), rtol=1e-9, atol=1e-12)

    # the gated update (into step 50) still took the (0, 2) row: P shrank below the
    # prediction, though less than with both rows (the step before)
    def shrink(k):
        F, G = models.team_jacobians(X[k], U[k], DT)
        P_pred = F @ res.cov_history[0, k] @ F.T + G @ cfg.control_cov @ G.T
        return np.trace(P_pred) - np.trace(res.cov_history[0, k + 1])

    assert 0 < shrink(49) < shrink(48)


def test_nees_and_anees_bounds():
    traj = weaving_pair(steps=100, hold1=0)
    cfg = config(False)
    draws = montecarlo.draw_noise(np.random.default_rng(33), 5, traj.steps, 1)
    res = run(traj, cfg, draws, keep=0)
    full, per = res.nees()
    e = res.est_final - traj.states[-1]
    np.testing.assert_allclose(
        full, [ei @ np.linalg.solve(Pi, ei) for ei, Pi in zip(e, res.cov_final, strict=True)]
    )
    assert per.shape == (5, 2) and (per > 0).all()
    lo, hi = montecarlo.anees_bounds(1000, 6)
    assert lo < 6.0 < hi


@given(
    p=st.floats(1e-9, 1.0 - 1e-9),
    dof=st.one_of(st.integers(1, 10_000_000), st.floats(0.1, 1e7)),
)
def test_the_chi2_quantile_is_scipy_stats_bit_for_bit(p, dof):
    assert chi2_quantile(p, dof) == float(stats.chi2.ppf(p, dof))


def test_rejects_mismatched_draws():
    traj = weaving_pair(steps=50, hold1=0)
    draws = montecarlo.draw_noise(np.random.default_rng(0), 2, 49, 1)
    with pytest.raises(ValueError, match=r"noise draws have shapes .* expected \(R, 50, 4\)"):
        run(traj, config(False), draws)
    with pytest.raises(ValueError, match=r"m ≥ 1.*got 2, 10, 0, 2"):
        montecarlo.draw_noise(np.random.default_rng(0), 2, 10, 0)
    with pytest.raises(ValueError, match=r"integers runs ≥ 1.*got 2, 10, 1.0, 2"):
        montecarlo.draw_noise(np.random.default_rng(0), 2, 10, 1.0)
    # any measurement count works (e.g. ranges on two pairs)
    assert montecarlo.draw_noise(np.random.default_rng(0), 2, 10, 2).measurement.shape == (2, 10, 2)
    good = montecarlo.draw_noise(np.random.default_rng(0), 2, 50, 1)
    with pytest.raises(ValueError, match=r"2 arrival steps in \[0, 50\], got \(10, 51\)"):
        montecarlo.simulate(
            traj.states, traj.controls, traj.moving(), (10, 51), config(False), good
        )
    with pytest.raises(ValueError, match=r"moving \(K, 2\) for K = 50"):
        montecarlo.simulate(
            traj.states, traj.controls, traj.moving()[:, :1], (50, 50), config(False), good
        )
    cfg3 = FilterConfig(dt=DT, control_cov=np.eye(6), sensors=config(False).sensors)
    with pytest.raises(
        ValueError, match=r"configured for 3 vehicles \(9 state entries\), states have 6 entries"
    ):
        montecarlo.simulate(traj.states, traj.controls, traj.moving(), (50, 50), cfg3, good)


def test_formation_errors_split_the_final_errors():
    # |e1|² + |e2|² = 2 |(e1 + e2)/2|² + |e2 − e1|² / 2 (parallelogram law), per run
    traj = weaving_pair(steps=200, hold1=30)
    draws = montecarlo.draw_noise(np.random.default_rng(11), 16, traj.steps, 1)
    res = run(traj, config(False), draws, keep=0)
    for dr, err in ((False, res.final_error()), (True, res.dead_reckoning_error())):
        common, rel = res.formation_errors(dead_reckoning=dr)
        np.testing.assert_allclose((err**2).sum(axis=1), 2 * common**2 + rel**2 / 2, rtol=1e-12)
    # the range observes the relative geometry: the EKF's relative error is far below
    # dead reckoning's, while the common mode (a translation) cannot be seen
    _, rel_ekf = res.formation_errors()
    _, rel_dr = res.formation_errors(dead_reckoning=True)
    assert np.sqrt(np.mean(rel_ekf**2)) < 0.5 * np.sqrt(np.mean(rel_dr**2))


def test_initial_estimates_follow_a_singular_initial_covariance():
    # rank-2 P0 with correlations: the initial errors must have exactly that covariance
    traj = weaving_pair(steps=20, hold1=5)
    a = np.array([1.0, -2.0, 0.0, 0.5, 0.0, 0.01])
    b = np.array([0.0, 1.0, 0.02, 0.0, 3.0, 0.0])
    P0_singular = np.outer(a, a) + np.outer(b, b)
    draws = montecarlo.draw_noise(np.random.default_rng(4), 20000, traj.steps, 1)
    res = montecarlo.simulate(
        traj.states, traj.controls, traj.moving(), traj.arrival_step, config(False), draws,
        P0=P0_singular, keep=20000,
    )  # fmt: skip
    e0 = res.est_history[:, 0] - traj.states[0]
    np.testing.assert_allclose(np.cov(e0.T), P0_singular, atol=0.15)
    # errors never leave the span of P0
    null = np.linalg.svd(P0_singular)[2][2:]
    np.testing.assert_allclose(e0 @ null.T, 0.0, atol=1e-6)  # sqrt of eigh round-off


def mixed_team_flight(steps: int = 200, dt: float = DT):
    """Airplanes 1 and 3 weave, climb and descend around ground vehicle 2 (altitude 20 m)."""
    from estimation.models import Team
    from estimation.models.airplane import DubinsAirplane
    from estimation.models.unicycle import Unicycle

    team = Team((DubinsAirplane, Unicycle, DubinsAirplane), altitudes=(0.0, 20.0, 0.0))
    t = np.arange(steps) * dt
    U = np.zeros((steps, team.control_dim))
    U[:, [0, 3, 5]] = [25.0, 10.0, 25.0]  # speeds
    U[:, 1] = 0.1 * np.cos(2 * np.pi * 0.05 * t)  # turn rates
    U[:, 4] = -0.02
    U[:, 6] = -0.08 * np.sin(2 * np.pi * 0.03 * t)
    U[:, 2] = 3.0 * np.sin(2 * np.pi * 0.04 * t)  # climb rates
    U[:, 7] = -2.0
    moving = np.ones((steps, 3), dtype=bool)
    moving[steps - 40 :, 1] = False  # the ground vehicle stops early
    U[steps - 40 :, [3, 4]] = 0.0
    X = [np.array([0.0, 0.0, 150.0, 0.0, 100.0, -200.0, 0.4, 50.0, 300.0, 400.0, -0.2])]
    for u in U:
        X.append(models.team_step(X[-1], u, dt, team))
    return team, np.array(X), U, moving, (steps, steps - 40, steps)


@pytest.mark.parametrize("altimeter", [False, True], ids=["no-altimeter", "altimeter"])
def test_mixed_team_engine_equals_numpy_ekf_and_filterpy(altimeter):
    """Air, ground, air (4 + 3 + 4 states): the compiled Monte Carlo equals both oracles."""
    from estimation.sensors import Altimeter, BeaconRange

    team, X, U, moving, arrival = mixed_team_flight()
    comps = (
        Range(1.0, ((0, 1), (0, 2), (1, 2))),
        Bearing(0.01, ((0, 1),)),
        BeaconRange(2.0, (300.0, 100.0, 30.0), (1, 2), max_range=400.0),
    ) + ((Altimeter(3.0, (0, 2)),) if altimeter else ())
    cfg = FilterConfig(
        dt=DT,
        control_cov=np.diag([0.25, 9e-6, 0.04, 0.25, 9e-6, 0.25, 9e-6, 0.04]),
        sensors=SensorSuite(comps),
        team=team,
    )
    P0 = np.diag([4.0, 4.0, 9.0, 1e-4, 1.0, 1.0, 1e-4, 9.0, 9.0, 4.0, 4e-4])
    draws = montecarlo.draw_noise(
        np.random.default_rng(5), 3, len(U), cfg.measurement_dim, team=team
    )
    assert draws.odometry.shape == (3, len(U), 8) and draws.initial.shape == (3, 11)
    res, _, _, _, active = check_engine(X, U, moving, arrival, cfg, draws, P0)
    assert res.est_arrival.shape == (3, 3, 11)
    beacon = cfg.sensors.kind_rows("beacon range")
    assert active[:, beacon].any() and not active[:, beacon].all()  # the beacon's reach bites
    # a ground vehicle has no z error: its final error is planar
    e = res.est_arrival[:, 1, [4, 5]] - X[arrival[1], [4, 5]]
    np.testing.assert_allclose(res.final_error()[:, 1], np.linalg.norm(e, axis=-1), rtol=1e-12)
