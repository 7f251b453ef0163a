"""The thesis's hand-designed families: deadline, turn-rate limit, geometry, bad parameters."""

import dataclasses
import math

import numpy as np
import pytest

from planner import registry
from planner.families import (
    FAMILIES,
    FamilyParams,
    SineDiffParams,
    make_family,
    sine_arc_length,
    solve_amplitude,
)
from planner.problem.scenario import ScenarioError, Vehicle, load_scenario
from planner.registry import PlanningError


@pytest.fixture(scope="module")
def thesis():
    return load_scenario("thesis")


@pytest.mark.parametrize("name", FAMILIES)
def test_family_reaches_goals_by_deadline_within_limits(thesis, name):
    traj, _ = make_family(name, thesis)
    assert traj.violations(thesis) == []
    assert traj.deadline_met(thesis)
    goals = thesis.goals
    for i, a in enumerate(traj.arrival_step):
        end = traj.positions(i)[a]
        assert np.linalg.norm(end - goals[i]) <= thesis.goal_tolerance
    assert np.abs(traj.controls[:, [1, 3]]).max() <= thesis.max_turn_rate * (1 + 1e-9)


def test_straight_arrives_exactly_at_the_goals_when_the_line_is_flown(thesis):
    traj, _ = make_family("straight", thesis)
    # flies the 4000 m line at 30 m/s: arrives after ceil(4000 / 3) steps, exactly at the goal
    assert traj.arrival_step == (math.ceil(4000 / 3.0),) * 2
    np.testing.assert_allclose(traj.states[-1, [0, 1, 3, 4]], thesis.goals.ravel(), atol=1e-9)


@pytest.mark.parametrize("name", FAMILIES[1:])
def test_sinusoids_arrive_at_the_deadline(thesis, name):
    traj, _ = make_family(name, thesis)
    # the amplitude is solved so that both arrive at the deadline, within one step
    assert all(abs(a - thesis.horizon_steps) <= 1 for a in traj.arrival_step)


@pytest.mark.parametrize("name", FAMILIES[1:])
def test_sinusoid_arc_length_is_speed_times_horizon(thesis, name):
    traj, info = make_family(name, thesis)
    for i in range(2):
        p = traj.positions(i)[: traj.arrival_step[i] + 1]
        flown = np.hypot(*np.diff(p, axis=0).T).sum()
        assert flown == pytest.approx(thesis.speed * thesis.horizon, rel=1e-4)
    assert all(a > 0 for a in info["amplitudes"])


def test_phases_and_wavelengths_are_what_the_names_say(thesis):
    inph, _ = make_family("sine-inphase", thesis)
    outph, _ = make_family("sine-outphase", thesis)
    diff, info = make_family("sine-diff", thesis)
    np.testing.assert_allclose(inph.states[:, 4] - 300.0, inph.states[:, 1], atol=1e-9)
    np.testing.assert_allclose(outph.states[:, 4] - 300.0, -outph.states[:, 1], atol=1e-9)
    assert info["wavelengths"] == [615.38, 666.67]
    assert info["amplitudes"][1] > info["amplitudes"][0]  # longer wave, larger amplitude


def test_solve_amplitude_inverts_arc_length():
    A = solve_amplitude(500.0, 3000.0, 3300.0)
    assert sine_arc_length(A, 500.0, 3000.0) == pytest.approx(3300.0, rel=1e-9)
    assert solve_amplitude(500.0, 3000.0, 3000.0) == 0.0


def test_turn_rate_limit_is_an_error(thesis):
    tight = dataclasses.replace(thesis, max_turn_rate=0.1)
    with pytest.raises(PlanningError, match=r"peak turn rate .* above max_turn_rate 0\.1"):
        make_family("sine-diff", tight)


def test_deadline_shorter_than_the_line_is_an_error(thesis):
    short = dataclasses.replace(thesis, horizon=120.0)
    with pytest.raises(PlanningError, match="deadline allows 3600 m"):
        make_family("sine-inphase", short)


def test_wavelength_that_misses_the_goal_is_an_error(thesis):
    sc = dataclasses.replace(
        thesis, goal_tolerance=10.0, planners={"sine-inphase": {"wavelengths": [700.0, 700.0]}}
    )
    with pytest.raises(PlanningError, match=r"ends .* m from its goal"):
        make_family("sine-inphase", sc)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"wavelength": [600.0, 600.0]}, r"planners\.sine-diff\.wavelength: unknown key"),
        (
            {"wavelengths": [600.0]},
            r"planners\.sine-diff\.wavelengths: expected a list of 2 numbers",
        ),
        ({"wavelengths": [600.0, -1.0]}, r"planners\.sine-diff: expected positive wavelengths"),
        (
            {"wavelengths": ["a", 600.0]},
            r"planners\.sine-diff\.wavelengths\[0\]: expected a number",
        ),
    ],
)
def test_bad_family_parameters_name_the_key(thesis, params, match):
    sc = dataclasses.replace(thesis, planners={"sine-diff": params})
    with pytest.raises(ScenarioError, match=match):
        make_family("sine-diff", sc)


def test_straight_takes_no_parameters(thesis):
    sc = dataclasses.replace(thesis, planners={"straight": {"bogus": 1}})
    with pytest.raises(
        ScenarioError, match=r"planners\.straight\.bogus: unknown key \(allowed: none\)"
    ):
        make_family("straight", sc)


def test_family_parameters_are_registered(thesis):
    assert registry.entry("straight").params is None
    assert registry.entry("sine-diff").params is SineDiffParams
    assert registry.entry("sine-inphase").params is FamilyParams
    assert SineDiffParams().wavelengths == (615.38, 666.67)
    assert FamilyParams().wavelengths == (615.38, 615.38)
    sc = dataclasses.replace(thesis, planners={"sine-inphase": {"wavelengths": [600, 700]}})
    assert registry.entry("sine-inphase").read_params(sc) == FamilyParams((600.0, 700.0))
    given, _ = make_family("sine-inphase", thesis, FamilyParams((600.0, 700.0)))
    read, _ = make_family("sine-inphase", sc)
    np.testing.assert_array_equal(given.states, read.states)


def test_straight_needs_heading_at_goal(thesis):
    v1 = Vehicle((0.0, 0.0, 0.3), (4000.0, 0.0))
    sc = dataclasses.replace(thesis, vehicles=(v1, thesis.vehicles[1]))
    with pytest.raises(PlanningError, match="vehicle 1 starts with heading 0.3 rad"):
        make_family("straight", sc)


def test_thesis_heading_straight_points_vehicle_two_at_its_goal():
    sc = load_scenario("thesis-heading")
    traj, _ = make_family("straight", sc)
    assert traj.violations(sc) == []
    np.testing.assert_allclose(traj.states[traj.arrival_step[1], 3:5], [4000.0, 300.0], atol=1e-9)
    assert traj.states[0, 5] == pytest.approx(math.atan2(25.0, 4000.0))


def test_unknown_family():
    with pytest.raises(PlanningError, match="unknown family 'zigzag'"):
        make_family("zigzag", load_scenario("thesis"))
