"""Issue 21 items 1–4 and 8: coopnav deletes only what it wrote; --out checked before any work.

Each test failed on the code before: a user's precious.md in --out was deleted
(the check looked at suffixes only), a manual backup .o.old beside --out and a
user's .o.new were removed or renamed by the crash recovery, an --out inside
another run's staging directory raised a traceback, a mount point as --out
failed at the swap after all the work, and a full disk gave an OSError traceback.
The property test drives the set through random runs, kills and user files.
"""

import errno
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.app import cli, output
from planner.app.cli import main
from planner.app.output import MARKER, OutputError, OutputSet, is_mount_point

pytestmark = pytest.mark.slow

SET = sorted([MARKER, "metrics.json", "runs.npz", "trajectory.json"])
ROOT = Path(__file__).resolve().parents[3]


def run(out, *extra, planner="straight"):
    return main(["--planner", planner, "--runs", "2", "--out", str(out), "--no-plots", "--quiet",
                 *extra])  # fmt: skip


def tree(root):
    """Every file under ``root`` (hidden ones too) with its bytes, by relative path."""
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(Path(root).rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


def one_line(capsys):
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err.strip()


# --------------------------------------------------------------------------- 1: user's files


@pytest.mark.parametrize("names", [["precious.md"], ["keep.json", "precious.md"]])
def test_a_directory_of_the_users_files_is_refused_not_replaced(tmp_path, capsys, counted, names):
    # Before: precious.md and keep.json passed the suffix check and were deleted.
    out = tmp_path / "notes"
    out.mkdir()
    for name in names:
        (out / name).write_text("hi")
    before = tree(tmp_path)
    assert run(out, planner="counted") == 2
    assert one_line(capsys).startswith(f"error: --out {out} holds files coopnav did not write")
    assert not counted and tree(tmp_path) == before


def test_a_symlinked_out_to_the_users_directory_is_refused(tmp_path, capsys, counted):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "precious.md").write_text("hi")
    (tmp_path / "link").symlink_to(notes)
    before = tree(tmp_path)
    assert run(tmp_path / "link", planner="counted") == 2
    assert "holds files coopnav did not write (precious.md" in one_line(capsys)
    assert not counted and tree(tmp_path) == before and (tmp_path / "link").is_symlink()


def test_a_file_the_user_adds_to_a_set_keeps_the_set_from_being_replaced(tmp_path, capsys):
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    (out / "my-notes.md").write_text("mine")
    (out / "sub").mkdir()
    before = tree(tmp_path)
    capsys.readouterr()
    assert run(out, "--seed", "4") == 2
    assert "holds files coopnav did not write (my-notes.md, sub;" in one_line(capsys)
    assert tree(tmp_path) == before


def test_an_empty_directory_and_a_marked_set_are_replaced(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    assert run(out, "--seed", "3") == 0 and sorted(os.listdir(out)) == SET
    assert output.read_marker(out) == {
        "coopnav_output_set": 1,
        "state": "complete",
        "files": ["metrics.json", "runs.npz", "trajectory.json"],
    }
    assert run(out, "--seed", "4") == 0 and sorted(os.listdir(out)) == SET


# --------------------------------------------------------------------------- 2: beside --out


def test_a_manual_backup_of_a_set_beside_out_is_left_alone(tmp_path):
    # Before: `mv o .o.old` then a run renamed the backup back to o and replaced it.
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    out.rename(tmp_path / ".o.old")
    backup = tree(tmp_path / ".o.old")
    assert run(out, "--seed", "4") == 0
    assert tree(tmp_path / ".o.old") == backup
    assert sorted(os.listdir(tmp_path)) == [".o.old", "o"]
    assert run(out, "--seed", "5") == 0  # with o in place: still left alone
    assert tree(tmp_path / ".o.old") == backup


@pytest.mark.parametrize("swap", ["exchange", "renames"])
def test_a_users_old_directory_beside_out_survives_a_run(tmp_path, capsys, monkeypatch, swap):
    # Before: the recovery removed .o.old (rmtree) whenever o existed.
    if swap == "renames":
        monkeypatch.setattr(output, "_exchange", lambda a, b: False)
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    (tmp_path / ".o.old").mkdir()
    (tmp_path / ".o.old" / "draft.txt").write_text("mine")
    code = run(out, "--seed", "4")
    assert (tmp_path / ".o.old" / "draft.txt").read_text() == "mine"
    if swap == "exchange":
        assert code == 0
    else:  # the two-rename swap needs that name: refused, --out as it was
        assert code == 2 and "is in the way of the swap" in capsys.readouterr().err
        assert output.read_marker(out)["state"] == "complete"


@pytest.mark.parametrize("kind", ["dir", "file"])
def test_a_users_new_beside_out_is_refused_and_kept(tmp_path, capsys, counted, kind):
    # Before: the recovery removed .o.new (rmtree), or crashed on a file there.
    new = tmp_path / ".o.new"
    if kind == "dir":
        new.mkdir()
        (new / "draft.txt").write_text("mine")
    else:
        new.write_text("mine")
    before = tree(tmp_path)
    assert run(tmp_path / "o", planner="counted") == 2
    assert one_line(capsys) == (
        f"error: --out {tmp_path / 'o'}: {new} exists and coopnav did not leave it there; "
        "move it away"
    )
    assert not counted and tree(tmp_path) == before


def test_a_kill_just_before_the_staging_mkdir_does_not_block_the_next_run(tmp_path):
    # What a SIGKILL between the journal's "pending" and its inode leaves: an empty
    # .o.new and the journal; the next run removes that empty directory.
    code = (
        "import os, sys\nfrom pathlib import Path\nfrom planner.app import output\n"
        "real = Path.mkdir\n"
        "def mkdir(self, *a, **k):\n    real(self, *a, **k)\n"
        "    if self.name == '.o.new':\n        os.kill(os.getpid(), 9)\n"
        "Path.mkdir = mkdir\n"
        "with output.OutputSet.open(sys.argv[1]):\n    pass\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "o")], check=False)
    assert proc.returncode == -signal.SIGKILL
    assert os.listdir(tmp_path / ".o.new") == [] and (tmp_path / ".o.lock").exists()
    assert run(tmp_path / "o") == 0
    assert sorted(os.listdir(tmp_path)) == ["o"]


# --------------------------------------------------------------------------- 3, 4: where


def test_an_out_inside_another_runs_staging_directory_is_refused(tmp_path, capsys, counted):
    # Before: a traceback, and .sub.lock / .sub.new left inside the first run's set.
    first = tmp_path / "c"
    with OutputSet.open(first) as out:
        (out.staging / "metrics.json").write_text("{}")
        inner = out.staging / "sub"
        assert run(inner, planner="counted") == 2
        assert one_line(capsys).startswith(f"error: --out {inner} is inside {out.staging}")
        out.commit()
    assert not counted
    assert sorted(os.listdir(first)) == [MARKER, "metrics.json"]


def test_an_out_inside_a_set_is_refused(tmp_path, capsys, counted):
    assert run(tmp_path / "c") == 0
    capsys.readouterr()
    assert run(tmp_path / "c" / "sub", planner="counted") == 2
    assert "is inside" in one_line(capsys) and not counted
    assert sorted(os.listdir(tmp_path / "c")) == SET


def test_a_mount_point_as_out_is_refused_before_any_work(capsys, counted):
    # Before: it passed the check and failed with EBUSY at the swap, after the Monte Carlo.
    point = Path("/dev/shm")
    if not (point.is_dir() and is_mount_point(point)):
        pytest.skip("no mount point /dev/shm here")
    before = sorted(os.listdir(point))
    assert run(point, planner="counted") == 2
    assert one_line(capsys) == (
        f"error: --out {point} is a mount point, which cannot be swapped for the new set; "
        "give a directory inside it"
    )
    assert not counted and sorted(os.listdir(point)) == before


def test_a_bind_mount_is_a_mount_point_too(tmp_path, capsys, counted, monkeypatch):
    # A bind mount of a directory of the same file system (a Docker volume) has the
    # device of its parent: os.path.ismount misses it, the mount table does not.
    points = output._mount_points()
    assert "/" in points and is_mount_point(Path("/"))
    out = tmp_path / "volume"
    out.mkdir()
    assert not os.path.ismount(out)
    monkeypatch.setattr(output, "_mount_points", lambda: {*points, str(out)})
    assert run(out, planner="counted") == 2
    assert "is a mount point" in one_line(capsys) and not counted


# --------------------------------------------------------------------------- 8: full disk


def test_a_full_disk_while_writing_is_one_line_and_out_stays(tmp_path, capsys, monkeypatch):
    # Before: an OSError traceback (--out itself stayed intact).
    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    before = tree(tmp_path)
    capsys.readouterr()

    def full(path, arrays):
        Path(path).write_bytes(b"half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(cli, "_write_arrays", full)
    assert run(out, "--seed", "4") == 2
    assert one_line(capsys) == (
        f"error: --out {out}: cannot write the outputs: No space left on device "
        "(--out is as it was)"
    )
    assert tree(tmp_path) == before


def test_a_file_size_limit_of_the_kernel_is_one_line_and_out_stays(tmp_path):
    # A real write failure (EFBIG from RLIMIT_FSIZE: trajectory.json is about 100 kB).
    import resource

    out = tmp_path / "o"
    assert run(out, "--seed", "3") == 0
    before = tree(tmp_path)

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))

    cmd = [sys.executable, str(ROOT / "plan.py"), "--planner", "straight", "--runs", "2",
           "--seed", "4", "--out", str(out), "--no-plots", "--quiet"]  # fmt: skip
    proc = subprocess.run(cmd, preexec_fn=limit, capture_output=True, text=True, timeout=300)
    assert (proc.returncode, proc.stderr) == (
        2,
        f"error: --out {out}: cannot write the outputs: File too large (--out is as it was)\n",
    )
    assert tree(tmp_path) == before


def test_an_oserror_that_is_not_the_disk_keeps_its_traceback(tmp_path):
    with pytest.raises(PermissionError), OutputSet.open(tmp_path / "o"):
        raise PermissionError(errno.EACCES, "a bug elsewhere")
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- the property


USER_BESIDE = (".o.old", ".o.new", ".o.lock", "o.bak", "notes.md")
USER_INSIDE = ("precious.md", "keep.json", "sub/deep.txt")


def _in_child(out: Path, token: str, kill_at: int | None) -> int | None:
    """One run writing the set ``token`` into ``out`` in a forked child; its exit code.

    ``kill_at``: SIGKILL the child at its ``kill_at``-th line executed in
    planner/app/output.py (None: run to the end).  Returns None when it was killed.
    """
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 3
        try:
            count = [0]

            def local(frame, event, arg):
                if event == "line":
                    count[0] += 1
                    if count[0] == kill_at:
                        os.kill(os.getpid(), signal.SIGKILL)
                return local

            def tracer(frame, event, arg):
                return local if frame.f_code.co_filename == output.__file__ else None

            sys.settrace(tracer)
            with OutputSet.open(out) as s:
                for name in ("metrics.json", "runs.npz"):
                    (s.staging / name).write_text(token)
                s.commit()
            code = 0
        except OutputError:
            code = 2
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        assert os.WTERMSIG(status) == signal.SIGKILL
        return None
    return os.WEXITSTATUS(status)


def _set_token(out: Path, user_inside: set[str]) -> str | None:
    """The token of the set in ``out`` (None if missing); asserts it is one whole set."""
    if not out.exists():
        return None
    files = {k: v for k, v in tree(out).items() if k not in user_inside and k != MARKER}
    tokens = set(files.values())
    assert sorted(files) == ["metrics.json", "runs.npz"] and len(tokens) == 1, files
    return tokens.pop().decode()


ops = st.lists(
    st.one_of(
        st.tuples(st.just("run"), st.one_of(st.none(), st.integers(1, 450))),  # ~350 lines a run
        st.tuples(st.just("beside"), st.sampled_from(USER_BESIDE)),
        st.tuples(st.just("inside"), st.sampled_from(USER_INSIDE)),
        st.tuples(st.just("backup"), st.sampled_from((".o.old", "o.bak"))),
        st.tuples(st.just("tidy"), st.none()),
        # into the old set a killed two-rename swap left (a killed run's own staging
        # directory is removed whole by the next run: what is in it is not the user's)
        st.tuples(st.just("leftover"), st.just(".o.old")),
    ),
    min_size=1,
    max_size=10,
)


@pytest.mark.parametrize("swap", ["exchange", "renames"])
@settings(max_examples=60)
@given(sequence=ops)
def test_runs_kills_and_user_files_never_lose_a_file_or_mix_sets(tmp_path_factory, sequence, swap):
    root = tmp_path_factory.mktemp("prop")
    out = root / "o"
    real = output._exchange
    if swap == "renames":
        output._exchange = lambda a, b: False
    try:
        user: dict[Path, bytes] = {}  # every file the user made, and its bytes
        inside: set[str] = set()
        sets = {None}  # tokens of the sets committed so far
        current = None
        for n, (op, arg) in enumerate(sequence):
            if op == "run":
                token = f"set {n}"
                code = _in_child(out, token, arg)
                if code == 0:
                    sets.add(token)
                got = _set_token(out, inside)
                if got is None and current is not None and swap == "renames":
                    got = _set_token(root / ".o.old", set())  # killed between the renames
                    assert code is None and got == current
                    code = _in_child(out, f"set {n} again", None)  # the next run restores it
                    if code == 0:
                        sets.add(f"set {n} again")
                    got = _set_token(out, inside)
                assert code in (0, 2, None)
                if code is None:
                    assert got in (current, token)
                    sets.add(got)
                assert got in sets and (code != 2 or got == current)
                current = got
            elif op == "beside" and not (root / arg).exists():
                (root / arg).write_bytes(f"user {n}".encode())
                user[root / arg] = f"user {n}".encode()
            elif op == "inside" and out.is_dir():
                path = out / arg
                if not path.exists():
                    path.parent.mkdir(exist_ok=True)
                    path.write_bytes(f"user {n}".encode())
                    user[path] = f"user {n}".encode()
                    inside.add(arg)
            elif op == "backup" and out.is_dir() and not os.path.lexists(root / arg):
                out.rename(root / arg)
                for name, data in tree(root / arg).items():
                    user[root / arg / name] = data
                for name in list(inside):
                    del user[out / name]
                inside.clear()
                current = None
            elif op == "leftover" and (root / arg).is_dir():  # into what a kill left
                path = root / arg / f"mine-{n}.txt"
                path.write_bytes(f"user {n}".encode())
                user[path] = f"user {n}".encode()
            elif op == "tidy":  # the user takes their files out of --out again
                for name in inside:
                    (out / name).unlink()
                    del user[out / name]
                    if "/" in name:
                        (out / name).parent.rmdir()
                inside.clear()
            for path, data in user.items():
                assert path.read_bytes() == data, path
        # and nothing is stuck: once the user's files are gone, a run succeeds
        for path in sorted(user, key=lambda p: len(p.parts), reverse=True):
            path.unlink()
        for name in (*USER_BESIDE, "o.bak", "o/sub"):
            if (root / name).is_dir():
                shutil.rmtree(root / name)
        assert _in_child(out, "last", None) == 0 and _set_token(out, set()) == "last"
    finally:
        output._exchange = real


def test_a_users_lock_named_file_is_refused_and_kept(tmp_path, capsys, counted):
    lock = tmp_path / ".o.lock"
    lock.write_text("my notes")
    assert run(tmp_path / "o", planner="counted") == 2
    assert one_line(capsys) == (
        f"error: --out {tmp_path / 'o'}: {lock} exists and is not coopnav's lock file; move it away"
    )
    assert not counted and lock.read_text() == "my notes"
