"""plan.py on a team with airplanes: families, the default pipeline, figures; the rest refuses."""

import json
from pathlib import Path

import pytest

from planner.app.cli import main
from planner.problem.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[3]
AIR_GROUND = str(ROOT / "examples" / "scenarios" / "air_ground.toml")


def test_a_family_plans_and_evaluates_a_mixed_team(tmp_path):
    out = tmp_path / "out"
    args = ["--scenario", AIR_GROUND, "--planner", "straight", "--runs", "20", "--no-plots"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["solved"] and len(m["final_error"]) == 3 and m["anees"]["dof"]["full"] == 11.0
    traj = Trajectory.load(out / "trajectory.json")
    assert traj.team.state_dim == 11 and traj.positions(0).shape[1] == 3


def test_the_default_pipeline_refines_and_draws_a_mixed_team(tmp_path):
    out = tmp_path / "out"
    args = ["--scenario", AIR_GROUND, "--time-limit", "2", "--runs", "20", "--seed", "3"]
    assert main([*args, "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    # which plan wins a 2 s budget depends on the machine's load; that the refined
    # pipeline's plans keep every limit is tests/planner/refine/test_refine_3d.py
    assert m["solved"] and len(m["final_error"]) == 3
    names = {p.name for p in out.glob("*.png")}
    assert {"paths.png", "paths_3d.png", "paths_xt.png", "errors.png"} <= names
    assert "final_error_hist.png" in names


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--planner", "straight", "--animation"], r"the animation \(--animation\) is planar"),
    ],
)
def test_the_planar_parts_refuse_airplanes_in_one_line(tmp_path, capsys, extra, match):
    import re

    code = main(["--scenario", AIR_GROUND, *extra, "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]) and err[0].startswith("error: ")
    assert not (tmp_path / "o").exists()
