"""Reference tests of the compiled batch rollout, the refiner's cost engine.

:func:`estimation.batch_rollout.arrival_variance` is held to the numpy reference
:func:`estimation.rollout.covariance_rollout` (``history=True``) followed by
:func:`estimation.layout.position_var` at each vehicle's arrival step, to 1e-9
relative: on thesis-preset plans, on a three-vehicle team with partial links, a
limited link range, a beacon and bearings, with different arrival steps per
vehicle and vehicles holding still after arrival, and on a batch of different
plans at once (each row its own rollout).  ``before=True`` gives the variance
one step before arrival.  Bad inputs raise one ``ValueError`` each.
"""

import dataclasses
import functools

import numpy as np
import pytest

from estimation import batch_rollout, layout, models
from estimation.batch_rollout import arrival_variance
from estimation.rollout import covariance_rollout
from planner import registry
from planner.families import make_family
from planner.problem.filtering import filter_config
from planner.problem.scenario import Beacon, Link, Sensors, load_scenario

RTOL = 1e-9  # two implementations of one filter (module docstring)
TEAM = "examples/scenarios/team_beacon.toml"
#: Three vehicles: vehicle 0 weaves between 1 (300 m left) and 2 (250 m right).
TEAM_START = np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0, 40.0, -250.0, 0.0])


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    """Compile (or load) the kernel before any test runs."""
    batch_rollout.warm_up()


# ------------------------------------------------------------------ helpers


def reference(X, U, moving, arrival, P0, config) -> np.ndarray:
    """Numpy reference: ``position_var`` of the rollout history at each arrival, (b, N) [m²]."""
    hist = covariance_rollout(X, U, P0, config, moving=moving, history=True)
    var = layout.position_var(hist)  # (b, K+1, N)
    b, n = np.shape(arrival)
    return np.array([[var[j, arrival[j][i], i] for i in range(n)] for j in range(b)])


def team_scenario():
    """Three vehicles: range on (0, 1) unlimited and (1, 2) up to 450 m, bearings, a beacon."""
    sc = load_scenario(TEAM)
    return dataclasses.replace(
        sc,
        sensors=Sensors(("range", "bearing"), 1.0e9),
        links=(Link((0, 1)), Link((1, 2), max_range=450.0)),
        beacons=(Beacon((400.0, -150.0), 300.0, 0.5),),
        initial_cov=(4.0, 4.0, 1e-4, 9.0, 9.0, 4e-4, 1.0, 1.0, 1e-4),
    )


def team_plan(steps: int, arrival: tuple[int, int, int], phase: float = 0.0, dt: float = 0.1):
    """Weaving nominal plan of three vehicles that hold still from their own arrival step.

    Returns
    -------
    X : ndarray (steps+1, 9), U : ndarray (steps, 6), moving : ndarray of bool (steps, 3)
    """
    t = np.arange(steps) * dt
    U = np.zeros((steps, 6))
    U[:, [0, 2, 4]] = 30.0
    U[:, 1] = 0.12 * np.cos(2 * np.pi * 0.05 * t + phase)
    U[:, 3] = -0.08 * np.sin(2 * np.pi * 0.03 * t)
    U[:, 5] = 0.05 * np.sin(2 * np.pi * 0.04 * t - phase)
    moving = np.arange(steps)[:, None] < np.asarray(arrival)[None, :]
    U[~np.repeat(moving, 2, axis=1)] = 0.0  # held: zero speed and turn rate
    X = [TEAM_START.copy()]
    for u in U:
        X.append(models.team_step(X[-1], u, dt))
    return np.array(X), U, moving


def held_to(traj, steps: int):
    """``(X, U, moving)`` of ``traj`` extended to ``steps`` steps by holding still at its end."""
    extra = steps - traj.steps
    X = np.concatenate([traj.states, np.repeat(traj.states[-1:], extra, axis=0)])
    U = np.concatenate([traj.controls, np.zeros((extra, traj.controls.shape[1]))])
    moving = np.concatenate([traj.moving(), np.zeros((extra, traj.n_vehicles), bool)])
    return X, U, moving


@functools.cache
def thesis_families():
    """Every thesis-preset family plan, as ``(X, U, moving)`` on one clock (straight held)."""
    sc = load_scenario("thesis")
    names = ("straight", "sine-inphase", "sine-outphase", "sine-diff")
    plans = [make_family(name, sc)[0] for name in names]
    K = max(p.steps for p in plans)
    return sc, [held_to(p, K) for p in plans]


# ------------------------------------------------------------------ equals the numpy rollout


def test_thesis_plan_equals_numpy_rollout_at_its_arrival_and_other_steps():
    sc = load_scenario("thesis")
    traj = registry.get("sine-diff")(sc, seed=1, time_limit=5).trajectory
    cfg = filter_config(sc)
    X, U, mov = traj.states[None], traj.controls[None], traj.moving()[None]
    P0 = sc.initial_covariance()
    K = traj.steps
    for arrival in (traj.arrival_step, (700, K), (K, 1), (0, 350)):
        arr = np.array([arrival])
        got = arrival_variance(X, U, mov, arr, P0, cfg)
        np.testing.assert_allclose(got, reference(X, U, mov, arr, P0, cfg), rtol=RTOL, atol=0)
    # Not vacuous: the variance grows along the plan, so each step reads a different value.
    early, late = arrival_variance(X, U, mov, np.array([[350, K]]), P0, cfg)[0]
    assert early < arrival_variance(X, U, mov, np.array([[K, K]]), P0, cfg)[0, 0]
    assert late > 0


def test_a_rollout_continued_from_the_history_equals_the_whole_rollout():
    # covariance_history's P_k, rolled on from step k along the rest of the plan, gives
    # the whole rollout's variances (the EKF keeps P in state coordinates: bit for bit),
    # with one start per plan; its P_0 is P0 and its last covariance is not P0.
    from estimation.batch_rollout import covariance_history

    sc, plans = thesis_families()
    cfg = filter_config(sc)
    P0 = sc.initial_covariance()
    X, U, mov = (np.stack(parts) for parts in zip(*plans, strict=True))
    K = U.shape[1]
    arrival = np.array([[K, K], [K - 100, K], [K, 900], [K - 1, K - 1]])
    whole = arrival_variance(X, U, mov, arrival, P0, cfg, before=True)
    hist = covariance_history(X, U, mov, P0, cfg)
    assert hist.shape == (4, K + 1, 6, 6)
    np.testing.assert_array_equal(hist[:, 0], np.broadcast_to(P0, (4, 6, 6)))
    assert np.trace(hist[0, K]) > np.trace(P0)
    k = 600
    rest = arrival_variance(
        X[:, k:], U[:, k:], mov[:, k:], arrival - k, hist[:, k], cfg, before=True
    )
    for a, b in zip(whole, rest, strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="P0"):
        arrival_variance(X, U, mov, arrival, hist[:2, k], cfg)


def test_team_with_partial_links_limited_range_beacon_bearing_and_held_vehicles():
    sc = team_scenario()
    cfg = filter_config(sc)
    assert cfg.sensors.beacons and cfg.sensors.dim == 2 + 4 + 3  # ranges, bearings, beacon
    arrival = (250, 220, 180)
    X, U, mov = team_plan(250, arrival)
    P0 = sc.initial_covariance()
    got = arrival_variance(X[None], U[None], mov[None], np.array([arrival]), P0, cfg)
    want = reference(X[None], U[None], mov[None], np.array([arrival]), P0, cfg)
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=0)
    # Not vacuous: the limited link and the beacon rows are each on for part of the plan only,
    # and the held vehicles really hold (constant states after their arrival).
    on = cfg.sensors.usable(X[1:])  # (K, rows)
    part = on.sum(axis=0)
    assert part[0] == len(U)  # (0, 1): no limit
    assert 10 < part[1] < len(U) - 10  # (1, 2) range: 450 m limit
    assert (part[-3:] > 10).all() and (part[-3:] < len(U) - 10).any()  # the beacon
    for i, a in enumerate(arrival):
        assert (X[a:, 3 * i : 3 * i + 3] == X[a, 3 * i : 3 * i + 3]).all()
    # Holding matters: with everyone flagged moving, the held vehicles' variance differs.
    all_moving = arrival_variance(
        X[None], U[None], np.ones_like(mov)[None], np.array([arrival]), P0, cfg
    )
    assert not np.allclose(all_moving[0, 1:], got[0, 1:], rtol=1e-6)


def test_batch_of_different_plans_row_by_row():
    sc, plans = thesis_families()
    cfg = filter_config(sc)
    P0 = np.diag([4.0, 4.0, 1e-4, 9.0, 9.0, 4e-4])  # a nonzero start
    X, U, mov = (np.stack(parts) for parts in zip(*plans, strict=True))
    K = U.shape[1]
    assert not mov[0, -1].any()  # straight arrives early and holds
    arrival = np.array([[K, K], [K - 100, K], [K, 500], [1, K - 1]])
    got = arrival_variance(X, U, mov, arrival, P0, cfg)
    for j in range(len(plans)):
        one = reference(X[j : j + 1], U[j : j + 1], mov[j : j + 1], arrival[j : j + 1], P0, cfg)
        np.testing.assert_allclose(got[j], one[0], rtol=RTOL, atol=0)
    # The rows are different plans, not one rollout repeated (in- and out-of-phase sinusoids
    # tie: mirror images with the same range directions, so only three values differ).
    same = arrival_variance(X, U, mov, np.full_like(arrival, K), P0, cfg)
    assert len({tuple(np.round(row, 6)) for row in same}) == 3


def test_team_batch_with_different_plans_and_arrivals():
    sc = team_scenario()
    cfg = filter_config(sc)
    arrivals = [(200, 200, 200), (200, 150, 120), (90, 200, 160)]
    runs = [team_plan(200, a, phase) for a, phase in zip(arrivals, (0.0, 1.0, 2.5), strict=True)]
    X, U, mov = (np.stack(parts) for parts in zip(*runs, strict=True))
    arr = np.array(arrivals)
    got = arrival_variance(X, U, mov, arr, sc.initial_covariance(), cfg)
    want = reference(X, U, mov, arr, sc.initial_covariance(), cfg)
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=0)


def test_before_is_the_variance_one_step_before_arrival():
    sc = team_scenario()
    cfg = filter_config(sc)
    arrival = (200, 140, 60)
    X, U, mov = team_plan(200, arrival)
    P0 = sc.initial_covariance()
    var = layout.position_var(
        covariance_rollout(X, U, P0, cfg, moving=mov, history=True)
    )  # (K+1, N)
    for arr in (arrival, (0, 1, 200), (1, 0, 2)):
        at, before = arrival_variance(X[None], U[None], mov[None], np.array([arr]), P0, cfg,
                                      before=True)  # fmt: skip
        for i, a in enumerate(arr):
            np.testing.assert_allclose(at[0, i], var[a, i], rtol=RTOL, atol=0)
            np.testing.assert_allclose(before[0, i], var[max(a - 1, 0), i], rtol=RTOL, atol=0)
    # Without ``before`` only the arrival variances come back, the same values.
    alone = arrival_variance(X[None], U[None], mov[None], np.array([arrival]), P0, cfg)
    assert isinstance(alone, np.ndarray) and alone.shape == (1, 3)


# ------------------------------------------------------------------ bad input


def _good():
    sc, plans = thesis_families()
    X, U, mov = (a[None, :n] for a, n in zip(plans[1], (201, 200, 200), strict=True))
    return X, U, mov, np.array([[200, 200]]), sc.initial_covariance(), filter_config(sc)


BAD_SHAPES = {
    "states 2-D": lambda X, U, m, a: (X[0], U, m, a),
    "controls of 3 vehicles": lambda X, U, m, a: (X, np.zeros((1, 200, 6)), m, a),
    "states of 3 vehicles": lambda X, U, m, a: (np.zeros((1, 201, 9)), U, m, a),
    "one state too few": lambda X, U, m, a: (X[:, :-1], U, m, a),
    "batch sizes differ": lambda X, U, m, a: (np.repeat(X, 2, axis=0), U, m, a),
    "moving too short": lambda X, U, m, a: (X, U, m[:, :-1], a),
    "arrival of one vehicle": lambda X, U, m, a: (X, U, m, a[:, :1]),
    "arrival below 0": lambda X, U, m, a: (X, U, m, np.array([[-1, 200]])),
    "arrival beyond K": lambda X, U, m, a: (X, U, m, np.array([[200, 201]])),
}


@pytest.mark.parametrize("case", list(BAD_SHAPES))
def test_bad_shapes_and_arrivals_raise(case):
    X, U, mov, arr, P0, cfg = _good()
    arrival_variance(X, U, mov, arr, P0, cfg)  # the good input passes
    with pytest.raises(ValueError, match="expected"):
        arrival_variance(*BAD_SHAPES[case](X, U, mov, arr), P0, cfg)


def test_non_diagonal_control_cov_raises():
    X, U, mov, arr, P0, cfg = _good()
    Q = cfg.control_cov.copy()
    Q[0, 1] = Q[1, 0] = 1e-4  # correlated speed and turn-rate noise, still SPD
    assert np.linalg.eigvalsh(Q).min() > 0
    with pytest.raises(ValueError, match="expected a diagonal control_cov"):
        arrival_variance(X, U, mov, arr, P0, dataclasses.replace(cfg, control_cov=Q))
