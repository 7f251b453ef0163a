"""Plug-in packages, installed by pip, used through ``plan.py``: a planner, a cost, a sensor.

The package is ``tests/plugins/coopnav_beeline`` (the example of docs/parts.md):
``beeline`` (``coopnav.planners``) and ``rms`` (``coopnav.costs``); and
``tests/plugins/coopnav_shoreline``, a sensor kind (``coopnav.sensors``).
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: The tests that run plan.py in a subprocess (a few seconds each).
plan_py_test = pytest.mark.slow


def plan_py(site: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    return subprocess.run(
        [sys.executable, str(ROOT / "plan.py"), *args],
        env=env, cwd=cwd, capture_output=True, text=True, timeout=600,
    )  # fmt: skip


@plan_py_test
def test_help_lists_the_plugin_planner_and_cost(plugin_site, tmp_path):
    out = plan_py(plugin_site, tmp_path, "--help")
    assert out.returncode == 0, out.stderr
    assert "beeline" in out.stdout and "rms" in out.stdout.split("costs")[-1]


@plan_py_test
def test_plan_py_plans_with_the_plugin_planner_and_its_parameters(plugin_site, tmp_path):
    (tmp_path / "s.toml").write_text("[planners.beeline]\nmargin = 10.0\n")
    out = plan_py(plugin_site, tmp_path, "--scenario", "s.toml", "--planner", "beeline",
                  "--runs", "20", "--no-plots", "--quiet", "--out", "o")  # fmt: skip
    assert out.returncode == 0, out.stderr
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["planner"] == "beeline" and metrics["solved"] and metrics["deadline_met"]
    assert metrics["plan_info"] == {"margin": 10.0}
    trajectory = json.loads((tmp_path / "o" / "trajectory.json").read_text())
    assert trajectory["planner"] == "beeline"
    # a bad key of the plug-in's table is one line, as for a built-in planner
    (tmp_path / "bad.toml").write_text("[planners.beeline]\nmargin = -1.0\n")
    out = plan_py(plugin_site, tmp_path, "--scenario", "bad.toml", "--planner", "beeline",
                  "--runs", "20", "--no-plots", "--quiet", "--out", "o2")  # fmt: skip
    assert out.returncode == 2
    assert out.stderr.strip() == (
        "error: bad.toml: planners.beeline: expected margin ≥ 0 [m], got -1.0"
    )


@plan_py_test
def test_plan_py_plans_with_the_plugin_cost(plugin_site, tmp_path):
    (tmp_path / "s.toml").write_text(
        '[planners.rrt-cost]\nmax_iterations = 15\n[planners.rrt-cost.cost]\nmode = "rms"\n'
    )
    out = plan_py(plugin_site, tmp_path, "--scenario", "s.toml", "--planner", "rrt-cost",
                  "--runs", "20", "--no-plots", "--quiet", "--out", "o")  # fmt: skip
    assert out.returncode == 0, out.stderr
    info = json.loads((tmp_path / "o" / "metrics.json").read_text())["plan_info"]
    rmse = info["predicted_final_rmse"]
    assert info["iterations"] == 15
    assert info["rms_cost"] == pytest.approx(math.sqrt(sum(e * e for e in rmse) / len(rmse)))


def test_docs_show_the_plugin_files_as_they_are():
    # docs/parts.md quotes the two files of this package whole: the example is the tested one.
    doc = (ROOT / "docs" / "parts.md").read_text()
    for name in ("pyproject.toml", "coopnav_beeline.py"):
        text = (Path(__file__).parent / "coopnav_beeline" / name).read_text().rstrip()
        assert f"\n{text}\n```" in doc, name


@plan_py_test
def test_plan_py_measures_with_the_plugin_sensor_kind(sensor_plugin_site, tmp_path):
    # A sensor kind from another package: read from the scenario's measurements,
    # compiled into the same kernels (Monte Carlo and rollout), and held to the
    # conformance suite the built-in kinds pass.
    (tmp_path / "shore.toml").write_text('[sensors]\nmeasurements = ["range", "shoreline"]\n')
    runs = ("--planner", "straight", "--runs", "100", "--no-plots", "--quiet")
    out = plan_py(sensor_plugin_site, tmp_path, "--scenario", "shore.toml", *runs, "--out", "s")
    assert out.returncode == 0, out.stderr
    plain = plan_py(sensor_plugin_site, tmp_path, *runs, "--out", "p")
    assert plain.returncode == 0, plain.stderr
    shore = json.loads((tmp_path / "s" / "metrics.json").read_text())
    thesis = json.loads((tmp_path / "p" / "metrics.json").read_text())
    # an absolute reference across the track: both the prediction and the Monte
    # Carlo error fall (the thesis pair flies along y = 0 and y = 300)
    for key in ("predicted_final_rmse",):
        assert all(a < 0.5 * b for a, b in zip(shore[key], thesis[key], strict=True))
    err = [e["mean"] for e in shore["final_error"]]
    base = [e["mean"] for e in thesis["final_error"]]
    assert all(a < 0.5 * b for a, b in zip(err, base, strict=True))
    check = (
        "from estimation import sensors, testing\n"
        "kind = sensors.sensor_kinds()['shoreline']\n"
        "testing.check_sensor(kind(5.0, (0, 2)), n=3)\n"
        "assert 'shoreline' in sensors.COMPONENTS\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(sensor_plugin_site), str(ROOT)])}
    done = subprocess.run(
        [sys.executable, "-c", check], env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
