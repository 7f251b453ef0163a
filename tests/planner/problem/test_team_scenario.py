"""Teams of N vehicles with links and beacons: scenario, sensor suite, families, figures."""

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from estimation import layout, rollout
from estimation.sensors import BeaconRange, Bearing, Range, SensorSuite
from planner.families import FAMILIES, FamilyParams, make_family
from planner.problem.filtering import filter_config, predicted_covariance, sensor_suite
from planner.problem.scenario import (
    MAX_VEHICLES,
    Beacon,
    Link,
    ScenarioError,
    Vehicle,
    load_scenario,
)
from planner.problem.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[3]
TEAM_BEACON = str(ROOT / "examples" / "scenarios" / "team_beacon.toml")
TEAM_CHAIN = str(ROOT / "examples" / "scenarios" / "team_chain.toml")


def vehicles_toml(n: int, spacing: float = 300.0) -> str:
    """``n`` vehicles abreast on the thesis's 4000 m leg."""
    return "".join(
        f"[[vehicles]]\nstart = [0.0, {spacing * i}, 0.0]\ngoal = [4000.0, {spacing * i}]\n"
        for i in range(n)
    )


def load_text(tmp_path, text: str):
    path = tmp_path / "team.toml"
    path.write_text(text)
    return load_scenario(path), str(path)


def third_vehicle(sc):
    """``sc`` with a third vehicle 300 m beyond vehicle 2 (built as a dataclass)."""
    return dataclasses.replace(
        sc, vehicles=(*sc.vehicles, Vehicle((0.0, 600.0, 0.0), (4000.0, 600.0)))
    )


# ------------------------------------------------------------------ reading


def test_links_and_beacons_read_with_defaults(tmp_path):
    text = (
        "[sensors]\nmax_range = 900.0\n"
        + vehicles_toml(3)
        + "[[links]]\npair = [3, 1]\n"  # 1-based, either order
        + "[[links]]\npair = [2, 3]\nmax_range = 400.0\n"
        + "[[beacons]]\nposition = [2000.0, 1200.0]\nmax_range = 500.0\nsigma_range = 2.0\n"
    )
    sc, _ = load_text(tmp_path, text)
    assert sc.n_vehicles == 3
    assert sc.links == (Link((0, 2), None), Link((1, 2), 400.0))
    assert sc.range_links() == (Link((0, 2), 900.0), Link((1, 2), 400.0))
    assert sc.beacons == (Beacon((2000.0, 1200.0), 500.0, 2.0),)


def test_no_links_means_every_pair_at_the_sensor_range(tmp_path):
    sc, _ = load_text(tmp_path, "[sensors]\nmax_range = 700.0\n" + vehicles_toml(4))
    assert sc.links == ()
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    assert sc.range_links() == tuple(Link(p, 700.0) for p in pairs)


def test_a_team_built_in_code_follows_its_vehicles_and_sensor_range():
    thesis = load_scenario("thesis")
    three = third_vehicle(dataclasses.replace(thesis, sensors=dataclasses.replace(
        thesis.sensors, max_range=650.0)))  # fmt: skip
    assert [k.pair for k in three.range_links()] == [(0, 1), (0, 2), (1, 2)]
    assert {k.max_range for k in three.range_links()} == {650.0}


def test_eight_vehicles_load(tmp_path):
    sc, _ = load_text(tmp_path, "min_separation = 20.0\n" + vehicles_toml(MAX_VEHICLES, 150.0))
    assert sc.n_vehicles == MAX_VEHICLES
    assert len(sc.range_links()) == MAX_VEHICLES * (MAX_VEHICLES - 1) // 2


def test_presets_are_unchanged_two_vehicle_scenarios():
    for name in ("thesis", "thesis-heading"):
        sc = load_scenario(name)
        assert sc.n_vehicles == 2 and sc.links == () and sc.beacons == ()


# ------------------------------------------------------------------ bad input, one line each

BEACON = "[[beacons]]\nposition = [2000.0, 1200.0]\nmax_range = 500.0\nsigma_range = 1.0\n"
BAD = {
    "link-to-missing-vehicle": (
        "[[links]]\npair = [1, 4]\n",
        "links[0].pair",
        r"vehicle 4 does not exist \(the scenario has 3 vehicles\)$",
    ),
    "link-to-vehicle-zero": (
        "[[links]]\npair = [0, 1]\n",
        "links[0].pair",
        r"vehicle 0 does not exist",
    ),
    "duplicate-link": (
        "[[links]]\npair = [1, 2]\n[[links]]\npair = [1, 2]\n",
        "links[1].pair",
        r"vehicles 1 and 2 are already linked by links\[0\]$",
    ),
    "duplicate-link-reversed": (
        "[[links]]\npair = [1, 2]\n[[links]]\npair = [2, 3]\n[[links]]\npair = [2, 1]\n",
        "links[2].pair",
        r"vehicles 1 and 2 are already linked by links\[0\]$",
    ),
    "self-link": (
        "[[links]]\npair = [2, 2]\n",
        "links[0].pair",
        r"expected two different vehicles, got 2 twice$",
    ),
    "link-not-integers": (
        "[[links]]\npair = [1.5, 2]\n",
        "links[0].pair",
        r"expected two vehicle numbers \(1-based\), got \[1\.5, 2\.0\]$",
    ),
    "link-short": ("[[links]]\npair = [1]\n", "links[0].pair", r"expected a list of 2 numbers"),
    "link-missing-pair": ("[[links]]\nmax_range = 3.0\n", "links[0].pair", "missing$"),
    "link-unknown-key": ("[[links]]\npair = [1, 2]\nsigma = 3.0\n", "links[0].sigma", "unknown"),
    "link-range-zero": (
        "[[links]]\npair = [1, 2]\nmax_range = 0.0\n",
        "links[0].max_range",
        r"expected a positive finite number, got 0\.0$",
    ),
    "link-range-negative": (
        "[[links]]\npair = [1, 2]\nmax_range = -5.0\n",
        "links[0].max_range",
        r"expected a positive finite number, got -5\.0$",
    ),
    "link-range-nan": (
        "[[links]]\npair = [1, 2]\nmax_range = nan\n",
        "links[0].max_range",
        r"expected a finite number, got nan$",
    ),
    "beacon-range-zero": (
        BEACON.replace("max_range = 500.0", "max_range = 0.0"),
        "beacons[0].max_range",
        r"expected a positive finite number, got 0\.0$",
    ),
    "beacon-sigma-negative": (
        BEACON.replace("sigma_range = 1.0", "sigma_range = -1.0"),
        "beacons[0].sigma_range",
        r"expected a positive finite number, got -1\.0$",
    ),
    "beacon-position-inf": (
        BEACON.replace("[2000.0, 1200.0]", "[inf, 1200.0]"),
        "beacons[0].position[0]",
        r"expected a finite number, got inf$",
    ),
    "beacon-missing-sigma": (
        BEACON.replace("sigma_range = 1.0\n", ""),
        "beacons[0].sigma_range",
        "missing$",
    ),
    "beacon-in-obstacle": (
        BEACON
        + "[[obstacles]]\npolygon = [[1900, 1100], [2100, 1100], [2100, 1250], [1900, 1250]]\n",
        "beacons[0].position",
        r"\(2000, 1200\) is inside obstacles\[0\]$",
    ),
    "beacon-on-obstacle-boundary": (  # FreeSpace: the boundary belongs to the obstacle
        BEACON + "[[obstacles]]\npolygon = [[2000, 1200], [2100, 1200], [2100, 1250]]\n",
        "beacons[0].position",
        r"\(2000, 1200\) is inside obstacles\[0\]$",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_team_input_names_file_and_key(tmp_path, case):
    tail, key, message = BAD[case]
    # Top-level keys first, then the tables, as TOML wants.
    text = vehicles_toml(3) + tail
    path = tmp_path / "team.toml"
    path.write_text(text)
    with pytest.raises(
        ScenarioError, match=rf"^{re.escape(str(path))}: {re.escape(key)}: {message}"
    ):
        load_scenario(path)


def test_an_empty_links_array_is_an_error(tmp_path):
    path = tmp_path / "team.toml"
    path.write_text("links = []\n" + vehicles_toml(3))
    match = rf"^{re.escape(str(path))}: links: expected at least one \[\[links\]\] table"
    with pytest.raises(ScenarioError, match=match):
        load_scenario(path)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"links": (Link((0, 3)),)}, r"^preset:thesis: links\[0\]\.pair: vehicle 4 does not exist"),
        ({"links": (Link((1, 1)),)}, r"^preset:thesis: links\[0\]\.pair: expected two different"),
        (
            {"links": (Link((0, 1)), Link((1, 0)))},
            r"^preset:thesis: links\[1\]\.pair: vehicles 1 and 2 are already linked by links\[0\]",
        ),
        (
            {"links": (Link((0, 1), -1.0),)},
            r"^preset:thesis: links\[0\]\.max_range: expected a pos",
        ),
        ({"links": (Link(("a", 1)),)}, r"^preset:thesis: links\[0\]\.pair: expected two vehicle"),
        ({"links": ((0, 1),)}, r"^preset:thesis: links\[0\]: expected a Link, got tuple$"),
        (
            {"beacons": ((0.0, 0.0),)},
            r"^preset:thesis: beacons\[0\]: expected a Beacon, got tuple$",
        ),
        (
            {"beacons": (Beacon((0.0, 0.0), 10.0, 0.0),)},
            r"^preset:thesis: beacons\[0\]\.sigma_range: expected a positive finite number",
        ),
        (
            {"beacons": (Beacon((np.nan, 0.0), 10.0, 1.0),)},
            r"^preset:thesis: beacons\[0\]\.position\[0\]: expected a finite number, got nan",
        ),
        (
            {"vehicles": (Vehicle((0.0, 0.0, 0.0), (4000.0, 0.0)),)},
            r"^preset:thesis: vehicles: expected 2 to 8 \[\[vehicles\]\] tables, got 1$",
        ),
        (
            {
                "vehicles": tuple(
                    Vehicle((0.0, 30.0 * i, 0.0), (4000.0, 30.0 * i)) for i in range(9)
                )
            },
            r"^preset:thesis: vehicles: expected 2 to 8 \[\[vehicles\]\] tables, got 9$",
        ),
    ],
)
def test_a_team_built_in_code_is_checked_too(change, match):
    with pytest.raises(ScenarioError, match=match):
        dataclasses.replace(load_scenario("thesis"), **change)


def test_an_initial_covariance_must_cover_the_team():
    sc = dataclasses.replace(load_scenario("thesis"), initial_cov=(1.0,) * 6)
    with pytest.raises(ScenarioError, match=r"^preset:thesis: initial_cov: expected 9 variances"):
        third_vehicle(sc)
    assert third_vehicle(dataclasses.replace(sc, initial_cov=None)).n_vehicles == 3


def test_dropping_a_linked_vehicle_is_caught():
    sc = load_scenario(TEAM_CHAIN)
    with pytest.raises(ScenarioError, match=r"links\[2\]\.pair: vehicle 4 does not exist"):
        dataclasses.replace(sc, vehicles=sc.vehicles[:3])


# ------------------------------------------------------------------ the sensor suite


def test_two_vehicles_keep_todays_suite_and_numbers():
    for name in ("thesis", "thesis-heading"):
        sc = load_scenario(name)
        n, s = sc.noise, sc.sensors
        # What filter_config built before teams: one pair, the suite's max_range.
        today = SensorSuite.from_names(
            s.measurements, n.sigma_range, n.sigma_bearing, max_range=s.max_range
        )
        assert sensor_suite(sc) == today
        traj, _ = make_family("sine-diff", sc)
        P_today = rollout.covariance_rollout(
            traj.states,
            traj.controls,
            sc.initial_covariance(),
            rollout.FilterConfig(sc.dt, n.control_cov(2), today),
            moving=traj.moving(),
            history=True,
        )
        np.testing.assert_allclose(predicted_covariance(traj, sc), P_today, rtol=0, atol=1e-9)


def test_an_explicit_default_link_is_the_same_suite(tmp_path):
    sc, _ = load_text(tmp_path, "[[links]]\npair = [1, 2]\n")
    assert sensor_suite(sc) == sensor_suite(load_scenario("thesis"))


def test_links_and_beacons_become_rows(tmp_path):
    text = (
        '[sensors]\nmeasurements = ["range", "bearing"]\nmax_range = 900.0\n'
        + vehicles_toml(3)
        + "[[links]]\npair = [1, 2]\n[[links]]\npair = [2, 3]\nmax_range = 400.0\n"
        + BEACON
    )
    sc, _ = load_text(tmp_path, text)
    suite = sensor_suite(sc)
    pairs = ((0, 1), (1, 2))
    assert suite.components == (
        Range(sc.noise.sigma_range, pairs, max_range=(900.0, 400.0)),
        Bearing(sc.noise.sigma_bearing, pairs, max_range=(900.0, 400.0)),
        BeaconRange(1.0, (2000.0, 1200.0), (0, 1, 2), max_range=500.0),
    )
    assert suite.dim == 2 + 4 + 3
    cfg = filter_config(sc)
    assert cfg.vehicles == 3 and cfg.control_cov.shape == (6, 6)


def test_team_beacon_straight_never_hears_the_beacon_and_a_detour_does():
    sc = load_scenario(TEAM_BEACON)
    suite = sensor_suite(sc)
    beacon = np.asarray(sc.beacons[0].position)
    rows = np.flatnonzero(suite.kind_rows("beacon range"))
    straight, _ = make_family("straight", sc)
    gap = np.linalg.norm(straight.joint_positions() - beacon, axis=-1)
    assert gap.min() > sc.beacons[0].max_range
    assert not suite.in_range(straight.states)[:, rows].any()
    # One half wave per leg: a bulge towards the beacon that still arrives at the deadline.
    detour, _ = make_family("sine-inphase", sc, FamilyParams((8000.0,) * 3))
    assert detour.violations(sc) == [] and detour.deadline_met(sc)
    gap = np.linalg.norm(detour.joint_positions() - beacon, axis=-1)
    assert gap.min() <= sc.beacons[0].max_range
    assert suite.in_range(detour.states)[:, rows].any()
    # ... and hearing it makes the predicted final error smaller.
    final = [
        layout.position_rmse(predicted_covariance(t, sc)[max(t.arrival_step)])
        for t in (straight, detour)
    ]
    assert (final[1] < final[0]).all()


# ------------------------------------------------------------------ families for N


@pytest.mark.parametrize("name", FAMILIES)
def test_a_third_vehicle_leaves_the_pairs_paths_unchanged(name):
    thesis = load_scenario("thesis")
    pair, info2 = make_family(name, thesis)
    team, info3 = make_family(name, third_vehicle(thesis))
    assert team.states.shape[1] == 9 and team.controls.shape[1] == 6
    assert len(team.arrival_step) == 3
    K = pair.steps
    np.testing.assert_array_equal(team.states[: K + 1, :6], pair.states)
    np.testing.assert_array_equal(team.controls[:K, :4], pair.controls)
    assert team.arrival_step[:2] == pair.arrival_step
    if info2:
        assert info3["wavelengths"][:2] == info2["wavelengths"]


def test_sinusoid_defaults_and_phases_for_three_vehicles():
    sc = third_vehicle(load_scenario("thesis"))
    _, diff = make_family("sine-diff", sc)
    assert diff["wavelengths"] == [615.38, 666.67, 615.38]
    _, inph = make_family("sine-inphase", sc)
    assert inph["wavelengths"] == [615.38] * 3
    out, _ = make_family("sine-outphase", sc)
    y = layout.positions(out.states)[:, :, 1] - np.array([0.0, 300.0, 600.0])
    np.testing.assert_allclose(y[:, 1], -y[:, 0], atol=1e-9)  # vehicle 2 shifted by π
    np.testing.assert_allclose(y[:, 2], y[:, 0], atol=1e-9)  # vehicle 3 in phase with 1


def test_a_wavelength_list_of_the_wrong_length_is_an_error():
    sc = third_vehicle(load_scenario("thesis"))
    sc = dataclasses.replace(sc, planners={"sine-diff": {"wavelengths": [615.38, 666.67]}})
    match = (
        r"^preset:thesis: planners\.sine-diff\.wavelengths: expected 3 wavelengths \[m\], one "
        r"per vehicle, got 2: \[615\.38, 666\.67\]$"
    )
    with pytest.raises(ScenarioError, match=match):
        make_family("sine-diff", sc)


@pytest.mark.parametrize("name", FAMILIES)
def test_every_sample_of_a_four_vehicle_family_plan_is_valid(name):
    sc = load_scenario(TEAM_CHAIN)
    traj, _ = make_family(name, sc)
    assert traj.violations(sc) == [] and traj.deadline_met(sc)
    # Sample by sample: each joint position inside the free space, every pair apart.
    from planner.problem.geometry import FreeSpace

    assert FreeSpace(sc).valid(traj.joint_positions()).all()
    goals = np.linalg.norm(
        traj.joint_positions()[list(traj.arrival_step), range(4)] - sc.goals, axis=-1
    )
    assert (goals <= sc.goal_tolerance).all()


def test_trajectory_json_round_trip_for_three_vehicles(tmp_path):
    traj, _ = make_family("straight", load_scenario(TEAM_BEACON))
    traj.save(tmp_path / "t.json")
    back = Trajectory.load(tmp_path / "t.json")
    assert back.states.shape == (traj.steps + 1, 9) and back.controls.shape == (traj.steps, 6)
    assert back.arrival_step == traj.arrival_step and len(back.arrival_step) == 3


# ------------------------------------------------------------------ figures


def test_figures_draw_each_vehicle_in_its_own_colour_and_the_beacons():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from planner.app import figures

    assert len(set(figures.COLORS)) == MAX_VEHICLES
    sc = load_scenario(TEAM_BEACON)
    traj, _ = make_family("straight", sc)
    fig, ax = plt.subplots()
    try:
        artists = figures.plot_scene(sc, ax)
        lines = figures.plot_paths(traj.states, traj.states, ax)
        circles = [a for a in artists if isinstance(a, matplotlib.patches.Circle)]
        assert len(circles) == 1 and circles[0].get_radius() == sc.beacons[0].max_range
        colours = {matplotlib.colors.to_hex(line.get_color()) for line in lines}
        assert colours == {matplotlib.colors.to_hex(figures.color(i)) for i in range(3)}
        assert len(colours) == 3
    finally:
        plt.close(fig)


@pytest.mark.slow
def test_a_three_vehicle_beacon_plan_evaluates_and_draws(tmp_path):
    from planner.app.figures import save_figures
    from planner.evaluation.montecarlo import evaluate

    sc = load_scenario(TEAM_BEACON)
    traj, _ = make_family("sine-inphase", sc, FamilyParams((8000.0,) * 3))
    ev = evaluate(traj, sc, runs=20, seed=3)
    m = ev.metrics
    assert len(m["final_error"]) == len(m["predicted_final_rmse"]) == 3
    assert len(m["dead_reckoning_final_error"]) == len(m["anees"]["vehicles"]) == 3
    # Ranges and the beacon fused: every vehicle ends better than by dead reckoning.
    for i in range(3):
        assert m["final_error"][i]["rmse"] < m["dead_reckoning_final_error"][i]["rmse"]
    written = save_figures(tmp_path, ev, traj, sc, {})
    assert {p.name for p in written} >= {"paths.png", "errors.png", "final_error_hist.png"}
    assert all(p.stat().st_size > 0 for p in written)


def test_explicit_links_are_drawn_between_the_starts():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from planner.app import figures

    sc = load_scenario(TEAM_CHAIN)
    fig, ax = plt.subplots()
    try:
        lines = figures.plot_links(sc, ax)
        ends = [np.asarray(line.get_xydata()) for line in lines]
        starts = np.array([v.start[:2] for v in sc.vehicles])
        assert len(ends) == len(sc.links) == 3
        for link, xy in zip(sc.links, ends, strict=True):
            np.testing.assert_array_equal(xy, starts[list(link.pair)])
        assert figures.plot_links(load_scenario("thesis"), ax) == []  # every pair: not drawn
    finally:
        plt.close(fig)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[noise]\nsigma_range = 1e200\n", "noise.sigma_range"),
        ("[noise]\nsigma_speed = 1e-170\n", "noise.sigma_speed"),
        (
            "[[beacons]]\nposition = [0.0, -500.0]\nmax_range = 100.0\nsigma_range = 1e-300\n",
            r"beacons\[0\].sigma_range",
        ),
    ],
)
def test_a_sigma_whose_square_is_not_a_float64_names_its_key(tmp_path, text, key):
    # Before: 1e200 passed the reader and ended in a ValueError traceback from the
    # sensor suite; 1e-170 squared to a zero variance silently.
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=rf"s.toml: {key}: expected sigma whose square"):
        load_scenario(path)
