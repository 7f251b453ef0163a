"""The ``coopnav`` command: subcommands, --version, help with defaults, and the log."""

import json
import logging
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from ompl import base as ob

from planner.app import cli, console, logs

ROOT = Path(__file__).resolve().parents[3]
PLAN_ARGS = ["--planner", "straight", "--runs", "20", "--no-plots", "--quiet"]


def test_the_console_script_is_declared_and_resolves_to_main():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module, _, name = scripts["coopnav"].partition(":")
    assert getattr(__import__(module, fromlist=[name]), name) is console.main


def test_version_is_the_installed_distributions(capsys):
    with pytest.raises(SystemExit) as exc:
        console.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"coopnav {metadata.version('coopnav')}"


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exc:
        console.main(["--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0
    for name in console.COMMANDS:
        assert re.search(rf"^  {name} +\S", out, re.MULTILINE), name


@pytest.mark.parametrize("command", sorted(console.COMMANDS))
def test_each_command_has_help_under_its_coopnav_name(capsys, command):
    with pytest.raises(SystemExit) as exc:
        console.main([command, "--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0
    assert out.startswith(f"usage: coopnav {command} ")


def test_plan_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        console.main(["plan", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for text in ("(default: thesis)", "(default: 1000)", "(default: 5.0)", "(default: out)"):
        assert text in out


def test_an_unknown_command_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        console.main(["plna"])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2
    assert len(err.splitlines()) == 1 and "invalid choice: 'plna'" in err


def _outputs(out: Path) -> tuple[dict, str]:
    metrics = json.loads((out / "metrics.json").read_text())
    metrics.pop("planning_time_s")
    return metrics, (out / "trajectory.json").read_text()


def _without_time(stdout: str, out: Path) -> str:
    text = re.sub(r"planned in [0-9.]+ s", "planned in T s", stdout)
    return text.replace(str(out), "OUT")


def test_coopnav_plan_and_plan_py_give_the_same_outputs(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    assert console.main(["plan", *PLAN_ARGS, "--out", str(a)]) == 0
    out_a = _without_time(capsys.readouterr().out, a)
    assert cli.main([*PLAN_ARGS, "--out", str(b)]) == 0
    out_b = _without_time(capsys.readouterr().out, b)
    assert _outputs(a) == _outputs(b)
    assert out_a == out_b and "final error [m]" in out_a
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())


def _help(cmd: list[str]) -> str:
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)
    return proc.stdout


@pytest.mark.slow
def test_plan_py_help_is_coopnav_plan_help():
    # argparse wraps by the program name's length: compare the words
    plan_py = _help([sys.executable, "plan.py", "--help"]).replace("plan.py", "PROG")
    coopnav = _help([sys.executable, "-m", "planner.app.console", "plan", "--help"])
    assert plan_py.split() == coopnav.replace("coopnav plan", "PROG").split()


def test_coopnav_plan_bad_input_is_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("speeed = 3.0\n")
    code = console.main(["plan", "--scenario", str(bad), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert err.startswith(f"error: {bad}: speeed: unknown key")
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- the log


@pytest.fixture()
def restore_log_level():
    yield
    logs.configure(logging.WARNING)


@pytest.mark.parametrize(
    ("level", "shown"), [(logging.WARNING, True), (logging.INFO, True), (logging.ERROR, False)]
)
def test_ompl_messages_go_through_the_coopnav_logger(capsys, restore_log_level, level, shown):
    logs.configure(level)
    with logs.ompl_messages():
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0.0)
        bounds.setHigh(1.0)
        space.setBounds(bounds)
        ob.SpaceInformation(space).setup()  # OMPL warns: no validity checker
    err = capsys.readouterr().err
    line = "ompl warning: State validity checker not set! No collision checking is performed ("
    assert (line in err) is shown
    if shown:
        assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("flags", "level"),
    [
        ([], logging.WARNING),
        (["-v"], logging.INFO),
        (["-vv"], logging.DEBUG),
        (["--quiet"], logging.ERROR),
        (["--quiet", "--log-level", "info"], logging.INFO),
    ],
)
def test_log_flags(flags, level):
    args = cli.build_parser().parse_args(flags)
    assert logs.level_of(args) == level


def test_verbose_plan_logs_the_scenario(tmp_path, capsys, restore_log_level):
    assert console.main(["-v", "plan", *PLAN_ARGS, "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "coopnav info: scenario thesis (preset:thesis): 2 vehicles" in err
