"""The ``ukf``, ``inekf`` and ``inekf-iter`` parts on the compiled engines, held to oracles.

* ``ukf``: filterpy's ``UnscentedKalmanFilter`` (same scaled sigma points, circular
  means, wrapped residuals) run by run, at 1e-9;
* ``inekf``: a dense numpy right-invariant EKF (``H_ξ = H A``, Joseph form,
  ``exp`` by scipy's ``expm``) run by run, at 1e-9; its logarithmic error
  against scipy's ``logm``; its propagation is group affine (no noise, no
  measurement: the invariant covariance does not move, the EKF's does);
* ``inekf-iter``: the same dense oracle with its Gauss–Newton iterations, at 1e-9.
"""

import functools

import numpy as np
import pytest

from estimation import filters, montecarlo
from estimation.filters import inekf
from estimation.models import Team
from estimation.rollout import FilterConfig, covariance_rollout
from estimation.sensors import SensorSuite
from estimation.testing import filterpy_ukf_run, numpy_inekf_run, scaled_inputs
from planner.testing import weaving_pair

P0 = np.diag([4.0, 4.0, 2e-3, 9.0, 9.0, 4e-3])
ITERATIONS = int(filters.get("inekf-iter").params[0])
ORACLES = {
    "ukf": filterpy_ukf_run,
    "inekf": numpy_inekf_run,
    "inekf-iter": functools.partial(numpy_inekf_run, iterations=ITERATIONS),
}


def config(name: str, bearing: bool = True) -> FilterConfig:
    names = ("range", "bearing") if bearing else ("range",)
    return FilterConfig(
        dt=0.1,
        control_cov=np.diag([0.5**2, 0.003**2] * 2),
        sensors=SensorSuite.from_names(names, 1.0, 0.01),
        filter=name,
    )


@pytest.mark.parametrize("name", list(ORACLES))
def test_the_compiled_filter_equals_its_oracle_run_by_run(name):
    traj = weaving_pair(in_line=True)  # a bearing crosses ±π
    cfg = config(name)
    X, U, moving = traj.states, traj.controls, traj.moving()
    draws = montecarlo.draw_noise(np.random.default_rng(5), 3, traj.steps, cfg.measurement_dim)
    res = montecarlo.simulate(X, U, moving, traj.arrival_step, cfg, draws, P0=P0, keep=3)
    x0, u_meas, z, active = scaled_inputs(X, U, moving, cfg, draws, P0)
    for r in range(draws.runs):
        xs, Ps = ORACLES[name](U, moving, cfg, x0[r], u_meas[r], z[r], active, P0)
        np.testing.assert_allclose(res.est_history[r], xs, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(res.cov_history[r], Ps, rtol=1e-9, atol=1e-9 * np.abs(Ps).max())
    if name == "inekf-iter":  # the iterations do something: not the plain InEKF's estimates
        xs1, _ = numpy_inekf_run(U, moving, cfg, x0[0], u_meas[0], z[0], active, P0)
        assert ITERATIONS > 1 and np.abs(res.est_history[0] - xs1).max() > 1e-6


def test_the_invariant_error_is_the_group_logarithm():
    from scipy.linalg import logm

    rng = np.random.default_rng(2)
    truth = rng.uniform(-2000, 2000, 6)
    truth[[2, 5]] = rng.uniform(-np.pi, np.pi, 2)
    est = truth + rng.normal(0, [30, 30, 0.4] * 2)
    xi = inekf.log_error(est, truth)

    def se2(p):
        c, s = np.cos(p[2]), np.sin(p[2])
        return np.array([[c, -s, p[0]], [s, c, p[1]], [0, 0, 1.0]])

    for i in range(2):
        L = logm(se2(est[3 * i : 3 * i + 3]) @ np.linalg.inv(se2(truth[3 * i : 3 * i + 3]))).real
        np.testing.assert_allclose(xi[3 * i : 3 * i + 3], [L[0, 2], L[1, 2], L[1, 0]], atol=1e-9)
    # first order: x̂ − x = A(x̂) ξ
    small = truth + rng.normal(0, [1e-4, 1e-4, 1e-7] * 2)
    first = np.linalg.solve(inekf_frame(small), small - truth)
    np.testing.assert_allclose(inekf.log_error(small, truth), first, rtol=1e-5, atol=1e-12)


def inekf_frame(x):
    from estimation.testing import _se2_frame

    return _se2_frame(x)


def test_the_unicycle_is_group_affine_for_the_invariant_filter():
    # No odometry noise and no measurement in range: the InEKF's invariant covariance
    # stays what it was (A(x_{k+1})⁻¹ F A(x_k) = I), while the EKF's is sheared.
    traj = weaving_pair()
    sensors = SensorSuite.from_names(("range",), 1.0, max_range=1.0)
    out = {}
    for name in ("inekf", "ekf"):
        cfg = FilterConfig(0.1, np.zeros((4, 4)), sensors, filter=name)
        P = covariance_rollout(traj.states, traj.controls, P0, cfg)
        out[name] = P
    own = inekf.invariant_covariance
    np.testing.assert_allclose(
        own(out["inekf"], traj.states[-1]), own(P0, traj.states[0]), rtol=1e-9, atol=1e-9
    )
    assert not np.allclose(out["ekf"], P0, rtol=1e-3)


def test_each_filter_names_its_error_coordinates():
    assert filters.get("inekf").coordinates.startswith("right-invariant")
    assert filters.get("inekf-iter").coordinates == filters.get("inekf").coordinates
    assert "x̂ − x" in filters.get("ekf").coordinates == filters.get("ukf").coordinates


def test_the_invariant_filter_refuses_a_vehicle_that_is_not_an_se2_pose():
    from estimation.models import VehicleModel

    class Boat(VehicleModel):
        name = "boat"
        state_names = ("x", "y", "theta", "speed")
        position = (0, 1)
        heading = 2

    with pytest.raises(ValueError, match="inekf runs on SE.2. poses.*'boat'"):
        filters.get("inekf").check_team(Team((Boat, Boat)))
