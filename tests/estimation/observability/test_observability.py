"""Reference tests of the observability analyses (thesis §3.1, §3.2.2, §3.3).

The exact (dual-number) Lie derivatives are checked against nested central
finite differences built from the model functions and vector fields written out
independently here; the analytic Gramian against one differentiated from
re-simulated outputs; the null spaces against the rigid-motion symmetries.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation import models
from estimation import observability as ob
from estimation.sensors import BeaconRange, Bearing, Range, SensorSuite

DT = 0.1
SPEED = 30.0
SEEDS = [0, 1, 2]
MEASUREMENTS = list(ob.MEASUREMENTS)
R_FULL = np.diag([1.0, 1e-4, 1e-4])  # σρ = 1 m, σβ = 0.01 rad


def meas_cov(measurement: str) -> np.ndarray:
    use_range, use_bearing = ob.MEASUREMENTS[measurement]
    keep = [0] * use_range + [1, 2] * use_bearing
    return R_FULL[np.ix_(keep, keep)]


# --------------------------------------------------------------------------- helpers
def random_states(rng: np.random.Generator, n: int, min_range: float = 1.0) -> np.ndarray:
    """States with positions in ±10 m, any heading, vehicles ≥ min_range apart."""
    out = []
    while len(out) < n:
        x = rng.uniform(-10.0, 10.0, 6)
        x[[2, 5]] = rng.uniform(-np.pi, np.pi, 2)
        if np.hypot(x[3] - x[0], x[4] - x[1]) >= min_range:
            out.append(x)
    return np.array(out)


def simulate(x0: np.ndarray, controls: np.ndarray, dt: float = DT) -> np.ndarray:
    X = [np.asarray(x0, dtype=float)]
    for u in controls:
        X.append(models.team_step(X[-1], u, dt))
    return np.array(X)


def sine_controls(K: int, amp: tuple[float, float], freq: tuple[float, float], sign2: float = 1.0):
    """Turn rates a_i cos(2π f_i t): sinusoidal weaving (sign2 = −1 mirrors vehicle 2)."""
    t = np.arange(K) * DT
    U = np.zeros((K, 4))
    U[:, 0] = U[:, 2] = SPEED
    U[:, 1] = amp[0] * np.cos(2 * np.pi * freq[0] * t)
    U[:, 3] = sign2 * amp[1] * np.cos(2 * np.pi * freq[1] * t)
    return U


def weaving_pair(K: int = 600, freq2: float = 0.07, sign2: float = 1.0) -> tuple:
    """Side-by-side pair 300 m apart weaving at 0.05 Hz and ``freq2`` Hz."""
    U = sine_controls(K, (0.1, 0.1), (0.05, freq2), sign2)
    X = simulate(np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0]), U)
    return X, U


def straight_pair(heading: float, sep: float, along: float, K: int, speed: float = SPEED):
    """Parallel straight flight: vehicle 2 offset ``sep`` to the left and ``along`` ahead."""
    e = np.array([np.cos(heading), np.sin(heading)])
    n = np.array([-e[1], e[0]])
    p2 = sep * n + along * e
    U = np.tile([speed, 0.0, speed, 0.0], (K, 1))
    return simulate(np.array([0.0, 0.0, heading, p2[0], p2[1], heading]), U), U


# Independent vector fields of ẋ = Σ g_j u_j (eq. 3.29) and nested finite differences.
FIELDS = {
    "v1": lambda x: np.array([np.cos(x[2]), np.sin(x[2]), 0, 0, 0, 0]),
    "omega1": lambda x: np.array([0, 0, 1.0, 0, 0, 0]),
    "v2": lambda x: np.array([0, 0, 0, np.cos(x[5]), np.sin(x[5]), 0]),
    "omega2": lambda x: np.array([0, 0, 0, 0, 0, 1.0]),
}


def h_of(measurement: str):
    """Eq. 3.12 written out here: range and the two bearings of the pair (wrapped)."""
    use_range, use_bearing = ob.MEASUREMENTS[measurement]

    def h(x):
        dx, dy = x[3] - x[0], x[4] - x[1]
        parts = [[np.hypot(dx, dy)]] if use_range else []
        if use_bearing:
            parts.append(models.wrap_angle(np.arctan2([dy, -dy], [dx, -dx]) - x[[2, 5]]))
        return np.concatenate(parts)

    return h, use_bearing


def fd_lie(measurement: str, word: tuple, x: np.ndarray, eps: float) -> np.ndarray:
    """L_{w[-1]} ⋯ L_{w[0]} h(x) by nested central differences along the fields."""
    h, wrap = h_of(measurement)
    if not word:
        return h(x)
    g = FIELDS[word[-1]](x)
    d = fd_lie(measurement, word[:-1], x + eps * g, eps) - fd_lie(
        measurement, word[:-1], x - eps * g, eps
    )
    if wrap and not word[:-1]:  # differences of raw bearings are angles
        d[-2:] = models.wrap_angle(d[-2:])
    return d / (2 * eps)


def fd_observability_matrix(measurement: str, x: np.ndarray, order: int, eps: float = 1e-3):
    rows = []
    for word in ob.lie_words(order):
        grad = np.zeros((len(fd_lie(measurement, word, x, eps)), 6))
        for i in range(6):
            e = np.zeros(6)
            e[i] = eps
            d = fd_lie(measurement, word, x + e, eps) - fd_lie(measurement, word, x - e, eps)
            if ob.MEASUREMENTS[measurement][1] and not word:
                d[-2:] = models.wrap_angle(d[-2:])
            grad[:, i] = d / (2 * eps)
        rows.append(grad)
    # component-major, as lie_observability_matrix
    return np.stack(rows, axis=1).reshape(-1, 6)


def rank(M: np.ndarray, rtol: float) -> int:
    s = np.linalg.svd(M, compute_uv=False)
    return int((s > rtol * s[0]).sum())


# --------------------------------------------------------------------------- §3.1 linear
def test_linear_1d_rank_is_2_of_4_with_common_motion_unobservable():
    res = ob.linear_observability()
    assert (res.rank, res.n) == (2, 4)
    A, _, C = models.linear_1d_model()
    np.testing.assert_array_equal(res.matrix[:2], C)
    np.testing.assert_array_equal(res.matrix[2:4], C @ A)
    common = np.array([[1.0, 0, 1, 0], [0, 1, 0, 1]]).T
    # the null space is exactly the span of common position and common velocity
    np.testing.assert_allclose(res.matrix @ common, 0.0)
    proj = res.null_space @ res.null_space.T
    np.testing.assert_allclose(proj @ common, common, atol=1e-12)


def test_linear_absolute_positions_make_it_observable():
    A, _, _ = models.linear_1d_model()
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0]])  # each position measured absolutely
    res = ob.linear_observability(A, C)
    assert res.rank == 4 and res.null_space.shape == (4, 0)


@pytest.mark.parametrize(
    ("A", "C", "match"),
    [
        (np.zeros((4, 3)), np.zeros((2, 4)), r"square A with shape \(n, n\), got \(4, 3\)"),
        (np.zeros((4, 4)), np.zeros((2, 3)), r"C with shape \(m, 4\), got \(2, 3\)"),
        (np.full((4, 4), np.nan), np.zeros((2, 4)), "A must be finite"),
        (np.eye(4), None, "give both A and C"),
    ],
)
def test_linear_bad_input(A, C, match):
    with pytest.raises(ValueError, match=match):
        ob.linear_observability(A, C)


# --------------------------------------------------------------------------- §3.2.2 Lie rank
@pytest.mark.slow
@pytest.mark.parametrize("measurement", MEASUREMENTS)
@pytest.mark.parametrize("seed", SEEDS)
def test_lie_matrix_matches_nested_finite_differences(measurement, seed):
    rng = np.random.default_rng(seed)
    for x in random_states(rng, 4, min_range=3.0):
        exact = ob.lie_observability_matrix(x, measurement, order=2)
        fd = fd_observability_matrix(measurement, x, order=2)
        np.testing.assert_allclose(exact, fd, atol=2e-5)
        # FD rows carry ≈1e-6 of noise; the third singular value is ≥ 8e-3 here
        assert ob.lie_observability_rank(x, measurement) == rank(fd, 1e-4) == 3


@pytest.mark.slow
@pytest.mark.parametrize("measurement", MEASUREMENTS)
def test_lie_null_space_is_the_rigid_motion_of_the_formation(measurement):
    X = random_states(np.random.default_rng(7), 50)
    obs = ob.lie_observability_matrix(X, measurement, order=3)
    G = ob.symmetry_directions(X)  # (50, 3, 6)
    scale = np.abs(obs).max(axis=(-2, -1), keepdims=True)
    assert np.abs(obs @ np.swapaxes(G, -1, -2)).max() <= 1e-10 * scale.max()
    np.testing.assert_array_equal(ob.lie_observability_rank(X, measurement, order=3), 3)
    res = ob.lie_observability(X[0], measurement)
    basis, _ = np.linalg.qr(G[0].T)
    np.testing.assert_allclose(res.null_space @ res.null_space.T, basis @ basis.T, atol=1e-8)


def test_mixed_lie_derivatives_restore_rank_on_the_line_of_sight():
    # Both vehicles fly along the line joining them: sin ψ = 0, so the first-order
    # derivatives L_v ρ = ∓cos ψ have zero gradient in ψ; L_ω L_v ρ = ±sin ψ does not.
    x = np.array([0.0, 0.0, 0.0, 300.0, 0.0, 0.0])
    assert ob.lie_observability(x, "range", order=1).rank == 1
    assert ob.lie_observability(x, "range", order=2).rank == 3
    assert ob.lie_observability(x, "bearing", order=1).rank == 2
    assert ob.lie_observability(x, "bearing", order=2).rank == 3


@pytest.mark.parametrize("measurement", MEASUREMENTS)
def test_lie_rank_does_not_depend_on_the_distance(measurement):
    # bearings give the range only through terms ∝ 1/ρ²: balancing keeps them visible
    rho = np.array([1.0, 30.0, 3e3, 3e4, 3e5])
    X = np.zeros((5, 6))
    X[:, 3], X[:, 2], X[:, 5] = rho, 0.4, -1.1
    np.testing.assert_array_equal(ob.lie_observability_rank(X, measurement), 3)


def test_lie_batched_equals_looped():
    X = random_states(np.random.default_rng(3), 6).reshape(2, 3, 6)
    batched = ob.lie_observability_matrix(X, "range+bearing")
    for idx in np.ndindex(2, 3):
        np.testing.assert_array_equal(
            batched[idx], ob.lie_observability_matrix(X[idx], "range+bearing")
        )


def test_thesis_eq_3_22_has_rank_4_but_contradicts_the_rotation_symmetry():
    x = np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0])  # the thesis's start
    T = ob.thesis_eq_3_22(x)
    assert np.linalg.matrix_rank(T) == 4
    rotation = ob.symmetry_directions(x)[2]
    assert np.abs(T @ rotation).max() == pytest.approx(1.0)  # the −e_θ rows see it
    obs = ob.lie_observability_matrix(x, "range+bearing")
    assert np.abs(obs @ rotation).max() < 1e-12  # the correct rows do not


@pytest.mark.parametrize(
    ("x", "kwargs", "match"),
    [
        (np.zeros(5), {}, r"x with shape \(\.\.\., 3N\), got \(5,\)"),
        (np.array([0, 0, 0, 1, np.nan, 0.0]), {}, "x must be finite"),
        (np.array([1.0, 2, 0, 1, 2, 0]), {}, "vehicles coincide"),
        (np.array([0, 0, 0, 1, 0, 0.0]), {"measurement": "sonar"}, "unknown measurement 'sonar'"),
        (np.array([0, 0, 0, 1, 0, 0.0]), {"order": -1}, "non-negative integer, got -1"),
        (np.array([0, 0, 0, 1, 0, 0.0]), {"order": 1.5}, "non-negative integer, got 1.5"),
    ],
)
def test_lie_bad_input(x, kwargs, match):
    with pytest.raises(ValueError, match=match):
        ob.lie_observability_matrix(x, **kwargs)


def test_lie_bad_rtol_and_single_state():
    x = np.array([0, 0, 0, 1, 0, 0.0])
    with pytest.raises(ValueError, match=r"rtol in \(0, 1\), got 0"):
        ob.lie_observability_rank(x, rtol=0)
    with pytest.raises(ValueError, match=r"one state with shape \(3N,\), got \(2, 6\)"):
        ob.lie_observability(np.stack([x, x]))


# --------------------------------------------------------------------------- §3.3 Gramian
@pytest.mark.parametrize("measurement", MEASUREMENTS)
def test_analytic_gramian_matches_resimulated_finite_differences(measurement):
    X, U = weaving_pair()
    R = meas_cov(measurement)
    W = ob.observability_gramian(X, measurement, meas_cov=R)
    W_fd = ob.observability_gramian(
        X, measurement, meas_cov=R, method="fd", controls=U, dt=DT, eps=1e-2
    )
    np.testing.assert_allclose(W_fd, W, rtol=1e-6, atol=1e-7 * np.abs(W).max())


def test_range_gramian_has_the_kronecker_structure():
    X, _ = weaving_pair()
    W = ob.observability_gramian(X)
    u = (X[:, 3:5] - X[:, 0:2]) / np.hypot(X[:, 3] - X[:, 0], X[:, 4] - X[:, 1])[:, None]
    M = u.T @ u  # Σ u uᵀ
    np.testing.assert_allclose(W, np.kron([[1, -1], [-1, 1]], M), rtol=1e-12)
    spec = ob.gramian_spectrum(W)
    np.testing.assert_allclose(spec.relative_eigenvalues, 2 * np.linalg.eigvalsh(M), rtol=1e-10)
    np.testing.assert_allclose(spec.eigenvalues[2:], spec.relative_eigenvalues, rtol=1e-10)
    assert spec.eigenvalues[1] <= 1e-12 * spec.eigenvalues[-1]


@settings(max_examples=40, deadline=None)
@given(
    heading=st.floats(-np.pi, np.pi),
    sep=st.floats(20.0, 2000.0),
    along=st.floats(-500.0, 500.0),
    speed=st.floats(1.0, 50.0),
    K=st.integers(5, 300),
)
def test_straight_parallel_pair_has_3d_null_space(heading, sep, along, speed, K):
    X, _ = straight_pair(heading, sep, along, K, speed)
    spec = ob.gramian_spectrum(ob.observability_gramian(X))
    assert (spec.rank, spec.null_dim) == (1, 3)
    d = X[0, 3:5] - X[0, 0:2]
    perp = np.array([-d[1], d[0]]) / np.hypot(*d)
    expected = np.array([[1, 0, 1, 0], [0, 1, 0, 1], [-perp[0], -perp[1], perp[0], perp[1]]]).T
    np.testing.assert_allclose(spec.gramian @ expected, 0.0, atol=1e-9 * (K + 1))
    assert spec.min_relative_eigenvalue == 0.0 and spec.condition_number == np.inf
    # the one informative direction is the separation itself: 2 (K+1) with |u| = 1
    assert spec.eigenvalues[-1] == pytest.approx(2 * (K + 1), rel=1e-9)


def test_turning_line_of_sight_leaves_only_the_translations():
    X, _ = weaving_pair(freq2=0.07)
    spec = ob.gramian_spectrum(ob.observability_gramian(X))
    assert (spec.rank, spec.null_dim) == (2, 2)
    np.testing.assert_allclose(
        spec.null_space @ spec.null_space.T,
        ob.TRANSLATION_BASIS @ ob.TRANSLATION_BASIS.T,
        atol=1e-8,
    )
    # A rotation of the start positions about their centroid, headings held fixed,
    # is not a symmetry: the outputs see it.
    c = 0.5 * (X[0, 0:2] + X[0, 3:5])
    rot = np.array([-(X[0, 1] - c[1]), X[0, 0] - c[0], -(X[0, 4] - c[1]), X[0, 3] - c[0]])
    rot /= np.linalg.norm(rot)
    assert rot @ spec.gramian @ rot > 1e-6 * spec.eigenvalues[-1]
    assert np.isfinite(spec.condition_number)


def test_constant_different_headings():
    # Thesis special case 2: the line of sight turns unless the starts already lie
    # along the relative velocity.
    U = np.tile([SPEED, 0.0, SPEED, 0.0], (200, 1))
    apart = simulate(np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.3]), U)
    assert ob.gramian_spectrum(ob.observability_gramian(apart)).null_dim == 2
    # vehicle 2 ahead, flying away from vehicle 1 along the line joining them: Δ
    # grows but keeps its direction
    tail_to_tail = simulate(np.array([0.0, 0.0, np.pi, 300.0, 0.0, 0.0]), U)
    assert ob.gramian_spectrum(ob.observability_gramian(tail_to_tail)).null_dim == 3


@settings(max_examples=30, deadline=None)
@given(
    angle=st.floats(-np.pi, np.pi),
    shift=st.tuples(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3)),
    measurement=st.sampled_from(MEASUREMENTS),
)
@pytest.mark.slow
def test_rigid_motion_of_the_scenario_leaves_the_spectrum_unchanged(angle, shift, measurement):
    X, _ = weaving_pair(K=300)
    c, s = np.cos(angle), np.sin(angle)
    Rot = np.array([[c, -s], [s, c]])
    Y = X.copy()
    for i in (0, 3):
        Y[:, i : i + 2] = X[:, i : i + 2] @ Rot.T + np.asarray(shift)
    Y[:, [2, 5]] += angle
    R = meas_cov(measurement)
    a = ob.gramian_spectrum(ob.observability_gramian(X, measurement, meas_cov=R))
    b = ob.gramian_spectrum(ob.observability_gramian(Y, measurement, meas_cov=R))
    np.testing.assert_allclose(b.eigenvalues, a.eigenvalues, atol=1e-9 * a.eigenvalues[-1])
    assert b.null_dim == a.null_dim


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), measurement=st.sampled_from(MEASUREMENTS))
def test_gramian_is_symmetric_positive_semidefinite(seed, measurement):
    rng = np.random.default_rng(seed)
    U = np.column_stack(
        [
            rng.uniform(0, 40, 50),
            rng.uniform(-0.3, 0.3, 50),
            rng.uniform(0, 40, 50),
            rng.uniform(-0.3, 0.3, 50),
        ]
    )
    X = simulate(np.array([0.0, 0.0, rng.uniform(-3, 3), 0.0, 300.0, rng.uniform(-3, 3)]), U)
    W = ob.observability_gramian(X, measurement, meas_cov=meas_cov(measurement))
    np.testing.assert_allclose(W, W.T, rtol=0, atol=1e-12 * np.abs(W).max())
    assert np.linalg.eigvalsh(W).min() >= -1e-10 * np.abs(W).max()


def test_noise_weighting_and_max_range():
    X, _ = weaving_pair(K=200)
    W = ob.observability_gramian(X)
    np.testing.assert_allclose(ob.observability_gramian(X, meas_cov=[[4.0]]), W / 4.0)
    rho = np.hypot(X[:, 3] - X[:, 0], X[:, 4] - X[:, 1])
    cut = np.median(rho)
    W_cut = ob.observability_gramian(X, max_range=cut)
    keep = rho <= cut
    np.testing.assert_allclose(W_cut, ob.observability_gramian(X[keep]), rtol=1e-12)
    none = ob.gramian_spectrum(ob.observability_gramian(X, max_range=1.0))
    assert (none.rank, none.null_dim) == (0, 4) and np.isnan(none.smallest_nonzero)


def test_batched_gramian_equals_looped():
    X1, _ = weaving_pair(K=100)
    X2, _ = straight_pair(0.3, 300.0, 10.0, 100)
    batch = np.stack([X1, X2])
    W = ob.observability_gramian(batch, "range+bearing", meas_cov=R_FULL)
    for i, X in enumerate((X1, X2)):
        np.testing.assert_array_equal(
            W[i], ob.observability_gramian(X, "range+bearing", meas_cov=R_FULL)
        )


def test_out_of_phase_start_side_by_side_is_second_order_observable_only():
    inphase, _ = weaving_pair(freq2=0.05)
    outphase, _ = weaving_pair(freq2=0.05, sign2=-1.0)
    generic, _ = weaving_pair(freq2=0.07)
    null = [
        ob.gramian_spectrum(ob.observability_gramian(X)).null_dim
        for X in (inphase, outphase, generic)
    ]
    assert null == [3, 3, 2]
    d = {
        name: [ob.indistinguishability(X, r)[0] for r in (1.0, 2.0)]
        for name, X in (("in", inphase), ("out", outphase), ("gen", generic))
    }
    assert max(d["in"]) < 1e-6  # a curve of indistinguishable starts
    assert d["out"][0] > 1e-4 and d["out"][1] / d["out"][0] == pytest.approx(4.0, rel=0.05)
    assert d["gen"][1] / d["gen"][0] == pytest.approx(2.0, rel=0.05)


def test_indistinguishability_finds_the_equal_separation_circle():
    X, _ = straight_pair(0.0, 300.0, 0.0, 100)
    d, delta = ob.indistinguishability(X, 20.0)
    assert d < 1e-6
    assert np.hypot(*(X[0, 3:5] - X[0, 0:2] + delta)) == pytest.approx(300.0, abs=1e-6)


@pytest.mark.parametrize(
    ("states", "kwargs", "match"),
    [
        (np.zeros((10, 5)), {}, r"states with shape \(\.\.\., K\+1, 3N\), got \(10, 5\)"),
        (np.zeros(6), {}, r"states with shape \(\.\.\., K\+1, 3N\), got \(6,\)"),
        ("nan", {}, "states must be finite"),
        ("ok", {"measurement": "lidar"}, "unknown measurement 'lidar'"),
        ("ok", {"meas_cov": np.eye(2)}, r"meas_cov with shape \(1, 1\), got \(2, 2\)"),
        ("ok", {"meas_cov": [[-1.0]]}, "meas_cov must be symmetric positive definite"),
        ("ok", {"meas_cov": [[np.nan]]}, "meas_cov must be finite"),
        ("ok", {"max_range": 0.0}, "positive max_range"),
        ("ok", {"method": "spline"}, "unknown method 'spline'"),
        ("ok", {"method": "fd"}, "method 'fd' needs controls and dt"),
        (
            "ok",
            {"method": "fd", "controls": np.zeros((3, 4)), "dt": DT},
            r"controls with shape \(10, 4\)",
        ),
        (
            "ok",
            {"method": "fd", "controls": np.zeros((10, 4)), "dt": -1.0},
            "positive finite number",
        ),
        ("batch", {"method": "fd", "controls": np.zeros((10, 4)), "dt": DT}, "one trajectory"),
    ],
)
def test_gramian_bad_input(states, kwargs, match):
    X, _ = straight_pair(0.0, 300.0, 0.0, 10)
    if isinstance(states, str):
        states = {
            "ok": X,
            "nan": np.where(np.arange(6) == 4, np.nan, X),
            "batch": np.stack([X, X]),
        }[states]
    with pytest.raises(ValueError, match=match):
        ob.observability_gramian(states, **kwargs)


def test_samples_where_the_vehicles_coincide_carry_no_information():
    X, _ = straight_pair(0.0, 300.0, 0.0, 10)
    Y = np.concatenate([X, X[-1:]])
    Y[-1, 3:5] = Y[-1, 0:2]  # an extra sample with vehicle 2 on top of vehicle 1
    for measurement in MEASUREMENTS:
        W = ob.observability_gramian(Y, measurement)
        np.testing.assert_array_equal(W, ob.observability_gramian(X, measurement))


def test_spectrum_and_indistinguishability_bad_input():
    with pytest.raises(ValueError, match=r"one Gramian with shape \(2N, 2N\).*got \(3, 3\)"):
        ob.gramian_spectrum(np.eye(3))
    with pytest.raises(ValueError, match="W must be symmetric"):
        ob.gramian_spectrum(np.triu(np.ones((4, 4))))
    with pytest.raises(ValueError, match="W must be finite"):
        ob.gramian_spectrum(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match=r"rtol in \(0, 1\)"):
        ob.gramian_spectrum(np.eye(4), rtol=2.0)
    with pytest.raises(ValueError, match=r"W with shape \(\.\.\., 2N, 2N\).*got \(2, 2\)"):
        ob.relative_gramian(np.eye(2))
    X, _ = straight_pair(0.0, 300.0, 0.0, 10)
    with pytest.raises(ValueError, match="positive finite radius"):
        ob.indistinguishability(X, 0.0)
    with pytest.raises(ValueError, match=r"one trajectory with shape \(K\+1, 6\)"):
        ob.indistinguishability(np.stack([X, X]), 1.0)
    with pytest.raises(ValueError, match="n_angles as an integer"):
        ob.indistinguishability(X, 1.0, n_angles=3)


# --------------------------------------------------------------------------- teams
def three_vehicle_states(rng: np.random.Generator, n: int) -> np.ndarray:
    X = rng.uniform(-10.0, 10.0, (n, 9))
    X[:, [2, 5, 8]] = rng.uniform(-np.pi, np.pi, (n, 3))
    return X


@pytest.mark.slow
def test_three_vehicle_lie_rank_is_six_with_ranges_on_two_pairs():
    # 9 states minus the 3 rigid motions of the team; one range pair leaves vehicle 2 unseen.
    X = three_vehicle_states(np.random.default_rng(5), 8)
    two = SensorSuite((Range(1.0, ((0, 1), (1, 2))),))
    np.testing.assert_array_equal(ob.lie_observability_rank(X, two), 6)
    obs = ob.lie_observability_matrix(X, two)
    G = ob.symmetry_directions(X)
    assert G.shape == (8, 3, 9)
    assert np.abs(obs @ np.swapaxes(G, -1, -2)).max() <= 1e-12 * np.abs(obs).max()
    one = SensorSuite((Range(1.0, ((0, 1),)),))
    np.testing.assert_array_equal(ob.lie_observability_rank(X, one), 3)
    bearings = SensorSuite((Bearing(1.0, ((0, 1), (0, 2))),))
    np.testing.assert_array_equal(ob.lie_observability_rank(X, bearings), 6)


@pytest.mark.parametrize("n", [2, 3, 5])
def test_relative_and_translation_bases_split_the_positions(n):
    Q, T = ob.relative_basis(n), ob.translation_basis(n)
    assert Q.shape == (2 * n, 2 * n - 2) and T.shape == (2 * n, 2)
    B = np.hstack([Q, T])
    np.testing.assert_allclose(B.T @ B, np.eye(2 * n), atol=1e-15)
    np.testing.assert_array_equal(ob.relative_basis(2), ob.RELATIVE_BASIS)
    with pytest.raises(ValueError, match="at least 2 vehicles, got 1"):
        ob.relative_basis(1)


def test_three_vehicle_gramian_matches_finite_differences_and_keeps_translations_null():
    rng = np.random.default_rng(6)
    K = 300
    t = np.arange(K) * DT
    U = np.zeros((K, 6))
    U[:, [0, 2, 4]] = SPEED
    U[:, 1], U[:, 3], U[:, 5] = 0.1 * np.cos(0.3 * t), 0.08 * np.sin(0.2 * t), 0.05
    X = simulate(np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0, 200.0, -200.0, rng.uniform()]), U)
    suite = SensorSuite((Range(1.0, ((0, 1), (1, 2))), Bearing(0.01, ((0, 2),))))
    R = suite.covariance()
    W = ob.observability_gramian(X, suite, meas_cov=R)
    assert W.shape == (6, 6)
    W_fd = ob.observability_gramian(X, suite, meas_cov=R, method="fd", controls=U, dt=DT)
    np.testing.assert_allclose(W_fd, W, rtol=1e-6, atol=1e-7 * np.abs(W).max())
    np.testing.assert_allclose(W @ ob.translation_basis(3), 0.0, atol=1e-9 * np.abs(W).max())
    spec = ob.gramian_spectrum(W)
    assert (spec.rank, spec.null_dim) == (4, 2) and spec.relative_eigenvalues.shape == (4,)
    cost = ob.cost_from_gramian(DT * W)
    assert cost == pytest.approx(ob.gramian_cost(X, U, DT, suite, meas_cov=R), rel=1e-12)
    assert cost < 0
    with pytest.raises(ValueError, match=r"one trajectory with shape \(K\+1, 6\)"):
        ob.indistinguishability(X, 1.0, suite)


# --------------------------------------------------------------------------- planning cost
def test_gramian_cost_batched_equals_looped_and_ranks_paths():
    X1, U1 = weaving_pair(K=300)
    X2, U2 = straight_pair(0.0, 300.0, 0.0, 300)
    X3, U3 = weaving_pair(K=300, freq2=0.05)  # in phase
    X = np.stack([[X1, X2, X3], [X2, X3, X1]])
    U = np.stack([[U1, U2, U3], [U2, U3, U1]])
    for mode in ("min_eig", "inv_cond"):
        cost = ob.gramian_cost(X, U, DT, mode=mode)
        assert cost.shape == (2, 3)
        for idx in np.ndindex(2, 3):
            assert cost[idx] == pytest.approx(
                ob.gramian_cost(X[idx], U[idx], DT, mode=mode), abs=1e-15
            )
        assert cost[0, 0] < 0  # the weaving pair is observable
        assert cost[0, 1] == pytest.approx(
            0.0, abs=1e-12
        )  # straight: nothing beyond the separation
        assert cost[0, 2] == pytest.approx(0.0, abs=1e-12)  # in phase: neither
    inv = ob.gramian_cost(X, U, DT, mode="inv_cond")
    assert ((inv >= -1.0) & (inv <= 0.0)).all()


def test_gramian_cost_min_eig_is_the_relative_eigenvalue_times_dt():
    X, U = weaving_pair(K=300)
    R = meas_cov("range+bearing")
    spec = ob.gramian_spectrum(ob.observability_gramian(X, "range+bearing", meas_cov=R))
    cost = ob.gramian_cost(X, U, DT, measurement="range+bearing", meas_cov=R)
    assert cost == pytest.approx(-DT * spec.relative_eigenvalues[0], rel=1e-10)
    inv = ob.gramian_cost(X, U, 2 * DT, measurement="range+bearing", meas_cov=R, mode="inv_cond")
    assert inv == pytest.approx(-1.0 / spec.condition_number, rel=1e-10)


def test_gramian_accumulates_along_a_tree_branch():
    X, U = weaving_pair(K=300)
    # root → node over steps 0..120, node → leaf over 120..300 (node counted once)
    W = ob.observability_gramian(X[:121]) + ob.observability_gramian(X[121:])
    np.testing.assert_allclose(W, ob.observability_gramian(X), rtol=1e-12)
    for mode in ("min_eig", "inv_cond"):
        assert ob.cost_from_gramian(DT * W, mode) == pytest.approx(
            ob.gramian_cost(X, U, DT, mode=mode), rel=1e-9
        )
    with pytest.raises(ValueError, match="unknown mode 'det'"):
        ob.cost_from_gramian(W, "det")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"controls": np.zeros((5, 4))}, r"controls with shape \(300, 4\)"),
        ({"dt": np.nan}, "dt as a positive finite number"),
        ({"dt": 0.0}, "dt as a positive finite number"),
        ({"dt": "fast"}, "dt as a positive finite number"),
        ({"mode": "trace"}, "unknown mode 'trace'"),
        ({"measurement": "gps"}, "unknown measurement 'gps'"),
        ({"states": np.zeros((1, 6)), "controls": np.zeros((0, 4))}, r"K\+1, 3N\), got \(1, 6\)"),
        ({"controls": np.full((300, 4), np.nan)}, "controls must be finite"),
    ],
)
def test_gramian_cost_bad_input(kwargs, match):
    X, U = weaving_pair(K=300)
    args = {"states": X, "controls": U, "dt": DT} | kwargs
    with pytest.raises(ValueError, match=match):
        ob.gramian_cost(**args)


# --------------------------------------------------------------------------- thesis families
def test_thesis_families_null_space_dimensions():
    families = pytest.importorskip("planner.families")
    from planner.problem.scenario import load_scenario

    scenario = load_scenario("thesis")
    null = {}
    for name in families.FAMILIES:
        traj, _ = families.make_family(name, scenario)
        null[name] = ob.gramian_spectrum(ob.observability_gramian(traj.states)).null_dim
    # Δ constant (straight, in phase) or Δx ≡ 0 (out of phase from side by side): 3;
    # different wavelengths turn the line of sight: only the translations remain.
    assert null == {"straight": 3, "sine-inphase": 3, "sine-outphase": 3, "sine-diff": 2}


@pytest.mark.slow
def test_report_script_writes_table_figure_and_strict_json(tmp_path):
    pytest.importorskip("matplotlib")
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    cmd = [sys.executable, "examples/observability_report.py", "--out", str(tmp_path)]
    cmd += ["--runs", "0", "--random-states", "20", "--radii", "10"]
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=True)
    for family in ("straight", "sine-inphase", "sine-outphase", "sine-diff"):
        assert family in done.stdout
    assert (tmp_path / "gramian_spectra.png").stat().st_size > 0
    text = (tmp_path / "observability.json").read_text()
    report = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    assert report["linear_1d"]["rank"] == 2
    assert {v["score"] for v in report["verdicts"]} >= {"d(10 m)"}
    for m in ("range", "bearing", "range+bearing"):
        assert report["lie"][m]["random_order2"]["min"] == 3
        assert set(report["gramian"][m]) == {
            "straight",
            "sine-inphase",
            "sine-outphase",
            "sine-diff",
        }

    assert report["team"]["predicted_rank"] == report["team"]["rank_at_start"] == 3


@pytest.mark.slow
def test_report_script_on_a_team_scenario_file(tmp_path):
    # team_beacon.toml: three vehicles, every pair linked, one beacon that the families
    # never hear.  Structurally the beacon lifts the rank from 3N − 3 = 6 to 8; along the
    # families only the ranges are in range (rank 6) and the Gramian keeps the translations.
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    cmd = [sys.executable, "examples/observability_report.py", "--out", str(tmp_path)]
    cmd += ["--scenario", "examples/scenarios/team_beacon.toml", "--runs", "0"]
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True, check=True)
    assert "Team of 3 vehicles" in done.stdout
    team = json.loads((tmp_path / "observability.json").read_text())["team"]
    assert (team["rank_at_start"], team["predicted_rank"]) == (8, 8)
    assert (team["rank_at_start_without_beacons"], team["predicted_rank_without_beacons"]) == (6, 6)
    assert team["components"] == [[1, 2, 3]] and team["unobservable_per_component"] == [1]
    straight = team["families"]["straight"]
    assert straight["beacon_heard_fraction"] == 0.0
    assert straight["lie_rank_min"] == straight["lie_rank_max"] == 6
    assert straight["gramian_null_dim"] >= 2
    assert not (tmp_path / "gramian_spectra.png").exists()  # pair-only figure


# --------------------------------------------------------------------------- teams and beacons
def _team(links, beacons=()):
    comps = (Range(1.0, links),) if links else ()
    comps += tuple(BeaconRange(1.0, p, v) for p, v in beacons)
    return SensorSuite(comps)


B1, B2 = (40.0, 25.0), (-30.0, 60.0)
TEAM_CASES = {
    # name: (N, links, beacons (position, vehicles that hear it))
    "3-path": (3, ((0, 1), (1, 2)), ()),
    "3-path+beacon": (3, ((0, 1), (1, 2)), ((B1, (0,)),)),
    "3-path+2-beacons": (3, ((0, 1), (1, 2)), ((B1, (0,)), (B2, (2,)))),
    "3-one-link": (3, ((0, 1),), ()),
    "3-one-link+lone-beacon": (3, ((0, 1),), ((B1, (2,)),)),
    "4-chain": (4, ((0, 1), (1, 2), (2, 3)), ()),
    "4-all+beacon": (4, ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)), ((B1, (0, 1, 2, 3)),)),
    "4-split": (4, ((0, 1), (2, 3)), ()),
    "4-split+beacon": (4, ((0, 1), (2, 3)), ((B1, (1,)),)),
}
TEAM_RANKS = {  # 3N − Σ u(c), u = 3 / 1 / 0 for 0 / 1 / ≥ 2 beacons heard in component c
    "3-path": 6,
    "3-path+beacon": 8,
    "3-path+2-beacons": 9,
    "3-one-link": 3,
    "3-one-link+lone-beacon": 5,
    "4-chain": 9,
    "4-all+beacon": 11,
    "4-split": 6,
    "4-split+beacon": 8,
}


def team_states(rng: np.random.Generator, n_vehicles: int, count: int) -> np.ndarray:
    X = rng.uniform(-100.0, 100.0, (count, 3 * n_vehicles))
    X[:, 2::3] = rng.uniform(-np.pi, np.pi, (count, n_vehicles))
    return X


@pytest.mark.slow
@pytest.mark.parametrize("case", list(TEAM_CASES))
def test_team_lie_rank_is_3n_minus_the_rigid_motions_left_by_the_beacons(case):
    n, links, beacons = TEAM_CASES[case]
    suite = _team(links, beacons)
    X = team_states(np.random.default_rng(len(case)), n, 3)
    rank = ob.lie_observability_rank(X, suite)
    np.testing.assert_array_equal(rank, ob.predicted_lie_rank(suite, n))
    assert ob.predicted_lie_rank(suite, n) == TEAM_RANKS[case]


def test_team_null_space_without_beacon_is_the_rigid_motion_and_a_beacon_fixes_its_point():
    x = team_states(np.random.default_rng(9), 3, 1)[0]
    path = _team(((0, 1), (1, 2)))
    res = ob.lie_observability(x, path)
    G = np.linalg.qr(ob.symmetry_directions(x).T)[0]
    np.testing.assert_allclose(res.null_space @ res.null_space.T, G @ G.T, atol=1e-8)
    # one beacon: the null space is the rotation of positions and headings about the beacon
    beacon = _team(((0, 1), (1, 2)), ((B1, (0,)),))
    res = ob.lie_observability(x, beacon)
    assert res.null_space.shape == (9, 1)
    tx, ty, rot0 = ob.symmetry_directions(x)  # rotation about c = rot0 + c_y tx − c_x ty
    rot = rot0 + B1[1] * tx - B1[0] * ty
    rot /= np.linalg.norm(rot)
    np.testing.assert_allclose(np.abs(res.null_space[:, 0] @ rot), 1.0, atol=1e-8)


@pytest.mark.slow
def test_lie_rank_with_absent_rows():
    # a beacon row that is out of range counts as absent: the rank falls back to 3N − 3
    X = team_states(np.random.default_rng(12), 3, 4)
    suite = _team(((0, 1), (1, 2)), ((B1, (0,)),))
    on = np.ones((4, 3), dtype=bool)
    np.testing.assert_array_equal(ob.lie_observability_rank(X, suite, active=on), 8)
    on[:, 2] = False
    np.testing.assert_array_equal(ob.lie_observability_rank(X, suite, active=on), 6)
    on[:, 1] = False  # the (1, 2) link too: vehicle 2 is cut off
    np.testing.assert_array_equal(ob.lie_observability_rank(X, suite, active=on), 3)
    with pytest.raises(ValueError, match=r"expected active with shape \(4, 3\), got \(4, 2\)"):
        ob.lie_observability_rank(X, suite, active=on[:, :2])


def test_predicted_rank_reads_the_graph():
    suite = _team(((0, 1), (2, 3)), ((B1, (1,)), (B2, (0,))))
    assert [c for c in ob.graph.components(suite, 5)] == [(0, 1), (2, 3), (4,)]
    assert ob.unobservable_per_component(suite, 5) == [0, 3, 3]
    assert ob.predicted_lie_rank(suite, 5) == 9
    with pytest.raises(ValueError, match="measures 4 vehicles, got vehicles = 3"):
        ob.predicted_lie_rank(suite, 3)


def test_team_gramian_with_a_beacon_sees_the_translations():
    # Three weaving vehicles: ranges on a path graph leave the two translations null
    # (rank 2N − 2 = 4); a beacon heard by vehicle 0 from changing directions fills them
    # (rank 2N = 6); a per-row max_range that never hears it leaves rank 4.
    K = 300
    t = np.arange(K) * DT
    U = np.zeros((K, 6))
    U[:, [0, 2, 4]] = SPEED
    U[:, 1], U[:, 3], U[:, 5] = 0.1 * np.cos(0.3 * t), 0.08 * np.sin(0.2 * t), 0.05
    X = simulate(np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0, 200.0, -200.0, 0.3]), U)
    links = ((0, 1), (1, 2))
    for beacons, rank in (((), 4), ((((450.0, -100.0), (0,)),), 6)):
        suite = _team(links, beacons)
        R = suite.covariance()
        W = ob.observability_gramian(X, suite, meas_cov=R)
        W_fd = ob.observability_gramian(X, suite, meas_cov=R, method="fd", controls=U, dt=DT)
        np.testing.assert_allclose(W_fd, W, rtol=1e-6, atol=1e-7 * np.abs(W).max())
        assert ob.gramian_spectrum(W).rank == rank
    deaf = SensorSuite((Range(1.0, links), BeaconRange(1.0, (450.0, -100.0), (0,), max_range=1.0)))
    assert ob.gramian_spectrum(ob.observability_gramian(X, deaf)).rank == 4


TOO_TIGHT = """max_turn_rate = 0.05
[[vehicles]]
start = [0.0, 0.0, 0.0]
goal = [4000.0, 0.0]
[[vehicles]]
start = [0.0, 350.0, 0.0]
goal = [4000.0, 350.0]
[[vehicles]]
start = [0.0, 700.0, 0.0]
goal = [4000.0, 700.0]
"""


@pytest.mark.slow
def test_report_skips_the_families_that_cannot_fly_the_scenario(load_example, tmp_path, capsys):
    # Issue 21 item 11; before: a PlanningError traceback (the sinusoids' default
    # wavelength needs 0.14 rad/s here, above the 0.05 rad/s limit).
    import json

    rep = load_example("observability_report")
    sc = tmp_path / "tight.toml"
    sc.write_text(TOO_TIGHT)
    out = tmp_path / "o"
    assert rep.main(["--scenario", str(sc), "--runs", "0", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    report = json.loads((out / "observability.json").read_text())
    assert sorted(report["skipped"]) == ["sine-diff", "sine-inphase", "sine-outphase"]
    assert list(report["team"]["families"]) == ["straight"]
    for family, why in report["skipped"].items():
        assert f"skipped {family}: {why}" in printed and "above max_turn_rate 0.05" in why


def test_report_on_a_bad_scenario_is_one_line(load_example, tmp_path, capsys):
    rep = load_example("observability_report")
    sc = tmp_path / "bad.toml"
    sc.write_text("[noise]\nsigma_speed = -1\n")
    assert rep.main(["--scenario", str(sc), "--runs", "0", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.startswith(f"error: {sc}: noise.sigma_speed: ")
    assert not (tmp_path / "o").exists()
