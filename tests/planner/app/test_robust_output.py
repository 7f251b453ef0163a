"""Issue 11 items 2, 4, 11 and 13: --out as one consistent set, checked first; modes; Ctrl-C.

Each test failed on the code before: files of earlier runs stayed in --out, two runs
could write one --out at once, a bad --out was found only after the Monte Carlo
(with a traceback), and Ctrl-C printed a KeyboardInterrupt traceback.
"""

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner import registry
from planner.app import output
from planner.app.cli import main
from planner.app.output import MARKER, OutputError, OutputSet, write_marker
from planner.registry import Entry

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[3]
SET = sorted([MARKER, "metrics.json", "runs.npz", "trajectory.json"])


def run(out, *extra, planner="straight"):
    return main(["--planner", planner, "--runs", "2", "--out", str(out), "--no-plots", "--quiet",
                 *extra])  # fmt: skip


def _listing(parent):
    """Every entry of ``parent``, hidden ones included (what a run may leave behind)."""
    return sorted(p.name for p in parent.iterdir())


def test_a_second_run_replaces_the_whole_set(tmp_path):
    # Before: an earlier run's tree.png stayed beside the new metrics.
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    (out / "tree.png").write_bytes(b"an earlier run's figure")
    write_marker(out, "complete", ["metrics.json", "runs.npz", "trajectory.json", "tree.png"])
    first = (out / "metrics.json").read_text()
    assert run(out, "--seed", "4") == 0
    assert _listing(out) == SET
    assert json.loads((out / "metrics.json").read_text())["seed"] == 4 != json.loads(first)["seed"]
    assert _listing(tmp_path) == ["o"]  # no staging, old-set or lock file left


def test_the_swap_without_rename_exchange_gives_the_same_set(tmp_path, monkeypatch):
    monkeypatch.setattr(output, "_exchange", lambda a, b: False)
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    (out / "stale.png").write_bytes(b"x")
    write_marker(out, "complete", ["metrics.json", "runs.npz", "trajectory.json", "stale.png"])
    assert run(out, "--seed", "4") == 0
    assert _listing(out) == SET
    assert _listing(tmp_path) == ["o"]


def test_an_out_with_foreign_files_is_refused_before_any_work(tmp_path, capsys, counted):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert run(out, planner="counted") == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"error: --out {out} holds files coopnav did not write (notes.txt; coopnav "
                   f"replaces only an empty directory or a set listed in its {MARKER}); give a "
                   "new or empty directory")  # fmt: skip
    assert calls_and_listing(counted, out) == (0, ["notes.txt"])


def calls_and_listing(calls, out):
    return len(calls), _listing(out)


def test_an_out_under_a_file_is_refused_before_any_work(tmp_path, capsys, counted):
    # Before: planning and the Monte Carlo ran, then mkdir gave a traceback.
    (tmp_path / "f").write_text("a file")
    out = tmp_path / "f" / "o"
    assert run(out, planner="counted") == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: --out {out} is under {tmp_path / 'f'}, which is not a directory"
    assert calls_and_listing(counted, tmp_path) == (0, ["f"])


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys, counted):
    (tmp_path / "f").write_text("a file")
    assert run(tmp_path / "f", planner="counted") == 2
    assert (
        capsys.readouterr().err.strip()
        == f"error: --out {tmp_path / 'f'} exists and is not a directory"
    )
    assert not counted


def _unwritable(tmp_path):
    """A directory this process cannot create files in (root ignores modes; sysfs refuses it)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    for candidate in (ro, Path("/sys")):
        try:
            os.close(os.open(candidate / ".coopnav-probe", os.O_CREAT | os.O_WRONLY, 0o600))
        except OSError:
            return candidate
        os.unlink(candidate / ".coopnav-probe")
    pytest.skip("no unwritable directory here")


def test_an_unwritable_out_is_refused_before_any_work(tmp_path, capsys, counted):
    parent = _unwritable(tmp_path)
    out = parent / "coopnav-out"
    try:
        assert run(out, planner="counted") == 2
    finally:
        (tmp_path / "ro").chmod(0o755)
    err = capsys.readouterr().err.strip()
    assert (
        err.startswith(f"error: --out {out}: cannot write there: ") and len(err.splitlines()) == 1
    )
    assert not counted and not out.exists()


def test_missing_parents_are_created_and_removed_again_on_failure(tmp_path, capsys, counted):
    out = tmp_path / "a" / "b" / "o"
    sc = tmp_path / "bad.toml"
    sc.write_text("[planners.straight]\nbogus = 1\n")
    assert run(out, "--scenario", str(sc)) == 2
    assert _listing(tmp_path) == ["bad.toml"]
    assert run(out) == 0 and (out / "metrics.json").exists()


def test_a_second_concurrent_run_is_refused_with_one_line(tmp_path, capsys, counted):
    # Before: both runs wrote the same directory (mixed sets in 3 of 38 trials).
    out = tmp_path / "o"
    with OutputSet.open(out):  # another run holds --out (flock is per open file)
        assert run(out, planner="counted") == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: --out {out}: another plan.py is writing it (lock {tmp_path / '.o.lock'})"
    assert not counted
    assert run(out) == 0  # released


def killed(code, out):
    """Run ``code`` with ``out`` as its argument in a new process, which must die by SIGKILL."""
    proc = subprocess.run([sys.executable, "-c", code, str(out)], check=False)
    assert proc.returncode == -signal.SIGKILL


def test_a_killed_run_leaves_no_lock_and_its_leftovers_are_cleaned(tmp_path):
    out = tmp_path / "o"
    code = (
        "import os, sys\nfrom planner.app.output import OutputSet\n"
        "with OutputSet.open(sys.argv[1]) as out:\n"
        "    (out.staging / 'metrics.json').write_text('half')\n"
        "    os.kill(os.getpid(), 9)\n"
    )
    killed(code, out)
    assert (tmp_path / ".o.new" / "metrics.json").exists()  # what the kill left
    assert run(out) == 0
    assert _listing(tmp_path) == ["o"] and _listing(out) == SET


def test_a_crash_between_the_two_renames_is_undone_by_the_next_run(tmp_path, fake_none):
    # The fallback swap moved the old set aside, then the process died: --out is missing.
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    before = (out / "metrics.json").read_text()
    code = (
        "import os, sys\nfrom planner.app import output\n"
        "output._exchange = lambda a, b: False\nreal = os.rename\n"
        "def rename(a, b):\n    real(a, b)\n    os.kill(os.getpid(), 9)\n"
        "with output.OutputSet.open(sys.argv[1]) as out:\n"
        "    (out.staging / 'metrics.json').write_text('new')\n"
        "    os.rename = rename\n    out.commit()\n"
    )
    killed(code, out)
    assert not out.exists() and (tmp_path / ".o.old" / "metrics.json").read_text() == before
    assert run(out, planner="fake-none") == 1  # no plan: the old set is restored
    assert _listing(tmp_path) == ["o"] and (out / "metrics.json").read_text() == before


@pytest.fixture()
def fake_none(monkeypatch):
    def plan(scenario, **kw):
        return registry.PlanResult(None, False, 0.01, {})

    monkeypatch.setitem(registry._REGISTRY, "fake-none", Entry("fake-none", "test double", plan))


def test_interrupt_while_writing_keeps_the_old_set(tmp_path, capsys, monkeypatch):
    # Before: a KeyboardInterrupt traceback, and a mixed set in --out.
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    from planner.app import figures

    def interrupted(out_dir, *args, **kwargs):
        (out_dir / "paths.png").write_bytes(b"half a figure")
        raise KeyboardInterrupt

    monkeypatch.setattr(figures, "save_figures", interrupted)
    code = main(
        ["--planner", "straight", "--runs", "2", "--seed", "4", "--out", str(out), "--quiet"]
    )
    assert code == 130 and capsys.readouterr().err == "interrupted\n"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _listing(tmp_path) == ["o"]


def test_interrupt_during_the_swap_is_held_until_the_new_set_is_in(tmp_path, monkeypatch):
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    real = output._exchange

    def exchange_then_sigint(a, b):
        os.kill(os.getpid(), signal.SIGINT)  # blocked: delivered after the swap
        return real(a, b)

    monkeypatch.setattr(output, "_exchange", exchange_then_sigint)
    assert run(out, "--seed", "4") == 130
    assert json.loads((out / "metrics.json").read_text())["seed"] == 4
    assert _listing(tmp_path) == ["o"]


def test_ctrl_c_prints_one_line_and_exits_130(tmp_path):
    # The real signal, in a real process, during the Monte Carlo.
    out = tmp_path / "o"
    cmd = [sys.executable, str(ROOT / "plan.py"), "--planner", "straight", "--runs", "5000000",
           "--out", str(out), "--no-plots"]  # fmt: skip
    proc = subprocess.Popen(cmd, cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    seen = ""
    deadline = time.monotonic() + 120
    while "Monte Carlo" not in seen and time.monotonic() < deadline:
        seen += proc.stderr.read(1)
    proc.send_signal(signal.SIGINT)
    rest = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130
    assert "Traceback" not in rest and rest.rstrip().splitlines()[-1].endswith("interrupted")
    assert _listing(tmp_path) == []


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o077, 0o600)])
def test_output_modes_follow_the_umask(tmp_path, umask, mode):
    out = tmp_path / "modes"
    old = os.umask(umask)
    try:
        assert main(["--planner", "straight", "--runs", "2", "--out", str(out), "--quiet"]) == 0
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert {"metrics.json", "runs.npz", "trajectory.json", "paths.png"} <= set(modes)
    assert modes == dict.fromkeys(modes, mode)
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~umask


def test_output_set_refuses_the_root_directory():
    with pytest.raises(OutputError, match="the root directory cannot be an output directory"):
        with OutputSet.open("/"):
            pass


def test_the_current_directory_is_refused(tmp_path, monkeypatch, capsys, counted):
    monkeypatch.chdir(tmp_path)
    assert run(".", planner="counted") == 2
    assert capsys.readouterr().err == (
        "error: --out .: the current directory or one of its parents cannot be replaced\n"
    )
    assert not counted and _listing(tmp_path) == []
