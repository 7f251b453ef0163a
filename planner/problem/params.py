"""The one typed reader of ``[planners.<name>]`` tables.

Every planner (family, tree planner, OMPL baseline) declares its parameters as a
frozen dataclass whose fields carry defaults and type annotations; its
``__post_init__`` checks ranges and raises ``ValueError``.  :func:`read_params`
turns a table into that dataclass, checking each key against the fields and
each value against the field's type, and every failure becomes one
:class:`~planner.problem.scenario.ScenarioError` line naming the table and key,
for example ``run.toml: planners.ompl-rrt.max_iterations: expected an integer,
got 'abc'``.

Supported field types: ``int``, ``float``, ``str``, ``bool`` and tuples of
floats (``tuple[float, ...]`` for any length, ``tuple[float, float]`` for a fixed
one).  A field whose metadata has ``choices`` accepts only those strings.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from planner.problem.scenario import Scenario, ScenarioError

T = TypeVar("T")


def _kind(annotation: Any) -> tuple[str, int | None]:
    """``("int" | "float" | "str" | "bool" | "floats", fixed length or None)``."""
    if isinstance(annotation, str):  # postponed annotations (from __future__ import annotations)
        text = annotation.replace(" ", "")
        if text in ("int", "float", "str", "bool"):
            return text, None
        if text.startswith("tuple[float"):
            if text.endswith(",...]"):
                return "floats", None
            return "floats", text.count("float")
        raise TypeError(f"unsupported parameter type {annotation!r}")
    if annotation in (int, float, str, bool):
        return annotation.__name__, None
    if typing.get_origin(annotation) is tuple:
        args = typing.get_args(annotation)
        if args and all(a is float for a in args if a is not Ellipsis):
            return "floats", None if Ellipsis in args else len(args)
    raise TypeError(f"unsupported parameter type {annotation!r}")


def _convert(value: Any, kind: str, length: int | None, choices: tuple | None) -> Any:
    """``value`` as ``kind``; raises ``ValueError`` with what was expected and what came."""
    if kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"expected true or false, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ValueError(f"expected a string, got {value!r}")
        if choices is not None and value not in choices:
            raise ValueError(f"expected one of {', '.join(map(repr, choices))}, got {value!r}")
        return value
    if kind == "floats":
        want = f"a list of {length} numbers" if length else "a list of numbers"
        if not isinstance(value, list | tuple) or (length is not None and len(value) != length):
            raise ValueError(f"expected {want}, got {value!r}")
        return tuple(_number(v, "float", want) for v in value)
    return _number(value, kind, "an integer" if kind == "int" else "a number")


def _number(value: Any, kind: str, want: str) -> int | float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"expected {want}, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"expected a finite number, got {value!r}")
    if kind == "int":
        if value != int(value):
            raise ValueError(f"expected an integer, got {value!r}")
        return int(value)
    return float(value)


def parameter_names(cls: type) -> list[str]:
    """The keys a ``[planners.<name>]`` table for ``cls`` may hold."""
    return [f.name for f in dataclasses.fields(cls)]


def read_params(cls: type[T], table: Mapping[str, Any], where: str) -> T:
    """Build parameters ``cls`` from a parsed table; errors name ``where`` and the key.

    Parameters
    ----------
    cls : dataclass type
        The planner's parameters (defaults for every field).
    table : mapping
        The ``[planners.<name>]`` table (possibly empty).
    where : str
        Prefix of error messages, e.g. ``"run.toml: planners.rrt-cost"``.

    Raises
    ------
    ScenarioError
        Unknown key, wrong type, or a value the dataclass rejects.
    """
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kw: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            allowed = ", ".join(fields) if fields else "none"
            raise ScenarioError(f"{where}.{key}: unknown key (allowed: {allowed})")
        f = fields[key]
        kind, length = _kind(f.type)
        try:
            kw[key] = _convert(value, kind, length, f.metadata.get("choices"))
        except ValueError as exc:
            raise ScenarioError(f"{where}.{key}: {exc}") from None
    try:
        return cls(**kw)
    except ValueError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def scenario_params(cls: type[T], scenario: Scenario, planner: str) -> T:
    """:func:`read_params` of the scenario's ``[planners.<planner>]`` table."""
    where = f"{scenario.source}: planners.{planner}"
    return read_params(cls, scenario.planner_params(planner), where)
