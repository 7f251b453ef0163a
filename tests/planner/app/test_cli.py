"""plan.py end to end: output contract, determinism, and one-line errors with exit codes."""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from planner import registry
from planner.app.cli import main
from planner.families import straight_positions
from planner.problem.trajectory import Trajectory
from planner.registry import Entry, PlanResult, checked_result

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[3]


def _contract_keys() -> set[str]:
    """The top-level keys of metrics.json that the output contract lists (docs/outputs.md)."""
    page = (ROOT / "docs" / "outputs.md").read_text(encoding="utf-8")
    table = page.split("## `metrics.json`")[1].split("\n## ")[0]
    rows = [line.split("|")[1] for line in table.splitlines() if line.startswith("| `")]
    return {key for cell in rows for key in re.findall(r"`([a-z0-9_]+)`", cell)}


METRICS_KEYS = _contract_keys()
STAT_KEYS = {"mean", "var", "rmse", "p50", "p95"}


def run(tmp_path, *extra, name="out"):
    out = tmp_path / name
    code = main(["--runs", "20", "--out", str(out), "--no-plots", "--quiet", *extra])
    return code, out


def test_outputs_follow_the_contract(tmp_path):
    code, out = run(tmp_path, "--planner", "sine-diff")
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) == METRICS_KEYS  # every key documented, every documented key written
    assert set(m["formation_error"]) == {"common_rmse", "relative_rmse"}
    assert m["filter"] == "ekf"
    assert m["planner"] == "sine-diff" and m["scenario"] == "thesis" and m["runs"] == 20
    for key in ("final_error", "dead_reckoning_final_error"):
        assert len(m[key]) == 2 and all(set(v) == STAT_KEYS for v in m[key])
    assert set(m["anees"]) == {"full", "vehicles", "bounds95", "dof"}
    assert {"full", "vehicle"} <= set(m["anees"]["bounds95"])  # contract keys, and per vehicle
    assert m["anees"]["dof"] == {"full": 6.0, "vehicles": [3.0, 3.0]}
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


def test_tree_planner_bounded_by_iterations_is_reproducible(tmp_path):
    # max_iterations, not the clock, ends the search; 60 s is only a backstop.
    sc = tmp_path / "iterations.toml"
    sc.write_text("[planners.rrt-cost]\nmax_iterations = 40\n")
    args = ("--scenario", str(sc), "--planner", "rrt-cost", "--time-limit", "60")
    assert run(tmp_path, *args, name="a")[0] == 0
    assert run(tmp_path, *args, name="b")[0] == 0
    a, b = (tmp_path / n / "trajectory.json" for n in "ab")
    assert a.read_text() == b.read_text()
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["solved"] is True and m["plan_info"]["iterations"] == 40


def test_figures_are_written(tmp_path):
    out = tmp_path / "fig"
    assert main(["--planner", "straight", "--runs", "5", "--out", str(out), "--quiet"]) == 0
    for name in ("paths.png", "paths_xt.png", "errors.png", "final_error_hist.png"):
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


BAD_TABLES = {
    # A value the planner's parameters reject: a traceback and exit 1 before.
    "ompl value": (
        "ompl-rrt",
        '[planners.ompl-rrt]\nmax_iterations = "abc"\n',
        r"planners\.ompl-rrt\.max_iterations: expected an integer, got str 'abc'$",
    ),
    # A key of a planner that has no parameters: accepted silently before.
    "family key": (
        "straight",
        "[planners.straight]\nbogus = 1\n",
        r"planners\.straight\.bogus: unknown key \(allowed: none\)$",
    ),
    # A misspelt planner name: accepted silently before.
    "misspelt table": (
        "straight",
        "[planners.rrt-cots]\nmax_iterations = 5\n",
        r"planners\.rrt-cots: unknown planner \(known: .*\brrt-cost\b.*\)$",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_TABLES))
def test_bad_planner_table_is_one_line_exit_2_nothing_written(tmp_path, capsys, case):
    planner, text, match = BAD_TABLES[case]
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    code, out = run(tmp_path, "--scenario", str(bad), "--planner", planner)
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(rf"^error: {re.escape(str(bad))}: {match}", err.strip()), err
    assert not out.exists()


def _rejected_plan(scenario, *, seed, time_limit, progress=None):
    """A fake planner: both vehicles fly straight through obstacles.toml, too slowly."""
    paths = tuple(straight_positions(scenario, i) for i in range(2))
    traj = Trajectory.from_positions(scenario.dt, paths, planner="fake")
    return checked_result(traj, scenario, 0.01, {})


def _not_found(scenario, *, seed, time_limit, progress=None):
    return PlanResult(trajectory=None, solved=False, planning_time_s=0.01, info={"iterations": 7})


@pytest.fixture()
def fake_planners(monkeypatch):
    for name, fn in (("fake-rejected", _rejected_plan), ("fake-none", _not_found)):
        monkeypatch.setitem(registry._REGISTRY, name, Entry(name, "test double", fn))


def test_a_rejected_plan_says_what_was_wrong(tmp_path, capsys, fake_planners):
    sc = tmp_path / "late.toml"
    text = (ROOT / "examples" / "scenarios" / "obstacles.toml").read_text()
    # 132 s: enough for the straight distance to the goal disk ((4000 − 50) / 30 = 131.7 s,
    # checked when the scenario is read), too little for the fake plan's 133.4 s.
    sc.write_text(text.replace("horizon = 150.0", "horizon = 132.0"))
    code, out = run(tmp_path, "--scenario", str(sc), "--planner", "fake-rejected")
    err = capsys.readouterr().err.strip()
    # straight lines at 3 m a step: 4000 m take ceil(4000 / 3) steps of 0.1 s
    arrival = math.ceil(4000.0 / 3.0) * 0.1
    assert code == 1 and not out.exists()
    assert err.splitlines() == [
        "error: fake-rejected found a path but rejected it: "
        f"vehicle 1 enters obstacle 0 at step {_first_step_inside(1200.0)}; "
        f"vehicle 2 enters obstacle 1 at step {_first_step_inside(2600.0)}; "
        f"arrives at {arrival:.1f} s, {arrival - 132.0:.1f} s after the 132 s horizon"
    ]


def _first_step_inside(x_edge):
    """First step k at which x = k × speed × dt reaches an obstacle's left edge (boundary in)."""
    step = 30.0 * 0.1
    k = int(x_edge // step)
    return k if k * step >= x_edge else k + 1


def test_no_path_found_says_so_with_the_budget(tmp_path, capsys, fake_planners):
    code, out = run(tmp_path, "--planner", "fake-none", "--time-limit", "0.5")
    err = capsys.readouterr().err.strip()
    assert code == 1 and not out.exists()
    assert err == "error: fake-none found no path to the goals within 0.5 s (7 iterations)"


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
        (["--time-limit", "nan"], "--time-limit: expected a positive finite number"),
        (["--time-limit", "inf"], "--time-limit: expected a positive finite number, got 'inf'"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["--runs", "20", "--smoother-runs", "30"], "--smoother-runs: expected 1 to 20"),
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
    assert err.startswith("error: ")  # argparse's errors too, not "plan.py: error: …"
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


#: Run a script (argv[2:]) with SIGINT raised when the module argv[1] is first imported.
CTRL_C_AT_IMPORT = (
    "import os, runpy, signal, sys\n"
    "module = sys.argv[1]\n"
    "class Hook:\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        if name == module:\n"
    "            sys.meta_path.remove(self)\n"
    "            os.kill(os.getpid(), signal.SIGINT)\n"
    "        return None\n"
    "sys.meta_path.insert(0, Hook())\n"
    "sys.argv = sys.argv[2:]\n"
    "runpy.run_path(sys.argv[0], run_name='__main__')\n"
)


@pytest.mark.parametrize(
    ("script", "module"),
    [("plan.py", "numpy"), ("plan.py", "planner.registry"), ("examples/sweep.py", "numpy")],
)
def test_ctrl_c_while_the_package_loads_is_one_line_and_130(tmp_path, script, module):
    # Issue 21 item 10; before: a KeyboardInterrupt traceback and exit −2.
    args = ["--out", str(tmp_path / "o"), "--quiet"]
    args += ["--planner", "straight", "--runs", "2"] if script == "plan.py" else ["none.toml"]
    cmd = [sys.executable, "-c", CTRL_C_AT_IMPORT, module, str(ROOT / script), *args]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert (proc.returncode, proc.stderr) == (130, "interrupted\n")
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_while_the_arguments_are_parsed_is_one_line_and_130(monkeypatch, capsys):
    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(registry, "names", interrupted)  # the parser's planner choices
    assert main(["--planner", "straight"]) == 130
    assert capsys.readouterr().err == "interrupted\n"


def test_the_filter_option_runs_that_filter_and_reports_its_block(tmp_path):
    code, out = run(tmp_path, "--planner", "straight", "--filter", "inekf", "--bound")
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["filter"] == "inekf" and set(m["filters"]) == {"inekf", "smoother"}
    block = m["filters"]["inekf"]
    assert block["coordinates"].startswith("right-invariant") and block["anees"] == m["anees"]
    assert m["filters"]["smoother"] is None
    assert len(block["bound_final_rmse"]) == 2 and min(block["bound_final_rmse"]) > 0


def test_an_unknown_filter_option_is_one_line_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["--filter", "pf", "--out", str(tmp_path / "o"), "--quiet"])
    assert e.value.code == 2
    assert "invalid choice: 'pf'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
