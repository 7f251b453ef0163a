"""The output directory as one set: checked before any work, written aside, swapped in whole.

``plan.py`` writes ``trajectory.json``, ``metrics.json``, ``runs.npz`` and the
figures as one set into ``--out``.  :class:`OutputSet` makes that set consistent:

1. **Checked before any work.**  :meth:`OutputSet.open` (called before planning)
   refuses, with an :class:`OutputError` of one line: an ``--out`` that exists and
   is not a directory; one under a file; one whose parent cannot be written (it
   creates the missing parents and the lock file there, so a read-only or
   permission-denied location fails now, not after the Monte Carlo); and an
   existing directory holding anything but regular files with the suffixes of
   :data:`OUTPUT_SUFFIXES` (``*.json``, ``*.png``, ``*.csv``, ``*.npz``),
   or the current directory or one of its parents, so that ``--out .`` or
   ``--out ~`` is refused, never emptied.
2. **One writer.**  It takes an exclusive ``fcntl.flock`` on the lock file
   ``.<name>.lock`` beside ``<out>``; a second run into the same ``--out`` fails at
   once with one line.  The kernel drops a flock when its process ends, however it
   ends, so a crash never leaves the directory locked; the file is removed on
   release (after a ``SIGKILL`` an empty lock file may stay, which the next run
   takes and removes).
3. **Written aside.**  The set goes into the fresh sibling directory
   ``.<name>.new`` (same file system as ``<out>``); every file is ``fsync``-ed.
4. **Swapped in** by :meth:`OutputSet.commit`, with SIGINT, SIGTERM and SIGHUP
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
     better.
   - A new ``<out>`` (nothing there before) is one ``rename(2)``.

   The parent directory is ``fsync``-ed after the swap, so the new set survives a
   power loss once :meth:`~OutputSet.commit` returns.
5. **Nothing half-done.**  Whatever ends the run before the swap (an error, no
   plan, Ctrl-C, a full disk) removes ``.<name>.new`` and leaves ``<out>`` as it
   was.  After a crash (``SIGKILL``, power loss) the next run into that ``--out``
   cleans up before it starts: it removes a leftover ``.<name>.new`` and, if
   ``<out>`` is missing, renames a leftover ``.<name>.old`` back to ``<out>``.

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
import os
import shutil
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: Suffixes of the files coopnav's tools write (plan.py: JSON, the per-run arrays
#: runs.npz and figures; the sweep also a CSV table; the reproduction a Markdown
#: report); an existing --out holding anything else is refused.
OUTPUT_SUFFIXES = (".json", ".png", ".csv", ".npz", ".md", ".gif")
_DEFERRED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class OutputError(Exception):
    """An ``--out`` that cannot take the output set, or is being written by another run."""


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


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


def _foreign(out: Path) -> list[str]:
    """Entries of the existing directory ``out`` that plan.py does not write."""
    return sorted(
        e.name
        for e in os.scandir(out)
        if not (e.is_file(follow_symlinks=False) and e.name.endswith(OUTPUT_SUFFIXES))
    )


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
        self.committed = False

    @classmethod
    @contextmanager
    def open(cls, out: str | Path) -> Iterator[OutputSet]:
        """Check ``out``, lock it, clean up after a crashed run and make the staging directory.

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
            fd = cls._take_lock(lock, shown)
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
                self._recover()
                staging.mkdir()
            except OSError as exc:
                raise OutputError(f"--out {shown}: cannot write there: {exc.strerror}") from None
            yield self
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
        if path.exists():
            if not path.is_dir():
                raise OutputError(f"--out {shown} exists and is not a directory")
            foreign = _foreign(path)
            if foreign:
                raise OutputError(
                    f"--out {shown} holds files plan.py does not write ({', '.join(foreign[:3])}"
                    f"{', …' if len(foreign) > 3 else ''}); give a new or empty directory"
                )
            return
        existing = next(p for p in path.parents if p.exists())
        if not existing.is_dir():
            raise OutputError(f"--out {shown} is under {existing}, which is not a directory")

    @staticmethod
    def _take_lock(lock: Path, shown: str) -> int:
        """An exclusive flock on ``lock`` (created if missing); OutputError if another run has it.

        The holder removes the file on release, so after taking the lock the file
        must still be the one opened; otherwise open the new one and try again.
        """
        while True:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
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
                return fd
            os.close(fd)

    def _recover(self) -> None:
        """Undo what a crashed run left: a staging directory, or the old set moved aside."""
        if self.staging.exists():
            shutil.rmtree(self.staging)
        if self._old.exists():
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
        names = sorted(os.listdir(self.staging))
        try:
            for name in names:
                _fsync(self.staging / name)
            _fsync(self.staging)
            with _signals_deferred():
                if not self.out.exists():
                    os.rename(self.staging, self.out)
                    old = None
                elif _exchange(self.staging, self.out):
                    old = self.staging
                else:
                    os.rename(self.out, self._old)
                    try:
                        os.rename(self.staging, self.out)
                    except OSError:
                        os.rename(self._old, self.out)
                        raise
                    old = self._old
                self.committed = True
                _fsync(self.out.parent)
        except OSError as exc:
            raise OutputError(f"--out {self.out}: cannot write the outputs: {exc}") from None
        if old is not None:
            shutil.rmtree(old)
        return [self.out / name for name in names]

    def _close(self) -> None:
        """Discard the staging directory (or the old set an interrupted commit left), unlock."""
        try:
            for leftover in (self.staging, self._old) if self.committed else (self.staging,):
                if leftover.exists():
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
