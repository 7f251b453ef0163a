"""The observability report on airplanes: Lie ranks in 3-D with and without the altimeter."""

from pathlib import Path

from planner.app.observability_report import team_summary
from planner.families import make_family
from planner.problem.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[3]


def test_the_air_pair_report_has_the_3d_ranks_with_and_without_the_altimeter():
    s = load_scenario(ROOT / "examples" / "scenarios" / "air_pair.toml")
    team = team_summary(s, {"straight": make_family("straight", s)[0]})
    assert team["state_dim"] == 8
    # range only: horizontal translations, the yaw rotation and the common height
    assert team["rank_at_start"] == team["predicted_rank"] == 4
    assert team["rank_at_start_with_altimeter"] == team["predicted_rank_with_altimeter"] == 5
    straight = team["families"]["straight"]
    assert straight["lie_rank_min"] == straight["lie_rank_max"] == 4
    assert "gramian_rank" not in straight  # the position Gramian is planar so far
