"""Reference tests of the sensor components and the suite that stacks them.

Every component's analytic Jacobian is held to central finite differences of its
own model, for two and three vehicles and across the ±π wrap of a bearing; the
suite's stacked quantities are held to the components'.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimation.sensors import MIN_PREDICTED_RANGE, Bearing, Range, SensorSuite
from estimation.testing import check_component_jacobian, random_state

FD_STEP = 1e-4  # balances round-off (coordinates up to 3 km) against truncation (ρ ≥ 1 m)
ALL_PAIRS_3 = ((0, 1), (1, 2), (0, 2))


COMPONENTS = {
    "range": Range(1.0),
    "bearing": Bearing(0.01),
    "range-3": Range(1.0, ALL_PAIRS_3),
    "bearing-3": Bearing(0.01, ((2, 0), (1, 2))),
}


@pytest.mark.parametrize("name", list(COMPONENTS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_component_jacobian_matches_finite_differences(name, seed):
    sensor = COMPONENTS[name]
    rng = np.random.default_rng(seed)
    for _ in range(20):
        check_component_jacobian(sensor, random_state(rng, sensor.vehicles_needed))


coord = st.floats(-3000.0, 3000.0, allow_nan=False, allow_infinity=False)
angle = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(
    x=st.tuples(coord, coord, angle, coord, coord, angle).filter(
        lambda s: np.hypot(s[3] - s[0], s[4] - s[1]) >= 1.0
    )
)
def test_jacobians_match_finite_differences_hypothesis(x):
    for sensor in (COMPONENTS["range"], COMPONENTS["bearing"]):
        check_component_jacobian(sensor, np.array(x))


@pytest.mark.parametrize("offset", [1e-3, -1e-3, 0.0])
def test_bearing_jacobian_across_the_wrap(offset):
    # Vehicle 2 right behind vehicle 1 (β12 = ±π): the wrapped model jumps by 2π
    # between the two sides, and its derivative is the smooth one on both.
    x = np.array([300.0, 0.0, 0.0, 0.0, offset, 0.2])
    b = Bearing(0.01)
    h = b.h(x)
    assert abs(abs(h[0]) - np.pi) < 1e-5
    check_component_jacobian(b, x)
    # Moving vehicle 2 across the line of sight flips the wrapped value by ≈ 2π ...
    e = np.zeros(6)
    e[4] = 2e-3
    jump = b.h(x + e)[0] - b.h(x - e)[0]
    assert abs(abs(jump) - 2 * np.pi) < 1e-2
    # ... which the suite's residual wraps back to the small difference H e.
    suite = SensorSuite((b,))
    np.testing.assert_allclose(
        suite.residual(b.h(x + e), b.h(x - e)), b.jacobian(x) @ (2 * e), rtol=1e-5, atol=1e-12
    )


def test_range_and_bearing_analytic_values():
    # Vehicle 2 due north of vehicle 1 at 5 m; both headings zero.
    x = np.array([1.0, 2.0, 0.0, 1.0, 7.0, 0.0])
    np.testing.assert_allclose(Range().h(x), [5.0])
    np.testing.assert_allclose(Bearing().h(x), [np.pi / 2, -np.pi / 2])
    np.testing.assert_allclose(Range().jacobian(x), [[0, -1, 0, 0, 1, 0]], atol=1e-15)
    # Both bearings see the same line of sight: equal position derivatives
    # (the thesis prints the second row with the opposite sign).
    np.testing.assert_allclose(
        Bearing().jacobian(x), [[0.2, 0, -1, -0.2, 0, 0], [0.2, 0, 0, -0.2, 0, -1]], atol=1e-15
    )
    # Turning vehicle 1 towards vehicle 2 zeroes its bearing.
    x[2] = np.pi / 2
    assert Bearing().h(x)[0] == pytest.approx(0.0)


def test_components_describe_their_rows():
    r, b = Range(2.0, ((0, 1), (1, 2))), Bearing(0.1, ((2, 0),))
    assert (r.rows, b.rows) == (2, 2)
    assert r.row_vehicles() == ((0, 1), (1, 2))
    # a bearing pair is seen from both ends: (2 sees 0), (0 sees 2)
    assert b.row_vehicles() == ((2, 0), (0, 2))
    np.testing.assert_array_equal(r.variances(), [4.0, 4.0])
    np.testing.assert_allclose(b.variances(), [0.01, 0.01], rtol=1e-15)
    assert (r.wrapped, b.wrapped) == (False, True)
    assert (r.vehicles_needed, b.vehicles_needed) == (3, 3)


def test_suite_stacks_its_components():
    rng = np.random.default_rng(4)
    r, b = Range(2.0, ((0, 1), (1, 2))), Bearing(0.1, ((2, 0),))
    suite = SensorSuite((r, b), max_range=500.0)
    x = np.stack([random_state(rng, 3) for _ in range(5)])
    assert suite.dim == 4 and suite.names == ("range", "bearing") and suite.use_bearing
    np.testing.assert_array_equal(suite.h(x), np.concatenate([r.h(x), b.h(x)], axis=-1))
    np.testing.assert_array_equal(
        suite.jacobian(x), np.concatenate([r.jacobian(x), b.jacobian(x)], axis=-2)
    )
    assert suite.row_pairs().tolist() == [list(p) for p in r.row_pairs() + b.row_pairs()]
    np.testing.assert_array_equal(suite.wrapped(), [False, False, True, True])
    np.testing.assert_allclose(suite.covariance(), np.diag([4.0, 4.0, 0.01, 0.01]), rtol=1e-15)
    # the row distance of a range row is its value
    np.testing.assert_array_equal(suite.row_distance(x)[..., :2], r.h(x))
    np.testing.assert_array_equal(suite.in_range(x), suite.row_distance(x) <= 500.0)
    # the model evaluates on anything with the ufuncs: unwrapped rows, same modulo 2π
    raw = np.stack(suite.evaluate(np.moveaxis(x, -1, 0)), axis=-1)
    np.testing.assert_allclose(suite.wrap(raw - suite.h(x)), 0.0, atol=1e-12)


def test_from_names_and_two_vehicle_defaults():
    suite = SensorSuite.from_names(("range", "bearing"), 2.0, 0.1)
    assert suite.names == ("range", "bearing") and suite.dim == 3
    np.testing.assert_allclose(suite.covariance(), np.diag([4.0, 0.01, 0.01]), rtol=1e-15)
    assert suite.row_table()[:, 1:].tolist() == [[0, 1], [0, 1], [1, 0]]
    # names are stacked range first, whatever their order, and may be joined with '+'
    assert SensorSuite.from_names(("bearing", "range")).names == ("range", "bearing")
    assert SensorSuite.from_names("range+bearing").names == ("range", "bearing")
    only = SensorSuite.from_names(("range",), 3.0)
    assert only.dim == 1 and not only.use_bearing
    np.testing.assert_array_equal(only.covariance(), [[9.0]])


def test_scaled_multiplies_every_variance():
    suite = SensorSuite.from_names(("range", "bearing"), 2.0, 0.1, max_range=300.0)
    coarse = suite.scaled(20.0)
    np.testing.assert_array_equal(coarse.variances(), suite.variances() * 20.0)
    np.testing.assert_array_equal(coarse.scaled(0.5).variances(), suite.variances() * 20.0 * 0.5)
    assert coarse.max_range == 300.0 and coarse.components == suite.components


def test_residual_wraps_only_angle_rows():
    suite = SensorSuite.from_names(("range", "bearing"))
    z = np.array([10.0, np.pi - 0.01, -np.pi + 0.02])
    h = np.array([3.0 * np.pi, -np.pi + 0.01, np.pi - 0.02])
    np.testing.assert_allclose(suite.residual(z, h), [10.0 - 3.0 * np.pi, -0.02, 0.04], atol=1e-12)


def test_gating_rows_of_coincident_pairs():
    suite = SensorSuite((Range(1.0, ALL_PAIRS_3), Bearing(0.01, ((0, 1),))), max_range=100.0)
    x = np.array([0.0, 0.0, 0.0, 5e-7, 0.0, 0.0, 50.0, 0.0, 0.0])  # 0 and 1 within 1e-6 m
    # rows: ρ01, ρ12, ρ02, β01, β10
    np.testing.assert_array_equal(suite.gated(x), [True, False, False, True, True])
    np.testing.assert_array_equal(suite.in_range(x), [True, True, True, True, True])
    np.testing.assert_array_equal(suite.usable(x), [False, True, True, False, False])
    far = x.copy()
    far[6] = 150.0
    np.testing.assert_array_equal(suite.usable(far), [False, False, False, False, False])
    assert 0 < suite.row_distance(x)[0] < MIN_PREDICTED_RANGE


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Range(0.0), "range: expected sigma as a positive finite number, got 0.0"),
        (lambda: Bearing(np.nan), "bearing: expected sigma as a positive finite number"),
        (lambda: Range(True), "expected sigma as a positive finite number, got True"),
        (lambda: Range(1.0, ()), "non-empty sequence of"),
        (lambda: Range(1.0, ((0, 0),)), r"two different vehicles, got \(0, 0\)"),
        (lambda: Range(1.0, ((0, 1), (1, 0))), "each pair once"),
        (lambda: Range(1.0, ((0, -1),)), r"\(i, j\) vehicle indices, got \(\(0, -1\),\)"),
        (lambda: Range(1.0, ((0, 1.5),)), "vehicle indices"),
        (lambda: Range(1.0, ((0, 1, 2),)), "vehicle indices"),
        (lambda: SensorSuite(()), "non-empty sequence of Range/Bearing"),
        (lambda: SensorSuite(("range",)), "non-empty sequence of Range/Bearing"),
        (lambda: SensorSuite((Range(),), max_range=0.0), "positive max_range"),
        (lambda: SensorSuite((Range(),), variance_scale=-1.0), "positive finite variance_scale"),
        (lambda: SensorSuite.from_names(("sonar",)), "unknown measurement 'sonar'"),
        (lambda: SensorSuite.from_names(("range", "range")), "each once"),
        (lambda: SensorSuite.from_names(()), "unknown measurement"),
        (lambda: Range(1.0, ((0, 2),)).h(np.zeros(6)), r"at least 3 vehicles \(\.\.\., 9\)"),
        (lambda: SensorSuite((Range(),)).jacobian(np.zeros(3)), "at least 2 vehicles"),
    ],
)
def test_bad_sensors_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()
