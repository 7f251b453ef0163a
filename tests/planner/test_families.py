"""The thesis's hand-designed families: deadline, turn-rate limit, geometry, bad parameters."""

import dataclasses
import math
import re

import numpy as np
import pytest

from planner import registry
from planner.app.scripts import no_plan_message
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


@pytest.mark.parametrize("name", FAMILIES)
def test_a_family_past_its_time_limit_has_no_plan_and_says_why(thesis, name, fake_clock):
    fake_clock.tick = 1.0  # each reading of the clock is a second after the last
    result = registry.get(name)(thesis, seed=1, time_limit=0.5)
    assert not result.solved and result.trajectory is None
    assert "the time limit came" in result.info["reason"]
    assert f"{name} found no plan: the time limit came" in no_plan_message(name, result, 0.5)
    fake_clock.tick = 0.0  # the same call on a clock that stands still: the plan
    assert registry.get(name)(thesis, seed=1, time_limit=0.5).solved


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
    # issue 11, item 9: the message named neither the file nor the key to change
    tight = dataclasses.replace(thesis, max_turn_rate=0.1)
    match = (
        r"^preset:thesis: planners\.sine-diff\.wavelengths\[0\]: sine-diff: vehicle 1: a sinusoid "
        r"of wavelength 615\.38 m needs amplitude .* peak turn rate .* above max_turn_rate 0\.1"
    )
    with pytest.raises(PlanningError, match=match):
        make_family("sine-diff", tight)


@pytest.mark.parametrize("name", FAMILIES)
def test_start_on_the_goal_names_file_and_key(thesis, name):
    # issue 11, item 9: "vehicle 1: start and goal coincide" named no file or key
    sc = dataclasses.replace(
        thesis, vehicles=(Vehicle((4000.0, 0.0, 0.0), (4000.0, 0.0)), thesis.vehicles[1])
    )
    match = rf"^preset:thesis: vehicles\[0\]\.goal: {name}: vehicle 1: start and goal coincide"
    with pytest.raises(PlanningError, match=match):
        make_family(name, sc)


def test_a_family_through_an_obstacle_names_file_and_key():
    # issue 11, item 9: "straight: vehicle 1 enters obstacle 0 at step 667" named no file or key
    path = "examples/scenarios/obstacles.toml"
    sc = load_scenario(path)
    step = math.ceil(1200.0 / 3.0 - 1e-9)  # 3 m a step; the obstacle's left edge at x = 1200 m
    match = (
        rf"^{re.escape(path)}: obstacles\[0\]: straight: vehicle 1 enters obstacle 0 at step "
        rf"{step}; vehicle 2 enters obstacle 1 at step "
    )
    with pytest.raises(PlanningError, match=match):
        registry.get("straight")(sc, seed=1, time_limit=1.0)


@pytest.mark.parametrize("name", FAMILIES)
def test_deadline_no_path_can_meet_is_an_error_before_sampling(thesis, name):
    # issue 11, item 7: straight at speed 0.01 sampled 4e6 steps for 154 s, then said
    # "no plan found"; the straight line minus the goal disk already tells.
    slow = dataclasses.replace(thesis, speed=0.01)
    need = (4000.0 - thesis.goal_tolerance) / 0.01
    match = (
        rf"^preset:thesis: horizon: vehicle 1 needs at least .* = {re.escape(f'{need:.4g}')} s "
        r"to reach its goal "
        r"disk, more than the horizon 140 s$"
    )
    with pytest.raises(ScenarioError, match=match):
        make_family(name, slow)


def test_deadline_shorter_than_the_line_is_an_error(thesis):
    # Within reach of the goal disk (3950 m in 132 s) but shorter than the sinusoid's line.
    short = dataclasses.replace(thesis, horizon=132.0)
    with pytest.raises(
        PlanningError,
        match=r"^preset:thesis: horizon: sine-inphase: vehicle 1: the deadline allows 3960 m",
    ):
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
            r"^preset:thesis: planners\.sine-diff: expected 2 to 8 wavelengths \[m\], one per "
            r"vehicle, got \[600\.0\]$",
        ),
        (
            {"wavelengths": [600.0, 600.0, 600.0]},
            r"^preset:thesis: planners\.sine-diff\.wavelengths: expected 2 wavelengths \[m\], "
            r"one per vehicle, got 3: \[600\.0, 600\.0, 600\.0\]$",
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
    # Two vehicles: the thesis's defaults, as before the lists took one value per vehicle.
    assert SineDiffParams().for_team(2) == (615.38, 666.67)
    assert FamilyParams().for_team(2) == (615.38, 615.38)
    sc = dataclasses.replace(thesis, planners={"sine-inphase": {"wavelengths": [600, 700]}})
    assert registry.entry("sine-inphase").read_params(sc) == FamilyParams((600.0, 700.0))
    given, _ = make_family("sine-inphase", thesis, FamilyParams((600.0, 700.0)))
    read, _ = make_family("sine-inphase", sc)
    np.testing.assert_array_equal(given.states, read.states)


def test_straight_needs_heading_at_goal(thesis):
    v1 = Vehicle((0.0, 0.0, 0.3), (4000.0, 0.0))
    sc = dataclasses.replace(thesis, vehicles=(v1, thesis.vehicles[1]))
    match = (
        r"^preset:thesis: vehicles\[0\]\.start: straight: vehicle 1 starts with heading 0\.3 rad"
    )
    with pytest.raises(PlanningError, match=match):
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


# --------------------------------------------------------------------------- given amplitudes


def _with(thesis, name, **table):
    return dataclasses.replace(thesis, planners={name: table})


def test_given_amplitudes_are_flown_exactly(thesis):
    # thesis Table 4.1, different wavelengths: the listed amplitudes, flown at speed
    wl, amps = [615.38, 666.67], [40.6, 44.65]
    sc = _with(thesis, "sine-diff", wavelengths=wl, amplitudes=amps)
    traj, info = make_family("sine-diff", sc)
    assert info["amplitudes"] == amps
    assert traj.violations(sc) == []
    for i, (lam, A) in enumerate(zip(wl, amps, strict=True)):
        p = traj.positions(i)[: traj.arrival_step[i] + 1]
        y0 = thesis.vehicles[i].start[1]
        np.testing.assert_allclose(p[:, 1] - y0, A * np.sin(2 * math.pi * p[:, 0] / lam), atol=1e-5)
        assert np.abs(p[:, 1] - y0).max() == pytest.approx(A, rel=1e-4)
        # arrives when the arc is flown: L(A) / speed, rounded up to a step
        arc = sine_arc_length(A, lam, 4000.0)
        assert traj.arrival_step[i] == math.ceil(arc / (thesis.speed * thesis.dt) - 1e-9)
        flown = np.hypot(*np.diff(p, axis=0).T).sum()
        assert flown == pytest.approx(arc, rel=1e-5)  # chords of 3 m: 3e-6 short of the arc


@pytest.mark.parametrize("name", FAMILIES[1:])
def test_given_the_solved_amplitudes_the_trajectory_is_todays(thesis, name):
    # Without amplitudes each A is solved for the deadline, as before; flying those
    # same amplitudes as given gives the same trajectory to round-off.
    solved, info = make_family(name, thesis)
    assert set(info) == {"wavelengths", "amplitudes"}
    assert all(abs(a - thesis.horizon_steps) <= 1 for a in solved.arrival_step)
    given, _ = make_family(name, _with(thesis, name, amplitudes=info["amplitudes"]))
    assert given.arrival_step == solved.arrival_step
    np.testing.assert_allclose(given.states, solved.states, atol=1e-6)


def test_given_amplitudes_may_arrive_late_and_the_planner_says_by_how_much(thesis):
    sc = _with(thesis, "sine-inphase", wavelengths=[2000.0, 2000.0], amplitudes=[200.0, 200.0])
    traj, _ = make_family("sine-inphase", sc)  # built as flown, not refused
    late = max(traj.arrival_time)
    assert late > thesis.horizon + 1.0
    result = registry.get("sine-inphase")(sc, seed=1, time_limit=1.0)
    assert not result.solved and result.trajectory is not None
    assert result.info["violations"] == [
        f"arrives at {late:.1f} s, {late - thesis.horizon:.1f} s after the 140 s horizon"
    ]


@pytest.mark.parametrize(
    ("amplitudes", "match"),
    [
        (
            [40.0],
            r"^preset:thesis: planners\.sine-diff: expected 2 to 8 amplitudes \[m\], one per "
            r"vehicle, got \[40\.0\]$",
        ),
        (
            [40.0, 40.0, 40.0],
            r"^preset:thesis: planners\.sine-diff\.amplitudes: expected 2 amplitudes \[m\], one "
            r"per vehicle, got 3: \[40\.0, 40\.0, 40\.0\]$",
        ),
        ([40.0, 0.0], r"^preset:thesis: planners\.sine-diff: expected positive amplitudes \[m\]"),
        ([-1.0, 40.0], r"^preset:thesis: planners\.sine-diff: expected positive amplitudes \[m\]"),
        (["a", 40.0], r"^preset:thesis: planners\.sine-diff\.amplitudes\[0\]: expected a number"),
        (40.0, r"^preset:thesis: planners\.sine-diff\.amplitudes: expected a list of numbers"),
    ],
)
def test_bad_amplitudes_name_the_key(thesis, amplitudes, match):
    sc = _with(thesis, "sine-diff", amplitudes=amplitudes)
    with pytest.raises(ScenarioError, match=match):
        make_family("sine-diff", sc)


def test_an_amplitude_beyond_the_turn_rate_or_the_step_limit_names_its_key(thesis):
    steep = _with(thesis, "sine-inphase", amplitudes=[41.2, 100.0])
    match = (
        r"^preset:thesis: planners\.sine-inphase\.amplitudes\[1\]: sine-inphase: vehicle 2: .* "
        r"amplitude 100 m and a peak turn rate of .* above max_turn_rate 0\.15 rad/s; use a "
        r"smaller amplitude"
    )
    with pytest.raises(PlanningError, match=match):
        make_family("sine-inphase", steep)
    huge = _with(thesis, "sine-inphase", amplitudes=[1e6, 1e6])  # a 2.5e7 m arc
    with pytest.raises(
        PlanningError,
        match=r"^preset:thesis: planners\.sine-inphase\.amplitudes\[0\]: .* more than 100000$",
    ):
        make_family("sine-inphase", huge)
    with pytest.raises(ValueError, match=r"expected positive amplitudes"):
        FamilyParams(amplitudes=(40.0, math.inf))
