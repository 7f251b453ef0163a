"""plan.py end to end: output contract, determinism, and one-line errors with exit codes."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from planner.app.cli import main

ROOT = Path(__file__).resolve().parents[1]
METRICS_KEYS = {
    "planner", "scenario", "seed", "runs", "solved", "planning_time_s", "arrival_time_s",
    "deadline_met", "final_error", "predicted_final_rmse", "dead_reckoning_final_error", "anees",
}  # fmt: skip
STAT_KEYS = {"mean", "var", "rmse", "p50", "p95"}


def run(tmp_path, *extra, name="out"):
    out = tmp_path / name
    code = main(["--runs", "20", "--out", str(out), "--no-plots", "--quiet", *extra])
    return code, out


def test_outputs_follow_the_contract(tmp_path):
    code, out = run(tmp_path, "--planner", "sine-diff")
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert METRICS_KEYS <= set(m)
    assert m["planner"] == "sine-diff" and m["scenario"] == "thesis" and m["runs"] == 20
    for key in ("final_error", "dead_reckoning_final_error"):
        assert len(m[key]) == 2 and all(set(v) == STAT_KEYS for v in m[key])
    assert set(m["anees"]) == {"full", "vehicles", "bounds95"}
    lo, hi = m["anees"]["bounds95"]["full"]
    assert 0 < lo < 6 < hi
    t = json.loads((out / "trajectory.json").read_text())
    assert {"dt", "t", "states", "controls", "arrival_step", "planner"} <= set(t)
    assert len(t["states"]) == len(t["t"]) == len(t["controls"]) + 1
    assert t["arrival_step"] == [1400, 1400] and m["deadline_met"] is True


def _stable(path):
    m = json.loads((path / "metrics.json").read_text())
    m.pop("planning_time_s")
    return m


def test_same_seed_same_metrics_different_seed_different_draws(tmp_path):
    assert run(tmp_path, "--planner", "straight", "--seed", "3", name="a")[0] == 0
    assert run(tmp_path, "--planner", "straight", "--seed", "3", name="b")[0] == 0
    assert run(tmp_path, "--planner", "straight", "--seed", "4", name="c")[0] == 0
    a, b, c = (_stable(tmp_path / n) for n in "abc")
    assert a == b
    assert a["final_error"] != c["final_error"]


def test_figures_are_written(tmp_path):
    out = tmp_path / "fig"
    assert main(["--planner", "straight", "--runs", "5", "--out", str(out), "--quiet"]) == 0
    for name in ("paths.png", "paths_3d.png", "errors.png", "final_error_hist.png"):
        assert (out / name).stat().st_size > 1000


BAD_TOML = {
    "unknown key": ("speeed = 3.0\n", r"bad\.toml: speeed: unknown key"),
    "nan": ("dt = nan\n", r"bad\.toml: dt: expected a finite number"),
    "syntax": ("dt = = 1\n", r"bad\.toml: invalid TOML"),
    "start in obstacle": (
        "[[obstacles]]\npolygon = [[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]]\n",
        r"bad\.toml: vehicles\[0\]\.start: \(0, 0\) is inside obstacles\[0\]",
    ),
    "goal outside": (
        "[[vehicles]]\nstart = [0.0, 0.0, 0.0]\ngoal = [9000.0, 0.0]\n"
        "[[vehicles]]\nstart = [0.0, 300.0, 0.0]\ngoal = [4000.0, 300.0]\n",
        r"bad\.toml: vehicles\[0\]\.goal: \(9000, 0\) is outside the workspace",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_TOML))
def test_bad_scenario_is_one_line_exit_2_nothing_written(tmp_path, capsys, case):
    text, match = BAD_TOML[case]
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    code, out = run(tmp_path, "--scenario", str(bad), "--planner", "straight")
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert __import__("re").search(match, err), err
    assert not out.exists()


def test_planner_error_is_exit_2(tmp_path, capsys):
    sc = tmp_path / "tight.toml"
    sc.write_text("max_turn_rate = 0.1\n")
    code, out = run(tmp_path, "--scenario", str(sc), "--planner", "sine-diff")
    err = capsys.readouterr().err.strip()
    assert code == 2 and "above max_turn_rate 0.1" in err and not out.exists()


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--runs", "0"], "--runs: expected a positive integer"),
        (["--runs", "x"], "--runs: expected a positive integer"),
        (["--seed", "-1"], "--seed: expected a positive integer"),
        (["--planner", "nope"], "--planner: invalid choice: 'nope'"),
        (["--scenario", "missing.toml"], "missing.toml: no such scenario file or preset"),
        (["--time-limit", "nan"], "--time-limit: expected a positive number"),
    ],
)
def test_bad_arguments(tmp_path, capsys, args, match):
    try:
        code = main([*args, "--out", str(tmp_path / "o"), "--quiet"])
    except SystemExit as exc:  # argparse errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_plan_py_entry_point_exit_code_and_single_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[noise]\nsigma_range = -1.0\n")
    cmd = [sys.executable, str(ROOT / "plan.py"), "--scenario", str(bad), "--out", "o"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"error: {bad}: noise.sigma_range: expected a positive finite number, got -1.0"
    ]
    assert proc.stdout == "" and not (tmp_path / "o").exists()
