"""MkDocs hook: fills the generated parts of the pages from the code of this checkout.

A page marks each generated part with an HTML comment; the tables come from
:mod:`planner.app.reference`, so a key, default or flag cannot drift from the
code that reads it:

- ``<!-- coopnav:scenario-keys -->``: every key of a scenario file;
- ``<!-- coopnav:planner-keys -->``: every planner's ``[planners.NAME]`` keys;
- ``<!-- coopnav:help -->``, ``<!-- coopnav:help COMMAND -->``: ``coopnav [COMMAND] --help``.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

# The site documents this checkout, whichever coopnav is installed.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

_MARK = re.compile(r"<!-- coopnav:(scenario-keys|planner-keys|help)(?: ([a-z-]+))? -->")


def _fill(match: re.Match[str]) -> str:
    from planner.app import reference

    what, arg = match.group(1), match.group(2)
    if what == "scenario-keys":
        return reference.scenario_table()
    if what == "planner-keys":
        return reference.planner_tables()
    os.environ["COLUMNS"] = "88"  # argparse wraps to the terminal: fix the width
    return "```text\n" + reference.command_help(arg or "").rstrip() + "\n```"


def on_page_markdown(markdown: str, **_: object) -> str:
    """Replace every marker of the page by its generated Markdown."""
    return _MARK.sub(_fill, markdown)
