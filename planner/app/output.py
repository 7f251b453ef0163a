"""The output directory as one set: checked before any work, written aside, swapped in whole.

``plan.py`` writes ``trajectory.json``, ``metrics.json``, ``runs.npz`` and the
figures as one set into ``--out``.  :class:`OutputSet` makes that set consistent,
and it never deletes or replaces anything it cannot prove it wrote:

1. **The marker.**  Every set coopnav writes holds the file :data:`MARKER`
   (``.coopnav-set``, JSON: the state, ``staging`` or ``complete``, and the names of
   the set's files).  An existing ``--out`` is replaced only when it is empty or
   holds a ``complete`` marker and nothing but the regular files that marker lists;
   a single file more (a user's ``precious.md``, a subdirectory, a symlink, a set
   written before markers existed) and the run is refused with one line, before any
   work.  The same holds through a symlinked ``--out`` (the directory it points to
   is checked).
2. **Checked before any work.**  :meth:`OutputSet.open` (called before planning)
   refuses, with an :class:`OutputError` of one line: an ``--out`` that exists and
   is not a directory; one under a file; one inside a directory that carries a
   marker (another set, or another run's staging directory: its files are replaced
   whole); a mount point (a directory swap cannot move it: ``EBUSY``); one whose
   parent cannot be written (it creates the missing parents and the lock file there,
   so a read-only or permission-denied location fails now, not after the Monte
   Carlo); the current directory or one of its parents, so that ``--out .`` or
   ``--out ~`` is refused, never emptied; and an existing directory that fails 1.
3. **One writer.**  It takes an exclusive ``fcntl.flock`` on the lock file
   ``.<name>.lock`` beside ``<out>``; a second run into the same ``--out`` fails at
   once with one line.  The kernel drops a flock when its process ends, however it
   ends, so a crash never leaves the directory locked; the file is removed on
   release.  While held, the lock file is the run's journal: the identities
   (device, inode) of the directories it made beside ``<out>`` (``.<name>.new``)
   and of the old set while it is moved aside (``.<name>.old``), each written and
   fsync-ed before the step that needs it.
4. **Written aside.**  The set goes into the fresh sibling directory
   ``.<name>.new`` (same file system as ``<out>``), marked ``staging`` at once;
   every file is ``fsync``-ed.  A ``.<name>.new`` that is already there and is not
   in the journal of a crashed run (a user's directory or file) is refused in one
   line, never removed.
5. **Swapped in** by :meth:`OutputSet.commit`, with SIGINT, SIGTERM and SIGHUP
   deferred to its end, so a Ctrl-C lands before the swap (the old set stays) or
   after it (the new set is in place):

   - On Linux, ``renameat2(RENAME_EXCHANGE)`` exchanges ``.<name>.new`` and
     ``<out>`` in one atomic step, then the old set, now at ``.<name>.new``, is
     removed.  At every instant the path ``<out>`` names either the complete old
     set or the complete new set.
   - Where that call is missing (other POSIX systems, file systems without it),
     two ``rename(2)`` calls, each atomic: ``<out>`` → ``.<name>.old``, then
     ``.<name>.new`` → ``<out>``.  Between the two, for microseconds, ``<out>``
     does not exist while the complete old set is at ``.<name>.old``.  POSIX
     ``rename`` cannot replace a non-empty directory, so no portable call does
     better.  A ``.<name>.old`` that coopnav did not put there (a manual backup)
     is left alone; the swap is then refused in one line.
   - A new ``<out>`` (nothing there before) is one ``rename(2)``.

   The parent directory is ``fsync``-ed after the swap, so the new set survives a
   power loss once :meth:`~OutputSet.commit` returns.
6. **Nothing half-done.**  Whatever ends the run before the swap (an error, no
   plan, Ctrl-C, a full disk: an ``OSError`` of the disk becomes one
   :class:`OutputError` line) removes ``.<name>.new`` and leaves ``<out>`` as it
   was.  After a crash (``SIGKILL``, power loss) the next run into that ``--out``
   cleans up before it starts, from the journal only: it removes a leftover
   ``.<name>.new`` whose identity is in the journal (or an empty one, when the
   journal says it was being made) and, if ``<out>`` is missing, renames a leftover
   ``.<name>.old`` back to ``<out>`` if its identity is in the journal, it
   carries the marker and it holds nothing its marker does not list.

**What coopnav deletes**: the files of a set it wrote (listed in that set's
marker) when the next set replaces it, its own staging directory and moved-aside
old set (known by the journal and the marker), and its lock file.  Nothing else.

The new set replaces the old one entirely: files a run did not produce (say an
earlier tree planner's ``tree.png``) are gone.  Each file gets the mode ``open``
gives (``0666 & ~umask``), the directory ``0777 & ~umask``.  A reader that needs
one consistent set while runs may replace it opens the directory once
(``os.open(out, os.O_DIRECTORY)``) and opens the files relative to that
descriptor (``dir_fd=``): it then reads files of one set only, or, if that set
was replaced and removed meanwhile, finds them gone, never a mix of two sets.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import os
import re
import shutil
import signal
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: The marker file of every output set coopnav writes (module docstring, 1).
MARKER = ".coopnav-set"
_MARKER_FORMAT = 1
#: Largest marker read: a set lists a handful of names.
_MARKER_MAX_BYTES = 1 << 20
#: Errors of the disk itself, which end a run as an OutputError of one line.
_DISK_ERRNOS = frozenset(
    getattr(errno, name)
    for name in ("ENOSPC", "EDQUOT", "EFBIG", "EIO", "EROFS", "EMLINK")
    if hasattr(errno, name)
)
_DEFERRED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

Identity = tuple[int, int]


class OutputError(Exception):
    """An ``--out`` that cannot take the output set, or is being written by another run."""


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _identity(path: Path) -> Identity | None:
    """``(st_dev, st_ino)`` of ``path`` itself (a symlink is not followed), None if missing."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    return st.st_dev, st.st_ino


def read_marker(directory: Path) -> dict | None:
    """The marker of ``directory``: ``{"state": ..., "files": [...]}``, or None if it has none.

    None too for a marker that is not coopnav's (not a regular file, not the JSON
    :func:`write_marker` writes).
    """
    path = directory / MARKER
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        raw = os.read(fd, _MARKER_MAX_BYTES + 1)
    except OSError:
        return None
    finally:
        os.close(fd)
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    ok = (
        isinstance(data, dict)
        and data.get("coopnav_output_set") == _MARKER_FORMAT
        and data.get("state") in ("staging", "complete")
        and isinstance(data.get("files"), list)
        and all(isinstance(f, str) for f in data["files"])
    )
    return data if ok and len(raw) <= _MARKER_MAX_BYTES else None


def write_marker(directory: Path, state: str, files: list[str]) -> None:
    """Write ``directory``'s marker (replacing any, atomically) and fsync it."""
    text = json.dumps({"coopnav_output_set": _MARKER_FORMAT, "state": state, "files": files})
    tmp = directory / f"{MARKER}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, directory / MARKER)


def _foreign(out: Path) -> list[str]:
    """Entries of the existing directory ``out`` that coopnav cannot prove it wrote.

    Nothing when ``out`` is empty; otherwise every entry but the marker and the
    regular files its ``complete`` marker lists (every entry without such a marker).
    """
    entries = {e.name: e.is_file(follow_symlinks=False) for e in os.scandir(out)}
    marker = read_marker(out)
    listed = set(marker["files"]) if marker is not None and marker["state"] == "complete" else set()
    if marker is not None and marker["state"] == "complete":
        entries.pop(MARKER, None)
    return sorted(name for name, regular in entries.items() if not (regular and name in listed))


def _mount_points() -> set[str]:
    """Mount points of this process (``/proc/self/mountinfo``; empty where there is none)."""
    try:
        with open("/proc/self/mountinfo", encoding="utf-8", errors="replace") as fh:
            lines = fh.read().splitlines()
    except OSError:
        return set()
    points = set()
    for line in lines:
        parts = line.split(" ")
        if len(parts) > 4:  # field 5 is the mount point, spaces etc. as octal escapes (\040)
            points.add(re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), parts[4]))
    return points


def is_mount_point(path: Path) -> bool:
    """Whether ``path`` is a mount point (another device, or a bind mount of the same one)."""
    return os.path.ismount(path) or str(path) in _mount_points()


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange the paths ``a`` and ``b`` (Linux ``renameat2``); False if unsupported."""
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_int,
        ctypes.c_char_p,
        ctypes.c_uint,
    ]
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP recorded while the body runs, raised again after it.

    Python runs its signal handlers in the main thread between bytecodes, whichever
    thread the kernel delivered the signal to (numba's worker threads take them
    too, so masking the main thread alone would not do): handlers that only record
    the signal keep the body whole.  Outside the main thread nothing is deferred.
    """
    pending: list[int] = []
    try:
        old = {s: signal.signal(s, lambda num, _frame: pending.append(num)) for s in _DEFERRED}
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        for s in dict.fromkeys(pending):
            signal.raise_signal(s)


class OutputSet:
    """The output directory ``out`` for one run: locked, written aside, swapped in whole.

    Use :meth:`open` as a context manager before any work; write the files into
    :attr:`staging`; call :meth:`commit` to swap them in.  Leaving the context
    without committing discards the staging directory.  See the module docstring
    for the exact guarantees.
    """

    def __init__(self, out: Path, staging: Path, lock: Path, lock_fd: int, made: list[Path]):
        self.out = out
        self.staging = staging
        self._lock = lock
        self._lock_fd = lock_fd
        self._made = made
        self._old = out.parent / f".{out.name}.old"
        self._staged = False  # True once this run made the staging directory
        self._discard: Path | None = None  # where the old set is once the new one is in
        self.committed = False

    @classmethod
    @contextmanager
    def open(cls, out: str | Path) -> Iterator[OutputSet]:
        """Check ``out``, lock it, clean up after a crashed run and make the staging directory.

        An ``OSError`` of the disk (full, quota, read-only, I/O) raised by the body
        while it writes the set becomes an :class:`OutputError` of one line.

        Raises
        ------
        OutputError
            One line saying why ``out`` cannot take the set (see the module docstring).
        """
        shown = str(out)
        try:
            path = Path(out).resolve()
            cls._check(path, shown)
        except OSError as exc:
            raise OutputError(f"--out {shown}: {exc.strerror or exc}") from None
        except RuntimeError as exc:  # a symlink loop
            raise OutputError(f"--out {shown}: {exc}") from None
        made: list[Path] = []
        lock = path.parent / f".{path.name}.lock"
        try:
            for parent in reversed([path.parent, *path.parent.parents]):
                if not parent.exists():
                    parent.mkdir()
                    made.append(parent)
            fd, journal = cls._take_lock(lock, shown)
        except OSError as exc:
            cls._remove_made(made)
            raise OutputError(f"--out {shown}: cannot write there: {exc.strerror}") from None
        except OutputError:
            cls._remove_made(made)
            raise
        staging = path.parent / f".{path.name}.new"
        self = cls(path, staging, lock, fd, made)
        try:
            try:
                self._recover(journal, shown)
                self._journal(pending=True)  # a kill right after the mkdir: an empty one
                staging.mkdir()
                self._staged = True
                self._journal(new=[staging])
                write_marker(staging, "staging", [])
            except OSError as exc:
                raise OutputError(f"--out {shown}: cannot write there: {exc.strerror}") from None
            try:
                yield self
            except OSError as exc:
                if exc.errno not in _DISK_ERRNOS:
                    raise
                raise OutputError(
                    f"--out {shown}: cannot write the outputs: {exc.strerror} (--out is as it was)"
                ) from None
        finally:
            self._close()

    @staticmethod
    def _check(path: Path, shown: str) -> None:
        """OutputError if ``path`` cannot be this run's output directory (before any work)."""
        if path == path.parent:
            raise OutputError(f"--out {shown}: the root directory cannot be an output directory")
        cwd = Path.cwd()
        if path == cwd or path in cwd.parents:  # swapping it would pull the ground away
            raise OutputError(
                f"--out {shown}: the current directory or one of its parents cannot be replaced"
            )
        for parent in path.parents:
            if read_marker(parent) is not None:
                raise OutputError(
                    f"--out {shown} is inside {parent}, an output set or staging directory "
                    "coopnav replaces whole; give a directory outside it"
                )
        if path.exists():
            if not path.is_dir():
                raise OutputError(f"--out {shown} exists and is not a directory")
            if is_mount_point(path):
                raise OutputError(
                    f"--out {shown} is a mount point, which cannot be swapped for the new set; "
                    "give a directory inside it"
                )
            marker = read_marker(path)
            if marker is not None and marker["state"] == "staging":
                raise OutputError(
                    f"--out {shown} is the staging directory of a coopnav run; give another"
                )
            foreign = _foreign(path)
            if foreign:
                raise OutputError(
                    f"--out {shown} holds files coopnav did not write ({', '.join(foreign[:3])}"
                    f"{', …' if len(foreign) > 3 else ''}; coopnav replaces only an empty "
                    f"directory or a set listed in its {MARKER}); give a new or empty directory"
                )
            return
        existing = next(p for p in path.parents if p.exists())
        if not existing.is_dir():
            raise OutputError(f"--out {shown} is under {existing}, which is not a directory")

    @staticmethod
    def _take_lock(lock: Path, shown: str) -> tuple[int, dict]:
        """An exclusive flock on ``lock`` (created if missing) and the journal a crash left in it.

        OutputError if another run has it.  The holder removes the file on release,
        so after taking the lock the file must still be the one opened; otherwise
        open the new one and try again.
        """
        while True:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise OutputError(
                    f"--out {shown}: another plan.py is writing it (lock {lock})"
                ) from None
            try:
                st = os.stat(lock)
            except FileNotFoundError:
                st = None
            mine = os.fstat(fd)
            if st is not None and (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino):
                raw = os.pread(fd, _MARKER_MAX_BYTES, 0)
                journal = _parse_journal(raw)
                if journal is None:
                    os.close(fd)
                    raise OutputError(
                        f"--out {shown}: {lock} exists and is not coopnav's lock file; move it away"
                    )
                return fd, journal
            os.close(fd)

    def _journal(
        self, new: list[Path] = (), old: Path | None = None, pending: bool = False
    ) -> None:
        """Record in the lock file the directories this run may remove (module docstring, 3).

        ``pending``: the staging directory is about to be made (an empty one may be
        left by a kill before its identity is recorded).
        """
        record = {
            "coopnav_lock": 1,
            "new": [list(i) for i in map(_identity, new) if i is not None],
            "old": None if old is None else _identity(old),
            "pending": pending,
        }
        data = json.dumps(record).encode()
        os.ftruncate(self._lock_fd, 0)
        os.pwrite(self._lock_fd, data, 0)
        os.fsync(self._lock_fd)

    @staticmethod
    def _ours(path: Path, identities: list) -> bool:
        """``path`` is a directory (not a symlink) whose identity the journal names."""
        ident = _identity(path)
        return (
            ident is not None
            and list(ident) in identities
            and path.is_dir()
            and not path.is_symlink()
        )

    @staticmethod
    def _touched(directory: Path) -> bool:
        """A complete set (the old one, moved aside) that has gained entries it does not list."""
        marker = read_marker(directory)
        return marker is not None and marker["state"] == "complete" and bool(_foreign(directory))

    def _recover(self, journal: dict, shown: str) -> None:
        """Undo what a crashed run left, from its journal: a staging directory, or the old set."""
        if os.path.lexists(self.staging):
            if self._ours(self.staging, journal["new"]) and not self._touched(self.staging):
                shutil.rmtree(self.staging)
            elif not (journal["pending"] and _empty_directory(self.staging)):
                raise OutputError(
                    f"--out {shown}: {self.staging} exists and coopnav did not leave it there; "
                    "move it away"
                )
        old = journal["old"]
        ours = old is not None and self._ours(self._old, [old])
        if ours and read_marker(self._old) is not None and not self._touched(self._old):
            if self.out.exists():
                shutil.rmtree(self._old)
            else:
                os.rename(self._old, self.out)

    def commit(self) -> list[Path]:
        """Swap the staging directory in as ``out``; returns the files of the new set there.

        Raises
        ------
        OutputError
            The swap failed (``out`` keeps the old set).
        """
        names = sorted(n for n in os.listdir(self.staging) if n != MARKER)
        try:
            write_marker(self.staging, "complete", names)
            for name in names:
                _fsync(self.staging / name)
            _fsync(self.staging)
            with _signals_deferred():
                if not self.out.exists():
                    os.rename(self.staging, self.out)
                else:
                    self._journal(new=[self.staging, self.out], old=self.out)
                    if _exchange(self.staging, self.out):
                        self._discard = self.staging
                    else:
                        self._swap_by_renames()
                self.committed = True
                _fsync(self.out.parent)
        except OSError as exc:
            raise OutputError(f"--out {self.out}: cannot write the outputs: {exc}") from None
        if self._discard is not None:
            shutil.rmtree(self._discard)
            self._discard = None
        return [self.out / name for name in names]

    def _swap_by_renames(self) -> None:
        """``out`` → ``.<name>.old``, then staging → ``out`` (module docstring, 5)."""
        if os.path.lexists(self._old):  # not ours: _recover took ours away
            raise OutputError(
                f"--out {self.out}: {self._old} is in the way of the swap and coopnav did not "
                "put it there; move it away (--out is as it was)"
            )
        os.rename(self.out, self._old)
        try:
            os.rename(self.staging, self.out)
        except OSError:
            os.rename(self._old, self.out)
            raise
        self._discard = self._old

    def _close(self) -> None:
        """Discard the staging directory (or the old set an interrupted commit left), unlock."""
        try:
            leftover = self._discard if self.committed else self.staging if self._staged else None
            if leftover is not None and os.path.isdir(leftover):
                shutil.rmtree(leftover, ignore_errors=True)
            os.unlink(self._lock)  # while still holding it: see _take_lock
        except OSError:
            pass
        finally:
            os.close(self._lock_fd)
        if not self.committed:
            self._remove_made(self._made)

    @staticmethod
    def _remove_made(made: list[Path]) -> None:
        """Remove the parents this run created, deepest first, if they are still empty."""
        for parent in reversed(made):
            try:
                parent.rmdir()
            except OSError:
                break


def _parse_journal(raw: bytes) -> dict | None:
    """The journal in a lock file's bytes (empty: a fresh lock), None if it is not coopnav's."""
    if not raw:
        return {"new": [], "old": None, "pending": False}
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not (isinstance(data, dict) and data.get("coopnav_lock") == 1):
        return None
    new, old = data.get("new"), data.get("old")
    if not isinstance(new, list) or not (old is None or isinstance(old, list)):
        return None
    return {"new": new, "old": old, "pending": data.get("pending") is True}


def _empty_directory(path: Path) -> bool:
    """Remove ``path`` if it is an empty directory (not a symlink); whether it was."""
    if path.is_symlink():
        return False
    try:
        path.rmdir()
    except OSError:
        return False
    return True
