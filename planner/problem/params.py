"""The one typed reader of ``[planners.<name>]`` tables.

Every planner (family, tree planner, OMPL baseline) declares its parameters as a
frozen dataclass whose fields carry defaults and type annotations; its
``__post_init__`` checks ranges and raises ``ValueError``.  :func:`read_params`
turns a table into that dataclass, checking each key against the fields and
each value against the field's type (through :class:`~planner.problem.tables.Table`,
the reader of every scenario table), and every failure becomes one
:class:`~planner.problem.tables.ScenarioError` line naming the table and key,
for example ``run.toml: planners.ompl-rrt.max_iterations: expected an integer,
got str 'abc'``.

Supported field types: ``int``, ``float``, ``str``, ``bool`` and tuples of
floats (``tuple[float, ...]`` for any length, ``tuple[float, float]`` for a fixed
one).  A ``str`` field whose metadata has ``choices`` (a collection, or a function
returning one, for choices only known later, such as the registered costs)
accepts only those strings.  A field whose metadata has ``table`` is a nested
table ``[planners.<name>.<field>]`` of any type: ``metadata["table"](Table)``
reads it (the value is the field's default when the table is absent); the cost of
a tree planner is one (:func:`planner.costs.cost_field`).
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from planner.problem.scenario import Scenario
from planner.problem.tables import Table

T = TypeVar("T")


def _float_tuple_length(annotation: Any) -> tuple[bool, int | None]:
    """``(is a tuple of floats, its fixed length or None for tuple[float, ...])``."""
    if typing.get_origin(annotation) is not tuple:
        return False, None
    args = typing.get_args(annotation)
    if not args or not all(a is float for a in args if a is not Ellipsis):
        return False, None
    return True, None if Ellipsis in args else len(args)


def field_types(cls: type) -> dict[str, Any]:
    """Field name → resolved type of a parameters dataclass; unsupported types are errors.

    Raises
    ------
    TypeError
        ``cls`` is not a dataclass, a field has no default, or its type is not one
        :func:`read_params` reads.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"expected a dataclass of planner parameters, got {cls!r}")
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if "table" in f.metadata:
            kind = dict
        elif kind not in (int, float, str, bool) and not _float_tuple_length(kind)[0]:
            raise TypeError(f"{cls.__name__}.{f.name}: unsupported parameter type {kind!r}")
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: a planner parameter needs a default")
        out[f.name] = kind
    return out


def parameter_names(cls: type) -> list[str]:
    """The keys a ``[planners.<name>]`` table for ``cls`` may hold."""
    return [f.name for f in dataclasses.fields(cls)]


def _read(table: Table, f: dataclasses.Field, kind: Any) -> Any:
    """Value of field ``f`` from ``table``, which holds the key."""
    default = f.default
    if f.default_factory is not dataclasses.MISSING:
        default = f.default_factory()
    if "table" in f.metadata:
        return f.metadata["table"](table.table(f.name, _anything()))
    if kind is bool:
        return table.boolean(f.name, default)
    if kind is str:
        choices = f.metadata.get("choices")
        return table.string(f.name, default, choices() if callable(choices) else choices)
    if kind is int:
        return table.integer(f.name, default)
    if kind is float:
        return table.number(f.name, default)
    return table.vector(f.name, default, _float_tuple_length(kind)[1])


class _anything:
    """Every key is allowed (a nested table's reader checks its own keys)."""

    def __contains__(self, key: object) -> bool:
        return True


def read_params(cls: type[T], table: Table | Mapping[str, Any], where: str = "") -> T:
    """Build parameters ``cls`` from a ``[planners.<name>]`` table; errors name file and key.

    Parameters
    ----------
    cls : dataclass type
        The planner's parameters (defaults for every field).
    table : Table or mapping
        The table (possibly empty): a :class:`~planner.problem.tables.Table` knows
        its file and dotted path (``Table(data, "run.toml", "planners.rrt-cost")``);
        a plain mapping of keyword parameters is reported under ``where``.
    where : str
        For a plain mapping: the start of its error messages, e.g.
        ``"make_planner(rrt-cost)"`` gives ``make_planner(rrt-cost): candidates: ...``.

    Raises
    ------
    ScenarioError
        Unknown key, wrong type, or a value the dataclass rejects.
    """
    types = field_types(cls)
    if not isinstance(table, Table):
        table = Table(table, where)
    table = Table.of(table.data, table.source, table.path, types)
    kw = {
        f.name: _read(table, f, types[f.name]) for f in dataclasses.fields(cls) if f.name in table
    }
    try:
        return cls(**kw)
    except ValueError as exc:
        raise table.fail("", str(exc)) from None


def planner_table(scenario: Scenario, planner: str) -> Table:
    """The scenario's ``[planners.<planner>]`` table (empty if absent)."""
    return Table(scenario.planner_params(planner), scenario.source, f"planners.{planner}")


def scenario_params(cls: type[T] | None, scenario: Scenario, planner: str) -> T | None:
    """:func:`read_params` of the scenario's ``[planners.<planner>]`` table.

    ``cls`` is ``None`` for a planner without parameters: then any key in its
    table is an error, and the result is ``None``.

    Raises
    ------
    ScenarioError
        Naming the file, the table and the key; also a value beyond a limit set by
        the scenario (the params' optional ``check_scenario(scenario)`` returns the
        key and why).  Before that check, the params' optional
        ``fit_scenario(scenario, given_keys)`` may fit the defaults the table left
        to the scenario (a tree planner's ``edge_time`` to a short horizon).
    """
    table = planner_table(scenario, planner)
    if cls is None:
        Table.of(table.data, table.source, table.path, ())
        return None
    params = read_params(cls, table)
    fit = getattr(params, "fit_scenario", None)  # defaults that depend on the scenario
    if fit is not None:
        params = fit(scenario, set(table.data))
    check = getattr(params, "check_scenario", None)  # limits that depend on the scenario
    problem = None if check is None else check(scenario)
    if problem is not None:
        raise table.fail(*problem)
    return params
