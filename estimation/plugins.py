"""Parts from other installed packages: the one discovery of coopnav's entry points.

A package adds a part by declaring an entry point in one of the groups of
:data:`GROUPS` (its ``pyproject.toml``)::

    [project.entry-points."coopnav.costs"]
    rms = "my_costs:RmsCost"

:func:`discover` loads every entry point of a group the first time it is asked
(``importlib.metadata``), once per process, and hands back name → object; each
registry (planners, costs, vehicle models, sensors, filters) calls it and adds
the objects as its own kind of part.  A plug-in that fails to import, or that
takes the name of a built-in part, is a :class:`PluginError` (a ``ValueError``)
of one line naming the group, the entry point and the package that declares it.
"""

from __future__ import annotations

from collections.abc import Iterable
from importlib import metadata

#: The entry-point groups coopnav reads, one per kind of part.
GROUPS = (
    "coopnav.planners",
    "coopnav.models",
    "coopnav.sensors",
    "coopnav.filters",
    "coopnav.costs",
)


class PluginError(ValueError):
    """A plug-in that cannot be used (one line naming its entry point and package)."""


#: group → (name → loaded object, name → its entry point).
_LOADED: dict[str, tuple[dict[str, object], dict[str, metadata.EntryPoint]]] = {}


def _package(point: metadata.EntryPoint) -> str:
    """The distribution that declares ``point`` (``?`` when unknown)."""
    dist = getattr(point, "dist", None)
    return dist.name if dist is not None else "?"


def _where(group: str, point: metadata.EntryPoint) -> str:
    return f"{group} entry point {point.name!r} = {point.value!r} of package {_package(point)!r}"


def _load(group: str) -> tuple[dict[str, object], dict[str, metadata.EntryPoint]]:
    out: dict[str, object] = {}
    points: dict[str, metadata.EntryPoint] = {}
    for point in sorted(metadata.entry_points(group=group), key=lambda p: p.name):
        if point.name in points:
            raise PluginError(f"{_where(group, point)}: the name is declared twice")
        points[point.name] = point
        try:
            out[point.name] = point.load()
        except Exception as exc:  # any failure of foreign code is one line
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise PluginError(
                f"{_where(group, point)}: fails to import ({type(exc).__name__}: {first})"
            ) from None
    return out, points


def discover(group: str, reserved: Iterable[str] = ()) -> dict[str, object]:
    """The plug-ins of entry-point ``group``: name → loaded object, sorted by name.

    Parameters
    ----------
    group : str
        One of :data:`GROUPS`.
    reserved : iterable of str
        The built-in names of that kind of part: a plug-in may not take one.

    Returns
    -------
    dict
        A copy: loaded once per process, at the first call for ``group``.

    Raises
    ------
    ValueError
        An unknown group.
    PluginError
        One line naming the group, the entry point and its
        package when a plug-in fails to import, is declared twice or clashes
        with a built-in name.
    """
    if group not in GROUPS:
        raise ValueError(f"expected an entry-point group in {GROUPS}, got {group!r}")
    if group not in _LOADED:
        _LOADED[group] = _load(group)
    loaded, points = _LOADED[group]
    for name in sorted(set(reserved) & set(points)):
        raise PluginError(f"{_where(group, points[name])}: {name!r} is a built-in name")
    return dict(loaded)


def forget() -> None:
    """Drop the loaded plug-ins, so that the next :func:`discover` reads the entry points again."""
    _LOADED.clear()
