"""coopnav's log: the ``coopnav`` logger, its command-line flags, and OMPL's messages in it.

Every command logs through ``logging.getLogger("coopnav")``.  OMPL writes its own
messages (``Error:``, ``Warning:``, ``Info:``, ``Debug:``) from C++; OMPL 2.0.1's
Python bindings cannot subclass ``ou.OutputHandler`` (it has no constructor), so
:func:`ompl_messages` points OMPL's ``OutputHandlerFile`` at a private temporary
file, reads it as it grows, and re-logs each message through the
``coopnav.ompl`` logger at the matching level (``Error`` → ``ERROR``, ``Warning``
→ ``WARNING``, ...).  OMPL's own level follows the logger's, so a message the
logger would drop is never formatted, and ``--quiet`` (level ``error``) hides
OMPL's warnings too.  Each message becomes one line, ``ompl warning: <text>
(<file>:<line>)``; the documentation's "OMPL messages" page explains each one a
user can meet.

The default level is ``warning``; ``-v`` gives ``info``, ``-vv`` ``debug``,
``--log-level`` any of :data:`LEVELS`, and ``--quiet`` ``error``.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import re
import sys
import tempfile
import threading
from collections.abc import Iterator

__all__ = ["LEVELS", "LOGGER", "add_arguments", "configure", "level_of", "ompl_messages"]

LOGGER = logging.getLogger("coopnav")
#: ``--log-level`` names and their :mod:`logging` levels.
LEVELS = {
    "debug": logging.DEBUG,
    "info": logging.INFO,
    "warning": logging.WARNING,
    "error": logging.ERROR,
    "critical": logging.CRITICAL,
}
#: OMPL's message prefixes and the logging level each is re-logged at.
_OMPL_PREFIXES = {
    "Error": logging.ERROR,
    "Warning": logging.WARNING,
    "Info": logging.INFO,
    "Debug": logging.DEBUG,
}
_HEADER = re.compile(r"^(Error|Warning|Info|Debug):\s+(.*)$")
_WHERE = re.compile(r"^\s+at line (\d+) in (.*)$")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``-v`` / ``--verbose`` and ``--log-level`` to ``parser``."""
    group = parser.add_argument_group("log (coopnav's and OMPL's messages, on stderr)")
    group.add_argument(
        "-v", "--verbose", action="count", default=0,
        help="more log: -v info, -vv debug",
    )  # fmt: skip
    group.add_argument(
        "--log-level", choices=list(LEVELS), default=None,
        help="log level (default: warning; error with --quiet)",
    )  # fmt: skip


def level_of(args: argparse.Namespace) -> int:
    """The logging level the flags ask for: ``--log-level``, else ``-v``, else ``--quiet``."""
    if getattr(args, "log_level", None):
        return LEVELS[args.log_level]
    verbose = getattr(args, "verbose", 0) or 0
    if verbose:
        return logging.INFO if verbose == 1 else logging.DEBUG
    if getattr(args, "quiet", False):
        return logging.ERROR
    return logging.WARNING


class _Stderr(logging.Handler):
    """Writes to whatever ``sys.stderr`` is at the time (so captured output sees it)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(self.format(record) + "\n")
            sys.stderr.flush()
        except Exception:  # noqa: BLE001 - logging must never raise
            self.handleError(record)


class _Format(logging.Formatter):
    """``ompl warning: text`` for OMPL's messages, ``coopnav info: text`` for ours."""

    def format(self, record: logging.LogRecord) -> str:
        who = record.name.removeprefix("coopnav.") if record.name != "coopnav" else "coopnav"
        return f"{who} {record.levelname.lower()}: {record.getMessage()}"


def configure(level: int) -> None:
    """Send the ``coopnav`` logger's records at ``level`` and above to stderr, one line each.

    Called by the commands, not by the library: a program that imports coopnav
    configures logging itself.  Calling it again only changes the level.
    """
    LOGGER.setLevel(level)
    if not any(isinstance(h, _Stderr) for h in LOGGER.handlers):
        handler = _Stderr()
        handler.setFormatter(_Format())
        LOGGER.addHandler(handler)
        LOGGER.propagate = False


def _ompl_level(level: int):  # noqa: ANN202 - an ompl.util.LogLevel
    from ompl import util as ou

    if level <= logging.DEBUG:
        return ou.LOG_DEBUG
    if level <= logging.INFO:
        return ou.LOG_INFO
    if level <= logging.WARNING:
        return ou.LOG_WARN
    if level <= logging.ERROR:
        return ou.LOG_ERROR
    return ou.LOG_NONE


class _Reader:
    """Reads OMPL's log file as it grows and re-logs each complete message."""

    def __init__(self, path: str, logger: logging.Logger) -> None:
        self._file = open(path, encoding="utf-8", errors="replace")  # noqa: SIM115
        self._logger = logger
        self._partial = ""
        self._pending: tuple[int, str] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="coopnav-ompl-log", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.1):
            self.read()

    def read(self) -> None:
        """Log every message completed since the last read."""
        text = self._partial + self._file.read()
        *lines, self._partial = text.split("\n")
        for line in lines:
            header = _HEADER.match(line)
            where = _WHERE.match(line)
            if header:
                self._flush()
                self._pending = (_OMPL_PREFIXES[header.group(1)], header.group(2).strip())
            elif where and self._pending is not None:
                level, message = self._pending
                name = os.path.basename(where.group(2).strip())
                self._pending = (level, f"{message} ({name}:{where.group(1)})")
            elif line.strip() and self._pending is not None:
                level, message = self._pending
                self._pending = (level, f"{message} {line.strip()}")
        if not lines:  # nothing new this time: the last message is complete
            self._flush()

    def _flush(self) -> None:
        if self._pending is not None:
            level, message = self._pending
            self._pending = None
            self._logger.log(level, message)

    def stop(self) -> None:
        """Stop the thread, log what is left and close the file."""
        self._stop.set()
        self._thread.join()
        self._partial += "\n"
        self.read()
        self._flush()
        self._file.close()


@contextlib.contextmanager
def ompl_messages() -> Iterator[None]:
    """Within the block, OMPL's messages go to the ``coopnav.ompl`` logger (module docstring).

    OMPL's level is set from the logger's effective level on entry; on exit the
    previous OMPL output handler is restored and every remaining message is logged.
    """
    from ompl import util as ou

    # planner.space sets OMPL's level when it is first imported: import it first,
    # so that the level set here is the one in force.
    import planner.space.state_space  # noqa: F401

    logger = LOGGER.getChild("ompl")
    fd, path = tempfile.mkstemp(prefix="coopnav-ompl-", suffix=".log")
    os.close(fd)
    previous = ou.getLogLevel()
    handler = ou.OutputHandlerFile(path)
    ou.useOutputHandler(handler)
    ou.setLogLevel(_ompl_level(logger.getEffectiveLevel()))
    reader = _Reader(path, logger)
    reader.start()
    try:
        yield
    finally:
        ou.restorePreviousOutputHandler()
        ou.setLogLevel(previous)
        del handler  # closes OMPL's file
        reader.stop()
        os.unlink(path)
