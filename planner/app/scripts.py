"""The public toolkit of command-line scripts built on coopnav (``examples/``, your own).

The same rules as ``plan.py``, under public names, so that a script does not
reach into the CLI module:

- :class:`OneLineParser` — ``argparse`` whose usage errors are one line (exit 2);
- :func:`positive_int`, :func:`positive_float` — argument types with one-line errors;
- :func:`exit_code` — a body's exit code: a known bad input is one ``error:`` line
  and :data:`EXIT_BAD_INPUT`, Ctrl-C :data:`EXIT_INTERRUPTED`;
- :data:`EXIT_OK`, :data:`EXIT_NO_PLAN`, :data:`EXIT_BAD_INPUT`, :data:`EXIT_INTERRUPTED`;
- :func:`no_plan_message` — the one line for a planner that found no plan.

Writing a set of outputs at once is :class:`planner.app.output.OutputSet`; the
study helpers (a reference plan, gaps, strict JSON) are :mod:`planner.app.studies`.
"""

from planner.app.cli import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NO_PLAN,
    EXIT_OK,
    KNOWN_ERRORS,
    OneLineParser,
    exit_code,
    no_plan_message,
    positive_float,
    positive_int,
)

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED",
    "EXIT_NO_PLAN",
    "EXIT_OK",
    "KNOWN_ERRORS",
    "OneLineParser",
    "exit_code",
    "no_plan_message",
    "positive_float",
    "positive_int",
]
