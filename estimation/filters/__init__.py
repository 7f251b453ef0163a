"""Filters as parts: the interface, the registry and the scenario's choice (``[filter] kind``).

A filter carries a belief ``(x, P)`` through a prediction and an update.  It
never contains the model: the kernels evaluate the vehicle models and the
sensors (:mod:`estimation.models`, :mod:`estimation.sensors`) and hand the
filter their values and sparse derivatives, as filterpy's filters take ``fx``,
``hx`` and the residual as arguments.  A filter module provides two compiled
steps with the signatures of :mod:`estimation.filters.ekf`:

``predict_rows(P, fv, fe, nfe, i)``, ``predict_columns(P, fv, gv, fe, nfe, gp, ngp, i, q)``
    the covariance prediction, vehicle ``i``'s rows (all vehicles first), then its
    columns and odometry noise;
``update(P, x, t, sel, cols, ncols, hval, R, y, B, S, SR, K, D, scale, psd_rtol)``
    the update on the ``t`` rows taken.

:mod:`estimation.compiled` generates the kernels' dispatch over the registered
filters, so the Monte Carlo engine, the planners' covariance rollout, the
refiner's batch rollout and ``predicted_final_rmse`` all run the scenario's
filter through one implementation.  Today's EKF (Joseph form, PSD floor) is the
first member; another installed package adds one through the entry-point group
``coopnav.filters``.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

from estimation.filters import ekf as _ekf


@dataclass(frozen=True)
class Filter:
    """A registered filter: its name and the module holding its compiled steps."""

    name: str
    module: ModuleType
    description: str = ""


#: Built-in filters by name (plug-ins: entry-point group ``coopnav.filters``, each
#: entry point a :class:`Filter`).
FILTERS: dict[str, Filter] = {
    "ekf": Filter("ekf", _ekf, "extended Kalman filter, Joseph form, PSD floor"),
}
#: The filter a scenario without a ``[filter]`` table runs.
DEFAULT = "ekf"


def filters() -> dict[str, Filter]:
    """Every registered filter by name: built-ins, then plug-ins."""
    from estimation import plugins

    out = dict(FILTERS)
    for name, f in plugins.discover("coopnav.filters", FILTERS).items():
        if not isinstance(f, Filter):
            raise ValueError(f"plug-in filter {name!r} is not an estimation.filters.Filter")
        out.setdefault(name, f)
    return out


def filter_names() -> tuple[str, ...]:
    """Registered filter names."""
    return tuple(filters())


def get(name: str) -> Filter:
    """The filter registered as ``name``; ``ValueError`` naming the choices otherwise."""
    fs = filters()
    if name not in fs:
        raise ValueError(f"unknown filter {name!r}; expected one of {', '.join(fs)}")
    return fs[name]


def filter_id(name: str) -> int:
    """The integer the compiled dispatch knows the filter ``name`` by."""
    return list(filters()).index(get(name).name)
