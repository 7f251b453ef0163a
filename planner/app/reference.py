"""The reference tables of the documentation, generated from the code that reads the input.

The documentation site (``mkdocs.yml``, ``docs/hooks.py``) replaces markers in its
pages with these tables when it is built, so they cannot drift from the code:

- :func:`scenario_table`: every key of a scenario file, with its unit, its default
  (read from :class:`~planner.problem.scenario.Scenario` and its parts) and its
  limits;
- :func:`planner_tables`: every registered planner's ``[planners.<name>]`` keys,
  from the planner's parameter dataclass (type, default, choices, and the
  description in its docstring);
- :func:`command_help`: a command's ``--help``, defaults included.

:data:`SCENARIO_KEYS` is written here once; the tests check that it lists exactly
the keys the scenario reader accepts (they record what the reader allows), so a key
added to the reader without its line here fails the tests.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import io
import re
from dataclasses import dataclass
from typing import Any

from planner import registry
from planner.problem.mapping import scenario_to_mapping
from planner.problem.params import field_types
from planner.problem.scenario import (
    MAX_HORIZON_STEPS,
    MAX_VEHICLES,
    MEASUREMENT_KINDS,
    MIN_VEHICLES,
    PRESETS,
)

__all__ = ["SCENARIO_KEYS", "KeyDoc", "command_help", "planner_tables", "scenario_table"]

_POSITIVE = "> 0, finite"
_SIGMA = "> 0, finite, its square a positive finite float64 (about 1e-154 to 1e154)"


@dataclass(frozen=True)
class KeyDoc:
    """One key of the scenario file.

    Attributes
    ----------
    key : str
        Dotted key as the error messages name it; ``[]`` stands for an index.
    unit : str
        Unit, ``""`` for none.
    meaning : str
        What it sets.
    limits : str
        What the reader accepts besides the type.
    default : str or None
        The default as text; ``None``: read from the thesis preset's mapping.
    """

    key: str
    unit: str
    meaning: str
    limits: str
    default: str | None = None


#: Every key of a scenario file, in the order of the page.
SCENARIO_KEYS: tuple[KeyDoc, ...] = (
    KeyDoc("name", "", "identifier written to the outputs", "non-empty string", "the file's stem"),
    KeyDoc(
        "dt",
        "s",
        "time step of simulation, filter and plans",
        f"{_POSITIVE}; < horizon; at most {MAX_HORIZON_STEPS} steps in the horizon",
    ),
    KeyDoc(
        "horizon",
        "s",
        "deadline by which every vehicle must arrive",
        f"{_POSITIVE}; a whole number of dt steps; every vehicle's straight line to its "
        "goal disk fits in it",
    ),
    KeyDoc(
        "speed", "m/s", "the vehicles' common speed", f"{_POSITIVE}; speed × dt ≤ goal_tolerance"
    ),
    KeyDoc(
        "max_turn_rate",
        "rad/s",
        "turn-rate limit; Dubins radius = speed / max_turn_rate",
        _POSITIVE,
    ),
    KeyDoc(
        "max_pitch",
        "rad",
        "pitch limit γ of the airplanes: |climb rate| ≤ speed × sin γ",
        "a number in (0, π/2)",
        "0.349 (20°)",
    ),
    KeyDoc(
        "goal_tolerance",
        "m",
        "a vehicle has arrived within this distance of its goal (a sphere for an airplane)",
        _POSITIVE,
    ),
    KeyDoc(
        "min_separation",
        "m",
        "every pair of vehicles keeps at least this distance (exactly this is allowed)",
        "≥ 0, finite; starts this far apart; goal disks that allow it",
    ),
    KeyDoc(
        "initial_cov",
        "m², m², rad² per vehicle",
        "diagonal of the initial estimate covariance P0, one value per state entry "
        "(3 per unicycle; 4 per airplane: m², m², m², rad²)",
        "numbers ≥ 0, one per state entry",
        "absent: the initial state is known exactly",
    ),
    KeyDoc("noise.sigma_speed", "m/s", "speed odometry noise σv", _SIGMA),
    KeyDoc("noise.sigma_turn_rate", "rad/s", "turn-rate odometry noise σω", _SIGMA),
    KeyDoc("noise.sigma_range", "m", "inter-vehicle range noise σρ", _SIGMA),
    KeyDoc("noise.sigma_bearing", "rad", "relative bearing noise σβ", _SIGMA),
    KeyDoc(
        "noise.sigma_compass",
        "rad",
        'compass noise (each vehicle\'s absolute heading), when measurements lists "compass"',
        _SIGMA,
    ),
    KeyDoc(
        "noise.sigma_relative_heading",
        "rad",
        'relative heading θj − θi noise of every link, when measurements lists "relative_heading"',
        _SIGMA,
    ),
    KeyDoc("noise.sigma_climb_rate", "m/s", "climb-rate odometry noise of an airplane", _SIGMA),
    KeyDoc(
        "noise.sigma_altimeter",
        "m",
        'barometric altimeter noise of every airplane, when measurements lists "altimeter"',
        _SIGMA,
    ),
    KeyDoc(
        "filter",
        "",
        "the [filter] table: which registered filter every engine runs",
        "a table",
        "absent: the EKF",
    ),
    KeyDoc(
        "filter.kind",
        "",
        "the registered filter (estimation.filters; plug-ins included)",
        "a registered filter name",
        '"ekf"',
    ),
    KeyDoc(
        "sensors.measurements",
        "",
        "inter-vehicle measurements of every link",
        'a list holding "range" and optionally '
        + ", ".join(f'"{k}"' for k in MEASUREMENT_KINDS if k != "range")
        + ", each once",
    ),
    KeyDoc(
        "sensors.max_range",
        "m",
        "measurements are taken while the true distance is ≤ this (the default of every link)",
        _POSITIVE,
    ),
    KeyDoc(
        "vehicles",
        "",
        f"{MIN_VEHICLES} to {MAX_VEHICLES} [[vehicles]] tables",
        f"{MIN_VEHICLES} to {MAX_VEHICLES} tables",
        "the thesis pair",
    ),
    KeyDoc(
        "vehicles[].model",
        "",
        'the vehicle model: "unicycle" or "dubins-airplane" (trajopt: unicycles only)',
        "a registered model name",
        '"unicycle"',
    ),
    KeyDoc(
        "vehicles[].start",
        "m, m, rad",
        "start state [x, y, heading] (an airplane: [x, y, z, heading])",
        "3 (4) finite numbers; in the workspace, outside every obstacle; starts "
        "min_separation apart",
        "required in each table",
    ),
    KeyDoc(
        "vehicles[].goal",
        "m",
        "goal position [x, y] (an airplane: [x, y, z], a goal sphere)",
        "2 (3) finite numbers; in the workspace, outside every obstacle",
        "required in each table",
    ),
    KeyDoc(
        "vehicles[].altitude",
        "m",
        "known, fixed altitude of a ground vehicle (the z of its 3-D ranges)",
        "a finite number; not for an airplane",
        "0",
    ),
    KeyDoc(
        "links",
        "",
        "which pairs measure range (and bearing); [[links]] tables",
        "at least one table if given",
        "absent: every pair",
    ),
    KeyDoc(
        "links[].pair",
        "",
        "the two vehicles, 1-based numbers [i, j]",
        "two different existing vehicles; each pair once ([2, 1] = [1, 2])",
        "required",
    ),
    KeyDoc(
        "links[].max_range",
        "m",
        "this pair measures while its distance is ≤ this",
        _POSITIVE,
        "sensors.max_range",
    ),
    KeyDoc("beacons", "", "beacons at known positions; [[beacons]] tables", "any number", "none"),
    KeyDoc(
        "beacons[].position",
        "m",
        "beacon position [x, y] or [x, y, z] (z default 0)",
        "2 or 3 finite numbers; outside every obstacle (may be outside the workspace)",
        "required",
    ),
    KeyDoc(
        "beacons[].max_range",
        "m",
        "a vehicle hears the beacon within this distance",
        _POSITIVE,
        "required",
    ),
    KeyDoc("beacons[].sigma_range", "m", "range noise of the beacon", _SIGMA, "required"),
    KeyDoc(
        "workspace.x", "m", "workspace bounds [xmin, xmax] (closed)", "2 finite numbers, min < max"
    ),
    KeyDoc(
        "workspace.y", "m", "workspace bounds [ymin, ymax] (closed)", "2 finite numbers, min < max"
    ),
    KeyDoc(
        "workspace.z",
        "m",
        "altitude bounds [zmin, zmax] of the airplanes (closed)",
        "2 finite numbers, min < max",
        "`[0, 3000]`",
    ),
    KeyDoc("obstacles", "", "obstacles; [[obstacles]] tables", "any number", "none"),
    KeyDoc(
        "obstacles[].polygon",
        "m",
        "vertices [[x, y], ...] of a closed polygon (its boundary is a collision)",
        "≥ 3 vertices; simple, positive area",
        "required",
    ),
    KeyDoc(
        "obstacles[].z",
        "m",
        "height range [lo, hi] of a prism over the polygon",
        "2 finite numbers, lo < hi",
        "absent: a wall of any height",
    ),
    KeyDoc(
        "planners",
        "",
        "per-planner parameters, one [planners.NAME] table per planner",
        "NAME a registered planner; keys as in the planner tables below",
        "none",
    ),
)


def _lookup(mapping: dict[str, Any], key: str) -> Any:
    value: Any = mapping
    for part in key.split("."):
        value = value[part]
    return value


def _text(value: Any) -> str:
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, tuple | list):
        return "`[" + ", ".join(_text(v).strip("`") for v in value) + "]`"
    if isinstance(value, float):
        return f"`{value:g}`"
    return f"`{value}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def scenario_table() -> str:
    """The Markdown table of :data:`SCENARIO_KEYS`, defaults read from the thesis preset."""
    thesis = scenario_to_mapping(PRESETS["thesis"]())
    lines = ["| key | unit | meaning | default | limits |", "|---|---|---|---|---|"]
    for doc in SCENARIO_KEYS:
        default = doc.default if doc.default is not None else _text(_lookup(thesis, doc.key))
        cells = (f"`{doc.key}`", doc.unit or "–", doc.meaning, default, doc.limits)
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def _attributes(cls: type) -> dict[str, str]:
    """The ``Attributes`` of a numpy docstring, name → description; a subclass's win."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        lines = (klass.__doc__ or "").splitlines()
        for i, line in enumerate(lines[:-1]):
            if line.strip() == "Attributes" and set(lines[i + 1].strip()) == {"-"}:
                break
        else:
            continue
        name = None
        for line in lines[i + 2 :]:
            if not line.strip():
                continue
            indent = len(line) - len(line.lstrip())
            head = re.match(r"^\s*(\w+) : ", line)
            if indent <= 4 and head:
                name = head.group(1)
                out[name] = ""
            elif indent > 4 and name:
                out[name] = (out[name] + " " + line.strip()).strip()
            else:
                break
    return out


_KINDS = {"float": "number", "int": "integer", "str": "string", "bool": "boolean",
          "tuple": "list of numbers"}  # fmt: skip


def _strip_roles(text: str) -> str:
    """Sphinx roles (``:func:`x```) as plain code spans."""
    return re.sub(r":\w+:`~?([^`]+)`", r"`\1`", text)


def planner_tables() -> str:
    """For every registered planner, the keys of its ``[planners.<name>]`` table."""
    parts = []
    for name in registry.names():
        entry = registry.entry(name)
        parts.append(f"### `[planners.{name}]`\n\n{entry.description}.\n")
        if entry.params is None:
            parts.append("No keys: the table must be empty.\n")
            continue
        described = _attributes(entry.params)
        types = field_types(entry.params)
        lines = ["| key | type | default | meaning |", "|---|---|---|---|"]
        for f in dataclasses.fields(entry.params):
            if f.default is not dataclasses.MISSING:
                default = _text(f.default)
            elif f.default_factory is not dataclasses.MISSING:
                default = _text(f.default_factory())
            else:
                default = "required"
            kind = getattr(types[f.name], "__name__", str(types[f.name]))
            kind = _KINDS.get(kind, kind)
            meaning = _strip_roles(described.get(f.name, ""))
            if "choices" in f.metadata:
                choices = f.metadata["choices"]
                choices = choices() if callable(choices) else choices
                meaning += " One of " + ", ".join(_text(c) for c in choices) + "."
            cells = (f"`{f.name}`", f"`{kind}`", default, meaning)
            lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
        parts.append("\n".join(lines) + "\n")
    return "\n".join(parts)


def command_help(command: str) -> str:
    """``coopnav COMMAND --help`` as text (``""`` for the top level, ``coopnav --help``)."""
    from planner.app import console

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer), contextlib.suppress(SystemExit):
        if command:
            module = importlib.import_module(console.COMMANDS[command][0])
            module.main(["--help"], prog=f"coopnav {command}")
        else:
            console.build_parser().parse_args(["--help"])
    return buffer.getvalue()
