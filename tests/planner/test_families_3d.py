"""The families for airplanes and mixed teams: a flown plan keeps its limits at every sample."""

from pathlib import Path

import numpy as np
import pytest

from planner.families import VerticalParams, make_family
from planner.problem.geometry import FreeSpace
from planner.problem.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = {
    name: load_scenario(ROOT / "examples" / "scenarios" / f"{name}.toml")
    for name in ("air_pair", "air_ground")
}


@pytest.mark.parametrize("scenario", list(SCENARIOS))
@pytest.mark.parametrize("family", ["straight", "sine-outphase", "sine-diff"])
@pytest.mark.parametrize("vertical", [None, 40.0], ids=["level", "vertical-sine"])
def test_every_sample_keeps_turn_climb_separation_and_band(scenario, family, vertical):
    s = SCENARIOS[scenario]
    vp = None if vertical is None else VerticalParams((vertical,) * s.n_vehicles)
    traj, _ = make_family(family, s, vertical=vp)
    assert traj.violations(s) == [] and traj.goal_misses(s) == []
    team, U = s.team, traj.controls
    for i in range(s.n_vehicles):
        c = int(team.control_offsets[i])
        assert np.abs(U[:, c + 1]).max() <= s.max_turn_rate * (1 + 1e-6)
        if team.has_altitude(i):
            climb = np.abs(U[:, c + 2])
            assert (climb <= U[:, c] * np.sin(s.max_pitch) + 1e-9).all()
            z = traj.positions(i)[:, 2]
            lo, hi = s.altitude_range
            assert lo <= z.min() and z.max() <= hi
            goal_z = s.vehicles[i].goal[2]  # a whole number of vertical waves: ends at its height
            assert z[traj.arrival_step[i]] == pytest.approx(goal_z, abs=1e-6)
            if vertical is not None:  # it does weave: up and down by about A_z
                detrended = z - np.linspace(z[0], z[traj.arrival_step[i]], len(z))
                assert np.ptp(detrended[: traj.arrival_step[i]]) > 1.5 * vertical
    sep = FreeSpace(s).separations(traj.joint_positions())
    assert sep.min() >= s.min_separation


def test_a_vertical_sine_beyond_the_pitch_limit_is_named():
    s = SCENARIOS["air_pair"]
    traj, _ = make_family("straight", s, vertical=VerticalParams((200.0, 0.0)))
    assert any("vehicle 1 climb rate" in p for p in traj.violations(s))


def test_bad_vertical_params_are_refused():
    with pytest.raises(ValueError, match="expected vertical_amplitudes ≥ 0"):
        VerticalParams((-1.0, 2.0))
    with pytest.raises(ValueError, match="expected vertical_wavelengths ≥ 1e-09"):
        VerticalParams((), (0.0, 100.0))
