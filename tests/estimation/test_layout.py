import numpy as np
import pytest

from estimation import layout


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_indices_match_the_documented_order(n):
    x = np.arange(3 * n, dtype=float)
    np.testing.assert_array_equal(
        layout.position_columns(n), [3 * i + c for i in range(n) for c in (0, 1)]
    )
    np.testing.assert_array_equal(layout.heading_idx(n), 3 * np.arange(n) + 2)
    np.testing.assert_array_equal(layout.speed_idx(n), 2 * np.arange(n))
    np.testing.assert_array_equal(layout.turn_rate_idx(n), 2 * np.arange(n) + 1)
    np.testing.assert_array_equal(layout.positions(x), x[layout.position_idx(n)])
    np.testing.assert_array_equal(layout.headings(x), x[layout.heading_idx(n)])
    for i in range(n):
        np.testing.assert_array_equal(x[layout.pose_slice(i)], layout.split_state(x)[i])
    assert layout.vehicles_in_state(layout.state_dim(n)) == n
    assert layout.vehicles_in_control(layout.control_dim(n)) == n


def test_split_and_join_are_inverse():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((4, 5, 9))
    u = rng.standard_normal((4, 5, 6))
    assert layout.split_state(x).shape == (4, 5, 3, 3)
    np.testing.assert_array_equal(layout.join_state(layout.split_state(x)), x)
    np.testing.assert_array_equal(layout.join_control(layout.split_control(u)), u)
    xy, th = layout.positions(x), layout.headings(x)
    np.testing.assert_array_equal(layout.states_from_poses(xy, th), x)


def test_position_var_and_rmse():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((7, 9, 9))
    P = A @ np.swapaxes(A, -1, -2)
    var = layout.position_var(P)
    assert var.shape == (7, 3)
    for i in range(3):
        np.testing.assert_array_equal(var[:, i], P[:, 3 * i, 3 * i] + P[:, 3 * i + 1, 3 * i + 1])
    np.testing.assert_array_equal(layout.position_rmse(P), np.sqrt(var))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: layout.vehicles_in_state(7), "positive multiple of 3, got 7"),
        (lambda: layout.vehicles_in_state(0), "positive multiple of 3, got 0"),
        (lambda: layout.vehicles_in_control(3), "positive multiple of 2, got 3"),
        (lambda: layout.vehicles_in_state(6.0), "as an integer, got 6.0"),
        (lambda: layout.split_state(np.zeros(5)), "multiple of 3, got 5"),
        (lambda: layout.join_state(np.zeros((2, 2))), r"shape \(\.\.\., N, 3\), got \(2, 2\)"),
        (lambda: layout.join_control(np.zeros((2, 3))), r"shape \(\.\.\., N, 2\), got \(2, 3\)"),
        (lambda: layout.position_var(np.zeros((6, 5))), r"\(\.\.\., 3N, 3N\), got \(6, 5\)"),
        (lambda: layout.position_var(np.zeros((4, 4))), "multiple of 3, got 4"),
        (lambda: layout.states_from_poses(np.zeros((2, 3))), r"\(\.\.\., N, 2\), got \(2, 3\)"),
    ],
)
def test_bad_dimensions_are_refused(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_check_planar_poses_names_the_first_vehicle_that_is_not_a_pose():
    from estimation.models import Team, model_class

    layout.check_planar_poses(Team.uniform(3), "the test needs poses")  # unicycles: quiet
    uni, air = model_class("unicycle"), model_class("dubins-airplane")
    team = Team((uni, air, air))
    with pytest.raises(
        ValueError, match=r"^the test needs poses; vehicle 2 is a 'dubins-airplane'"
    ):
        layout.check_planar_poses(team, "the test needs poses")
