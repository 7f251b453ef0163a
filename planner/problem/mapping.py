"""A scenario as its TOML-shaped mapping, and dotted-key overrides of that mapping.

:func:`scenario_to_mapping` is the inverse of
:func:`~planner.problem.scenario.scenario_from_dict`: it writes every field of a
:class:`~planner.problem.scenario.Scenario` in the file's own shape (top-level
scalars, ``[noise]``, ``[sensors]``, ``[[vehicles]]``, ``[[links]]`` with 1-based
pairs, ``[[beacons]]``, ``[workspace]``, ``[[obstacles]]``, ``initial_cov``,
``[planners.*]``), so that for every valid scenario ``s``::

    scenario_from_dict(scenario_to_mapping(s), s.source) == s

:func:`with_overrides` changes values of such a mapping by dotted keys, the keys
the scenario's own messages use (``noise.sigma_turn_rate``, ``vehicles[1].start``,
``planners.rrt-cost.max_iterations``).  It only places values; the scenario
reader validates the result (one rule, one parser)::

    data = with_overrides(scenario_to_mapping(load_scenario("thesis")),
                          {"noise.sigma_turn_rate": 0.004, "vehicles[1].start": [0, 600, 0]})
    scenario = scenario_from_dict(data, "preset:thesis")

A key must name a value the mapping already has (the full mapping of
:func:`scenario_to_mapping` has every field, defaults included), a whole top-level
field (``initial_cov``, ``beacons``, ``links``, ``obstacles`` may be absent), or a
key anywhere under ``planners.`` (free-form tables the registry checks).  So a
misspelt key fails here, naming it, before any work.
"""

from __future__ import annotations

import copy
import re
from dataclasses import asdict, fields
from typing import Any

from planner.problem.scenario import Scenario
from planner.problem.tables import ScenarioError

__all__ = ["TOP_KEYS", "OverrideError", "parse_key", "scenario_to_mapping", "with_overrides"]

#: Keys of the top-level table: the fields of :class:`Scenario` but ``source``
#: (where the mapping came from, not part of it).
TOP_KEYS = tuple(f.name for f in fields(Scenario) if f.name != "source")
#: Tables whose keys are free-form here (checked by the registry's params readers).
_FREE = "planners"

_SEGMENT = re.compile(r"^(?P<name>[A-Za-z_][A-Za-z0-9_-]*)(?:\[(?P<index>\d+)\])?$")


class OverrideError(ScenarioError):
    """A dotted override key that does not name a place in the scenario mapping."""


def _vehicle(v) -> dict[str, Any]:
    """One ``[[vehicles]]`` table: ``model`` and ``altitude`` only where not the default."""
    out: dict[str, Any] = {"start": list(v.start), "goal": list(v.goal)}
    if v.model != "unicycle":
        out["model"] = v.model
    if v.altitude != 0.0:
        out["altitude"] = v.altitude
    return out


def scenario_to_mapping(scenario: Scenario) -> dict[str, Any]:
    """The TOML-shaped mapping of ``scenario``, every field written (defaults included).

    ``[[links]]``, ``[[beacons]]``, ``[[obstacles]]``, ``initial_cov`` and
    ``[planners.*]`` are written only when the scenario has them (``links = ()``
    means every pair, which is what a file without ``[[links]]`` gives); a link's
    ``max_range`` only when it is set.  ``source`` is not part of the mapping: pass
    it to :func:`~planner.problem.scenario.scenario_from_dict`.

    Returns
    -------
    dict
        Plain Python values (``float``, ``str``, lists and dicts): a fresh copy,
        sharing nothing with ``scenario``.
    """
    s = scenario
    out: dict[str, Any] = {
        "name": s.name,
        "dt": s.dt,
        "horizon": s.horizon,
        "speed": s.speed,
        "max_turn_rate": s.max_turn_rate,
        "goal_tolerance": s.goal_tolerance,
        "min_separation": s.min_separation,
        "noise": asdict(s.noise),
        "sensors": {"measurements": list(s.sensors.measurements), "max_range": s.sensors.max_range},
        "vehicles": [_vehicle(v) for v in s.vehicles],
        "workspace": {"x": list(s.workspace[0]), "y": list(s.workspace[1])},
    }
    if not s.is_planar:  # the 3-D keys, written for a team with airplanes
        out["max_pitch"] = s.max_pitch
        out["workspace"]["z"] = list(s.altitude_range)
    if s.links:
        out["links"] = [
            {"pair": [i + 1, j + 1]} | ({} if k.max_range is None else {"max_range": k.max_range})
            for k in s.links
            for i, j in (k.pair,)
        ]
    if s.beacons:
        out["beacons"] = [
            {"position": list(b.position), "max_range": b.max_range, "sigma_range": b.sigma_range}
            for b in s.beacons
        ]
    if s.obstacles:
        heights = s.obstacle_heights or (None,) * len(s.obstacles)
        out["obstacles"] = [
            {"polygon": [list(p) for p in poly]} | ({} if z is None else {"z": list(z)})
            for poly, z in zip(s.obstacles, heights, strict=True)
        ]
    if s.initial_cov is not None:
        out["initial_cov"] = list(s.initial_cov)
    if s.filter_kind != "ekf":
        out["filter"] = {"kind": s.filter_kind}
    if s.planners:
        out["planners"] = copy.deepcopy({k: dict(v) for k, v in s.planners.items()})
    return out


def parse_key(key: str) -> list[tuple[str, int | None]]:
    """``"vehicles[1].start"`` → ``[("vehicles", 1), ("start", None)]``.

    Raises
    ------
    OverrideError
        A key that is not dot-separated ``name`` or ``name[i]`` segments.
    """
    if not isinstance(key, str) or not key:
        raise OverrideError(f"{key!r}: expected a dotted key such as noise.sigma_turn_rate")
    out = []
    for part in key.split("."):
        m = _SEGMENT.match(part)
        if m is None:
            raise OverrideError(
                f"{key}: bad segment {part!r} (expected name or name[index], e.g. vehicles[1])"
            )
        index = m.group("index")
        out.append((m.group("name"), None if index is None else int(index)))
    return out


def with_overrides(mapping: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``mapping`` with each dotted key of ``overrides`` set to its value.

    Parameters
    ----------
    mapping : dict
        A scenario mapping (:func:`scenario_to_mapping`, or a parsed TOML file).
    overrides : dict
        Dotted key → value, applied in order, e.g. ``{"noise.sigma_turn_rate": 0.004,
        "vehicles[1].goal": [4000.0, 600.0]}``.  Values are placed as given (copied);
        the scenario reader checks them.

    Returns
    -------
    dict
        The new mapping; ``mapping`` is not changed.

    Raises
    ------
    OverrideError
        One line naming the key: a malformed key, an unknown top-level key, an index
        past the end of an array of tables, a segment that indexes a table or looks
        into a value, or a key that the table does not have (outside ``planners``).
    """
    out = copy.deepcopy(mapping)
    for key, value in overrides.items():
        _set(out, key, copy.deepcopy(value))
    return out


def _set(data: dict[str, Any], key: str, value: Any) -> None:
    path = parse_key(key)
    top = path[0][0]
    if top not in TOP_KEYS:
        raise OverrideError(f"{key}: unknown top-level key {top!r} (known: {', '.join(TOP_KEYS)})")
    node: Any = data
    done: list[str] = []
    for depth, (name, index) in enumerate(path):
        last = depth == len(path) - 1
        here = ".".join(done + [name])
        free = top == _FREE and depth > 0
        if isinstance(node, list):
            raise OverrideError(
                f"{key}: {'.'.join(done)} is an array of tables; index it, e.g. {done[-1]}[0]"
            )
        if not isinstance(node, dict):
            raise OverrideError(f"{key}: {'.'.join(done)} is a value, not a table")
        if name not in node:
            # A whole top-level field, or anything under planners, may be new.
            if not (depth == 0 or free):
                known = ", ".join(sorted(node)) or "none"
                raise OverrideError(f"{key}: no key {name!r} in {'.'.join(done)} (keys: {known})")
            if index is not None:
                raise OverrideError(f"{key}: {here} is absent; set the whole array {name}")
            if last:
                node[name] = value
                return
            node[name] = {}
        if index is None:
            if last:
                node[name] = value
                return
            node = node[name]
            done.append(name)
            continue
        items = node[name]
        if not isinstance(items, list):
            raise OverrideError(f"{key}: {here} is not an array of tables")
        if index >= len(items):
            raise OverrideError(
                f"{key}: index {index} out of range ({here.rsplit('.', 1)[-1]} has "
                f"{len(items)} entries, indices 0 to {len(items) - 1})"
            )
        if last:
            items[index] = value
            return
        node = items[index]
        done.append(f"{name}[{index}]")
