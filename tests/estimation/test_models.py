"""Reference tests of the team kinematics (the measurement models: tests/test_sensors.py).

Analytic Jacobians are checked against central finite differences of the model
functions themselves, so a sign or index slip in either shows up.
"""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation import models
from estimation.sensors import SensorSuite

DT = 0.1
FD_STEP = 1e-4  # balances round-off (coordinates up to 3 km) against truncation (ρ ≥ 1 m)
SEEDS = [0, 1, 2, 3, 4]


def random_state(rng: np.random.Generator, n: int = 2, min_range: float = 1.0) -> np.ndarray:
    """A joint state of n vehicles: positions in a few km, any heading, all ≥ min_range apart."""
    pairs = list(itertools.combinations(range(n), 2)) or [(0, 1)]
    suite = SensorSuite.from_names(("range",), pairs=pairs)
    while True:
        poses = np.column_stack(
            [rng.uniform(-2000.0, 2000.0, (n, 2)), rng.uniform(-np.pi, np.pi, n)]
        )
        x = poses.reshape(-1)
        if n == 1 or suite.row_distance(x).min() >= min_range:
            return x


def random_control(rng: np.random.Generator, n: int = 2) -> np.ndarray:
    return np.column_stack([rng.uniform(0.0, 40.0, n), rng.uniform(-0.3, 0.3, n)]).reshape(-1)


def central_diff(f, x: np.ndarray, wrap: bool = False) -> np.ndarray:
    """∂f/∂x by central differences, shape f(x).shape + x.shape; optional angle wrapping."""
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = FD_STEP
        diff = f(x + e) - f(x - e)
        if wrap:
            diff = models.wrap_angle(diff)
        cols.append(diff / (2 * FD_STEP))
    return np.stack(cols, axis=-1)


def check_jacobians(x: np.ndarray, u: np.ndarray) -> None:
    F, G = models.team_jacobians(x, u, DT)
    np.testing.assert_allclose(
        F, central_diff(lambda s: models.team_step(s, u, DT), x), rtol=1e-6, atol=1e-7
    )
    np.testing.assert_allclose(
        G, central_diff(lambda c: models.team_step(x, c, DT), u), rtol=1e-6, atol=1e-7
    )


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("seed", SEEDS)
def test_jacobians_match_finite_differences_fixed_seeds(seed, n):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        check_jacobians(random_state(rng, n), random_control(rng, n))


def test_vehicles_move_independently():
    # Each vehicle's step depends on its own pose and control only: F and G are block diagonal.
    rng = np.random.default_rng(9)
    x, u = random_state(rng, 3), random_control(rng, 3)
    F, G = models.team_jacobians(x, u, DT)
    for i, j in itertools.permutations(range(3), 2):
        np.testing.assert_array_equal(F[3 * i : 3 * i + 3, 3 * j : 3 * j + 3], 0.0)
        np.testing.assert_array_equal(G[3 * i : 3 * i + 3, 2 * j : 2 * j + 2], 0.0)
    # Stepping the team is stepping each vehicle alone.
    team = models.team_step(x, u, DT)
    for i in range(3):
        alone = models.team_step(x[3 * i : 3 * i + 3], u[2 * i : 2 * i + 2], DT)
        np.testing.assert_array_equal(team[3 * i : 3 * i + 3], alone)


coord = st.floats(-3000.0, 3000.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
speed = st.floats(0.0, 50.0, allow_nan=False, allow_infinity=False)
rate = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(
    x=st.tuples(coord, coord, angle, coord, coord, angle).filter(
        lambda s: np.hypot(s[3] - s[0], s[4] - s[1]) >= 1.0
    ),
    u=st.tuples(speed, rate, speed, rate),
)
def test_jacobians_match_finite_differences_hypothesis(x, u):
    check_jacobians(np.array(x), np.array(u))


def test_team_step_and_jacobians_refuse_mismatched_controls():
    with pytest.raises(
        ValueError, match=r"expected controls \(\.\.\., 4\) for states of 2 vehicles"
    ):
        models.team_step(np.zeros(6), np.zeros(6), DT)
    with pytest.raises(
        ValueError, match=r"expected controls \(\.\.\., 6\) for states of 3 vehicles"
    ):
        models.team_jacobians(np.zeros(9), np.zeros(4), DT)
    with pytest.raises(ValueError, match="positive multiple of 3, got 5"):
        models.team_step(np.zeros(5), np.zeros(4), DT)


# ----------------------------------------------------------------------- wrap_angle


@settings(max_examples=300, deadline=None)
@given(a=st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False))
def test_wrap_angle_properties(a):
    w = models.wrap_angle(a)
    # In [-π, π).
    assert -np.pi <= w < np.pi
    # Differs from the input by a whole number of turns.
    turns = (a - w) / (2 * np.pi)
    assert abs(turns - round(turns)) < 1e-9
    # Idempotent and periodic.
    assert models.wrap_angle(w) == pytest.approx(w, abs=1e-12)
    assert abs(models.wrap_angle(models.wrap_angle(a + 2 * np.pi) - w)) < 1e-9


def test_wrap_angle_fixed_points_and_arrays():
    np.testing.assert_allclose(models.wrap_angle(np.array([0.0, 1.0, -1.0])), [0.0, 1.0, -1.0])
    # [-π, π): +π maps to −π, 3π/2 to −π/2.
    assert models.wrap_angle(np.pi) == pytest.approx(-np.pi)
    assert models.wrap_angle(1.5 * np.pi) == pytest.approx(-0.5 * np.pi)
    rng = np.random.default_rng(7)
    a = rng.uniform(-50, 50, size=(3, 4))
    w = models.wrap_angle(a)
    assert w.shape == a.shape
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)


# ----------------------------------------------------------------------- team_step


def test_team_step_analytic_straight_and_hold():
    x = np.array([10.0, -5.0, np.pi / 3, 0.0, 300.0, -np.pi / 2])
    u = np.array([30.0, 0.0, 20.0, 0.1])
    nxt = models.team_step(x, u, DT)
    np.testing.assert_allclose(
        nxt,
        [10.0 + 3.0 * 0.5, -5.0 + 3.0 * np.sqrt(3) / 2, np.pi / 3, 0.0, 298.0, -np.pi / 2 + 0.01],
        atol=1e-12,
    )
    # Zero controls hold the state.
    np.testing.assert_array_equal(models.team_step(x, np.zeros(4), DT), x)


def test_team_step_broadcasts_like_a_loop():
    rng = np.random.default_rng(11)
    xs = np.stack([random_state(rng) for _ in range(5)])  # (5, 6)
    us = np.stack([random_control(rng) for _ in range(5)])  # (5, 4)
    x_copy, u_copy = xs.copy(), us.copy()

    batched = models.team_step(xs, us, DT)
    assert batched.shape == (5, 6)
    for r in range(5):
        np.testing.assert_allclose(batched[r], models.team_step(xs[r], us[r], DT), rtol=1e-15)
    # One state, many controls; many states, one control.
    one_x = models.team_step(xs[0], us, DT)
    assert one_x.shape == (5, 6)
    for r in range(5):
        np.testing.assert_allclose(one_x[r], models.team_step(xs[0], us[r], DT), rtol=1e-15)
    one_u = models.team_step(xs, us[0], DT)
    assert one_u.shape == (5, 6)
    for r in range(5):
        np.testing.assert_allclose(one_u[r], models.team_step(xs[r], us[0], DT), rtol=1e-15)
    # Outer product over two leading axes.
    grid = models.team_step(xs[:, None, :], us[None, :, :], DT)
    assert grid.shape == (5, 5, 6)
    for a in range(5):
        for b in range(5):
            np.testing.assert_allclose(grid[a, b], models.team_step(xs[a], us[b], DT), rtol=1e-15)
    # Inputs untouched.
    np.testing.assert_array_equal(xs, x_copy)
    np.testing.assert_array_equal(us, u_copy)


def test_jacobians_broadcast_like_a_loop():
    rng = np.random.default_rng(12)
    xs = np.stack([random_state(rng) for _ in range(4)])
    us = np.stack([random_control(rng) for _ in range(4)])
    F, G = models.team_jacobians(xs[:, None, :], us[None, :, :], DT)
    assert F.shape == (4, 4, 6, 6) and G.shape == (4, 4, 6, 4)
    for a in range(4):
        for b in range(4):
            Fab, Gab = models.team_jacobians(xs[a], us[b], DT)
            np.testing.assert_array_equal(F[a, b], Fab)
            np.testing.assert_array_equal(G[a, b], Gab)


def test_linear_1d_model_is_the_double_integrator_pair():
    A, B, C = models.linear_1d_model()
    # ẋ = A x + B a: positions integrate velocities, velocities integrate accelerations.
    x = np.array([1.0, 2.0, 3.0, 4.0])
    a = np.array([0.5, -0.5])
    np.testing.assert_array_equal(A @ x + B @ a, [2.0, 0.5, 4.0, -0.5])
    np.testing.assert_array_equal(C @ x, [1.0 - 3.0, 2.0 - 4.0])
