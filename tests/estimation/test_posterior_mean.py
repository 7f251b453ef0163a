"""The posterior mean of the smoother's graph against brute-force integration over the heading."""

import numpy as np
import pytest
from scipy.optimize import least_squares

from estimation import smoother
from estimation.models import wrap_angle
from tests.estimation.test_smoother import _case, _residuals

pytest.importorskip("gtsam")
from estimation import posterior_mean as pm  # noqa: E402


def _beacon_robot(K, u, q, heading, beacon, steps, sigma, x0, P0, seed):
    """One robot flying ``K`` unit steps of controls ``u`` (their increments' variance ``q``)
    from the origin at ``heading``, ranged (σ ``sigma``) to ``beacon`` at ``steps``."""
    rng = np.random.default_rng(seed)
    deltas, covs = smoother.motions(np.ones(K), np.tile(u, (K, 1)), np.tile(q, (K, 1)),
                                    np.arange(K + 1))  # fmt: skip
    truth = smoother.dead_reckoning(np.array([0.0, 0.0, heading]), deltas)
    rows = []
    for k in steps:
        z = np.hypot(*(np.array(beacon) - truth[k, :2])) + sigma * rng.standard_normal()
        rows.append(smoother.Row("beacon range", 0, k, -1, 0, beacon, float(z), sigma))
    return smoother.Problem((deltas,), (covs,), np.asarray(x0, float), P0, tuple(rows))


def _one_robot(K=4, seed=4):
    """One robot, 10 m steps, an initial heading σ of 0.5 rad, two ranges to a beacon near
    the start, which tell the heading little: the final position is a banana."""
    return _beacon_robot(K, [10.0, 0.05], [0.2**2, 0.01**2], 0.4, (0.0, 30.0), (K // 2, K),
                         1.0, [0.3, -0.4, 0.0], np.diag([1.0, 1.0, 0.5**2]), seed)  # fmt: skip


def _brute_force(problem, thetas):
    """``E[x_final | z]`` by the trapezoidal rule over the initial heading, scipy and numpy only.

    At each heading the graph's residuals (``test_smoother._residuals``, an
    independent implementation) are minimised over every other variable with
    the heading *removed*; the heading's marginal is Laplace's,
    ``exp(−½‖f‖²) det(JᵀJ)^−½`` with ``J`` the reduced Jacobian there.
    """
    f, pack, off = _residuals(problem)
    n = int(off[-1])
    center = smoother.dead_reckoning(problem.x0, problem.deltas[0])
    guess = np.delete(pack((center,)), 2)
    logw, finals = [], []
    for th in thetas:

        def reduced(v, th=th):
            return f(np.insert(v, 2, th))

        sol = least_squares(reduced, guess, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        guess = sol.x
        h = 1e-6  # central differences for the Hessian's JᵀJ
        J = np.column_stack(
            [
                (reduced(sol.x + h * e) - reduced(sol.x - h * e)) / (2 * h)
                for e in np.eye(len(sol.x))
            ]
        )
        logw.append(-0.5 * np.sum(sol.fun**2) - 0.5 * np.linalg.slogdet(J.T @ J)[1])
        full = np.insert(sol.x, 2, th)
        finals.append(full[n - 3 : n])
    logw = np.array(logw) - max(logw)
    w = np.exp(logw)
    finals = np.array(finals)
    mean = (w[:, None] * finals[:, :2]).sum(0) / w.sum()
    return mean, w, finals


@pytest.mark.slow
def test_the_posterior_mean_equals_brute_force_integration_over_the_heading(monkeypatch):
    monkeypatch.setattr(pm, "COST_TOL", 1e-12)
    problem = _one_robot()
    center = smoother.solve(problem, marginals=False).poses
    out = pm.posterior_mean(problem, center, step=0.5, drop=18.0)
    th = center[0][0, 2] + np.arange(-0.6, 0.7001, 0.04)  # steps of 0.8 Laplace σ
    ref, w, finals = _brute_force(problem, th)
    assert w[0] < 1e-9 and w[-1] < 1e-9  # the reference holds the posterior
    sd = np.sqrt(np.diag(out.cov)[:2])
    # 1e-4 σ: both sides' log determinants of a system conditioned to ~1e12 (the between
    # factors' floor against the priors) carry rounding of that order; the lattices converge
    # far below it (step 0.25 σ gives the same mean as 0.5 σ to 1e-8 σ)
    np.testing.assert_allclose(out.final[0, :2], ref, atol=1e-4 * sd.max())
    # the banana is real: the mean is far from the MAP (the test would catch a MAP)
    assert np.hypot(*(out.final[0, :2] - center[0][-1, :2])) > 0.05 * sd.max()
    # and the lattice's default step and cut-off are within 1 % of σ
    default = pm.posterior_mean(problem, center)
    np.testing.assert_allclose(default.final[0, :2], ref, atol=1e-2 * sd.max())
    assert default.edge < np.exp(-5.0) and out.edge < np.exp(-17.0)


def test_one_direction_is_the_grid_over_both_headings_on_a_pair():
    X, U, moving, cfg, draws, P0 = _case(K=20, runs=1)
    P0 = np.diag([0.5, 0.5, 0.2**2] * 2)
    problem, _, _ = smoother.montecarlo_problem(X, U, moving, cfg, draws, P0, 0)
    center = smoother.solve(problem, marginals=False).poses
    one = pm.posterior_mean(problem, center, directions=1)
    both = pm.posterior_mean(problem, center, directions=2)
    assert both.points > one.points and one.directions.shape == (2, 1)
    sd = np.sqrt(np.diag(both.cov))
    np.testing.assert_allclose(one.final[:, :2].ravel(), both.final[:, :2].ravel(),
                               atol=0.02 * sd.reshape(2, 3)[:, :2].max())  # fmt: skip
    assert abs(wrap_angle(one.final[0, 2] - both.final[0, 2])) < 0.02 * sd[2]


@pytest.mark.parametrize(
    "kwargs, says",
    [
        ({"center": None}, r"center: expected one path per robot \(1\), got None"),
        ({"center": ()}, r"center: expected one path per robot \(1\), got 0 paths"),
        ({"center": (np.zeros((3, 3)),)}, r"center\[0\]: expected finite poses of shape \(5, 3\)"),
        ({"center": (np.full((5, 3), np.nan),)}, r"center\[0\]: .* with NaN/inf"),
        ({"directions": 0}, r"directions: expected 1 to 1, got 0"),
        ({"directions": 2}, r"directions: expected 1 to 1, got 2"),
        ({"directions": True}, r"directions: expected an integer, got True"),
        ({"directions": 1.0}, r"directions: expected an integer, got 1.0"),
        ({"step": 0.0}, r"step: expected a finite value > 0, got 0.0"),
        ({"step": np.nan}, r"step: expected a finite value > 0, got nan"),
        ({"drop": -1.0}, r"drop: expected a finite value > 0, got -1.0"),
        ({"max_points": 0}, r"max_points: expected at least 1, got 0"),
        (
            {"final": (5,)},
            r"final: expected one keyframe per robot, 0 to its last \(4\), got \(5,\)",
        ),
        ({"final": (1, 2)}, r"final: expected one keyframe per robot, .* got \(1, 2\)"),
    ],
)
def test_bad_arguments_are_refused_in_one_line(kwargs, says):
    problem = _one_robot()
    args = {"center": smoother.dead_reckoning(problem.x0, problem.deltas[0])[None]} | kwargs
    with pytest.raises(ValueError, match="^posterior_mean: " + says):
        pm.posterior_mean(problem, **args)


def test_a_cut_grid_says_how_much_weight_it_left():
    problem = _one_robot()
    center = smoother.solve(problem, marginals=False).poses
    cut = pm.posterior_mean(problem, center, max_points=2)
    assert cut.points == 2 and cut.edge > 0.05  # the posterior's bulk is still at the edge


def test_smooth_montecarlo_puts_the_posterior_mean_of_the_kept_solution_beside_the_map():
    X, U, moving, cfg, draws, P0 = _case(K=20, runs=1)
    out = smoother.smooth_montecarlo(X, U, moving, (20, 20), cfg, draws, P0, runs=1,
                                     starts=[smoother.DEAD_RECKONING],
                                     posterior_mean=True)  # fmt: skip
    problem, _, _ = smoother.montecarlo_problem(X, U, moving, cfg, draws, P0, 0)
    sol = smoother.solve(problem)
    direct = pm.posterior_mean(problem, sol.poses)
    truth = X[20].reshape(2, 3)
    np.testing.assert_allclose(
        out["posterior_mean_final_error"][0], np.hypot(*(direct.final[:, :2] - truth[:, :2]).T)
    )
    assert out["posterior_mean_points"][0] == direct.points
    assert np.isfinite(out["posterior_mean_nees"]).all() and out["posterior_mean_anees"] > 0
    assert "posterior_mean_final_error" not in smoother.smooth_montecarlo(
        X, U, moving, (20, 20), cfg, draws, P0, runs=1
    )
    # over the modes, the kept solution's basin is the one-basin posterior mean
    modes = smoother.smooth_montecarlo(X, U, moving, (20, 20), cfg, draws, P0, runs=1,
                                       starts=[smoother.DEAD_RECKONING], posterior_mean=True,
                                       modes=True)  # fmt: skip
    np.testing.assert_allclose(modes["posterior_mean_basin_final_error"],
                               out["posterior_mean_final_error"], rtol=1e-9)  # fmt: skip
    assert modes["posterior_mean_modes"][0] >= 1


def _mirror_robot(K=6, seed=5, heading=0.1):
    """One robot whose ranges to a beacon ahead of its start see its heading θ only through
    ``cos θ``: the posterior has two modes, near ±0.4 rad, the prior's mean ``heading``
    (σ 0.5 rad) weighting the one on its side more."""
    return _beacon_robot(K, [10.0, 0.0], [0.05**2, 0.002**2], 0.4, (40.0, 0.0), range(2, K + 1),
                         0.1, [0.0, 0.0, heading], np.diag([0.05**2, 0.05**2, 0.5**2]),
                         seed)  # fmt: skip


def _mode(problem, heading):
    """The LM solution from dead reckoning with the first heading set to ``heading``."""
    x0 = problem.x0.copy()
    x0[2] = heading
    start = smoother.dead_reckoning(x0, problem.deltas[0])
    return smoother.solve(problem, (start,), marginals=False).poses


@pytest.mark.slow
def test_the_mixture_over_two_modes_equals_brute_force_integration():
    problem = _mirror_robot()
    plus, minus = _mode(problem, 0.4), _mode(problem, -0.4)
    assert plus[0][0, 2] > 0.2 and minus[0][0, 2] < -0.2  # two modes, apart
    both = pm.mixture(problem, [plus, minus], step=0.5, drop=12.0)
    # the trapezoidal rule on two windows of ±0.03 rad (about 10 σ) about the modes
    window = np.arange(-0.03, 0.03001, 0.002)
    th = np.concatenate([minus[0][0, 2] + window, plus[0][0, 2] + window])
    ref, w, _ = _brute_force(problem, th)
    assert max(w[0], w[len(window) - 1], w[len(window)], w[-1]) < 1e-6
    assert len(both.components) == 2 and both.centers == (0, 1)
    sd = np.sqrt(np.diag(both.cov)[:2]).max()
    np.testing.assert_allclose(both.final[0, :2], ref, atol=1e-3 * sd)
    # the mode on the prior's side weighs more, but the other is not negligible
    assert 0.5 < both.weights[0] < 0.95
    # one basin alone is far from the posterior mean
    one = pm.posterior_mean(problem, plus, step=0.5, drop=12.0)
    assert np.hypot(*(one.final[0, :2] - ref)) > 0.2 * sd


def test_a_lattice_s_mass_does_not_depend_on_its_centre_or_step():
    problem = _one_robot()
    # the MAP (LM's default 100 iterations stop short of it on this flat banana)
    center = smoother.solve(problem, marginals=False, max_iterations=2000).poses
    # the same basin from a start 0.3 rad off the mode (LM short of it): the same mass
    off = smoother.rotate_about_start(center, [0.3])
    a = pm.posterior_mean(problem, center, step=0.5, drop=18.0)
    b = pm.posterior_mean(problem, off, step=0.25, drop=18.0)
    assert abs(a.scales[0] - b.scales[0]) > 1e-3 * a.scales[0]  # Λ differs between centres
    assert a.log_mass == pytest.approx(b.log_mass, abs=1e-3)
    # the mixture keeps one lattice of a basin: a centre covered by it is not integrated
    # again, another lattice whose mean is the first's is dropped
    assert a.covers(center, 0.1) and not a.covers(off, 0.1)
    assert len(pm.mixture(problem, [center, center]).components) == 1
    assert len(pm.mixture(problem, [center, off]).components) == 1


@pytest.mark.parametrize(
    "kwargs, says",
    [
        ({"centers": []}, "mixture: expected at least one center, got none"),
        ({"tol": 0.0}, "mixture: tol: expected a finite value > 0, got 0.0"),
        ({"tol": np.nan}, "mixture: tol: expected a finite value > 0, got nan"),
        ({"step": -1.0}, "step: expected a finite value > 0, got -1.0"),
    ],
)
def test_the_mixture_refuses_bad_arguments_in_one_line(kwargs, says):
    problem = _one_robot()
    args = {"centers": [smoother.dead_reckoning(problem.x0, problem.deltas[0])[None]]} | kwargs
    with pytest.raises(ValueError, match="^posterior_mean: " + says):
        pm.mixture(problem, **args)
