"""Typed reading of parsed TOML tables; every error names the source and the dotted key.

The scenario's own tables (:mod:`planner.problem.scenario`), the planners'
``[planners.<name>]`` tables (:mod:`planner.problem.params`) and the replay's
noise tables (:class:`estimation.datasets.replay.ReplayNoise`) are read through
:class:`Table`, so a value is checked by one rule and reported in one style, e.g.
``run.toml: noise.sigma_range: expected a positive finite number, got -1.0``.
It sits in :mod:`estimation` (the lowest layer) so that both sides read through it;
:mod:`planner.problem.tables` is the planner's name for it.
"""

from __future__ import annotations

import math
import sys
import tomllib
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from estimation.sensors import sigma_problem


class ScenarioError(ValueError):
    """A scenario file or preset is malformed; the message names the file and the key."""


def read_toml(path: Path, shown: str, error: type[ScenarioError] = ScenarioError) -> dict[str, Any]:
    """The TOML mapping of the file ``path``; every failure is one ``error`` naming ``shown``.

    Invalid TOML (also nesting too deep for the parser: a ``RecursionError`` in
    ``tomllib``), a file that is not UTF-8 text, or one that cannot be read.
    """
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{shown}: invalid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{shown}: invalid TOML: values nested too deeply") from None
    except UnicodeDecodeError as exc:  # TOML is UTF-8: a binary or Latin-1 file
        raise error(
            f"{shown}: not a UTF-8 text file (byte {exc.object[exc.start]:#04x} at offset "
            f"{exc.start}); TOML files are UTF-8"
        ) from None
    except OSError as exc:
        raise error(f"{shown}: cannot read: {exc.strerror}") from None


def _what(value: Any) -> str:
    """``type value`` as it appears in messages, e.g. ``str 'abc'``."""
    return f"{type(value).__name__} {value!r}"


@dataclass(frozen=True)
class Table:
    """One parsed TOML table and where it sits in its file.

    Attributes
    ----------
    data : mapping
        The table's keys and values.
    source : str
        File path or ``preset:<name>``, the first part of every message.
    path : str
        Dotted key of the table itself (``""`` for the top level), e.g. ``vehicles[0]``.
    """

    data: Mapping[str, Any]
    source: str
    path: str = ""

    @classmethod
    def of(cls, value: Any, source: str, path: str, allowed: Collection[str]) -> Table:
        """``value`` as a table whose keys are all in ``allowed``.

        Raises
        ------
        ScenarioError
            ``value`` is not a table, or holds a key not in ``allowed``.
        """
        where = path or "<top>"
        if not isinstance(value, Mapping):
            raise ScenarioError(f"{source}: {where}: expected a table, got {type(value).__name__}")
        table = cls(value, source, path)
        for key in value:
            if key not in allowed:
                names = ", ".join(sorted(allowed)) or "none"
                raise table.fail(key, f"unknown key (allowed: {names})")
        return table

    # ------------------------------------------------------------------ keys and errors
    def key(self, name: str) -> str:
        """Dotted key of ``name`` in this table (``name`` may carry an index, ``x[0]``)."""
        return f"{self.path}.{name}" if self.path else name

    def fail(self, name: str, message: str) -> ScenarioError:
        """The error for key ``name`` of this table (``""``: the table itself)."""
        where = self.key(name) if name else self.path
        return ScenarioError(
            f"{self.source}: {where}: {message}" if where else f"{self.source}: {message}"
        )

    def __contains__(self, name: str) -> bool:
        return name in self.data

    # ------------------------------------------------------------------ nested tables
    def table(self, name: str, allowed: Collection[str]) -> Table:
        """The sub-table ``[path.name]`` (empty when absent)."""
        return Table.of(self.data.get(name, {}), self.source, self.key(name), allowed)

    def tables(self, name: str, allowed: Collection[str]) -> list[Table]:
        """The array of tables ``[[path.name]]`` (empty when absent)."""
        value = self.data.get(name, [])
        if not isinstance(value, list):
            got = f"{type(value).__name__} {value!r}"
            raise self.fail(name, f"expected an array of [[{name}]] tables, got {got}")
        return [
            Table.of(v, self.source, f"{self.key(name)}[{i}]", allowed) for i, v in enumerate(value)
        ]

    # ------------------------------------------------------------------ values
    def require(self, name: str) -> Any:
        """The value of ``name``; a missing key is an error."""
        if name not in self.data:
            raise self.fail(name, "missing")
        return self.data[name]

    def number(
        self, name: str, default: float, *, positive: bool = False, nonnegative: bool = False
    ) -> float:
        """A finite number (``default`` when absent); optionally > 0 or ≥ 0."""
        if name not in self.data:
            return default
        return self._number(self.data[name], name, positive=positive, nonnegative=nonnegative)

    def sigma(self, name: str, default: float) -> float:
        """A noise standard deviation (``default`` when absent).

        Positive, finite, with a float64 square: :func:`estimation.sensors.sigma_problem`,
        and that square a normal float64 (≥ 2.2e-308), so that its inverse is finite.
        Every sigma of a scenario (``[noise]``, ``[[beacons]]``) is read here; the
        physical limits over the horizon follow in
        :func:`planner.problem.scenario.check_noise`.
        """
        value = self.number(name, default, positive=True)
        problem = sigma_problem(value)
        if problem is None and value * value < sys.float_info.min:
            # a subnormal variance: its inverse, the information R⁻¹, is not finite
            # (1e-160 passed and failed after planning); sigma_problem should say so
            problem = (
                "expected sigma whose square is a normal float64, at least "
                f"{math.sqrt(sys.float_info.min):.3g}, got {value!r}"
            )
        if problem is not None:
            raise self.fail(name, problem)
        return value

    def integer(self, name: str, default: int) -> int:
        """A whole number (``default`` when absent); ``3.0`` is accepted as ``3``."""
        if name not in self.data:
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(name, f"expected an integer, got {_what(value)}")
        if not (math.isfinite(value) and value == int(value)):
            raise self.fail(name, f"expected an integer, got {_what(value)}")
        return int(value)

    def boolean(self, name: str, default: bool) -> bool:
        """``true`` or ``false`` (``default`` when absent)."""
        value = self.data.get(name, default)
        if not isinstance(value, bool):
            raise self.fail(name, f"expected true or false, got {_what(value)}")
        return value

    def string(self, name: str, default: str, choices: Collection[str] | None = None) -> str:
        """A string (``default`` when absent), one of ``choices`` if given."""
        value = self.data.get(name, default)
        if not isinstance(value, str):
            raise self.fail(name, f"expected a string, got {_what(value)}")
        if choices is not None and value not in choices:
            raise self.fail(name, f"expected one of {', '.join(map(repr, choices))}, got {value!r}")
        return value

    def vector(
        self, name: str, default: tuple[float, ...], length: int | None
    ) -> tuple[float, ...]:
        """A list of ``length`` finite numbers (any length for ``None``); ``default`` if absent."""
        if name not in self.data:
            return default
        return self.vector_value(self.data[name], name, length)

    def vector_value(self, value: Any, name: str, length: int | None) -> tuple[float, ...]:
        """:meth:`vector` of a value found under ``name`` (e.g. one vertex of a polygon)."""
        if not isinstance(value, list) or (length is not None and len(value) != length):
            want = f"a list of {length} numbers" if length is not None else "a list of numbers"
            raise self.fail(name, f"expected {want}, got {value!r}")
        return tuple(self._number(v, f"{name}[{i}]") for i, v in enumerate(value))

    def _number(
        self, value: Any, name: str, *, positive: bool = False, nonnegative: bool = False
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(name, f"expected a number, got {_what(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(name, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(name, f"expected a positive finite number, got {value!r}")
        if nonnegative and value < 0:
            raise self.fail(name, f"expected a non-negative finite number, got {value!r}")
        return value
