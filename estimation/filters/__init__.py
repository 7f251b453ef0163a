"""Filters as parts: the interface, the registry and the scenario's choice (``[filter] kind``).

A filter carries a belief ``(x, P)`` through a prediction and an update.  It
never contains the model: the kernels hand it the generated dispatch of the
vehicle models and the sensor kinds (``model_step``, ``model_jacobian``,
``row_value``, ``row_gradient`` of :mod:`estimation.compiled`) as arguments, as
filterpy's filters take ``fx`` and ``hx``, so an EKF asks for Jacobian entries
and a UKF for the model's step and the sensors' values at its sigma points.

Per-step entries
----------------
A filter module provides five compiled functions (marked :func:`estimation.jit.inline`),
with the signatures of :mod:`estimation.filters.ekf`.  They are the whole
interface a kernel uses, the Monte Carlo run, the covariance rollout and a
replay of recorded data alike:

``begin(P, x, ppos, hidx)``
    In place: the initial covariance, given in state coordinates, into the
    filter's own (the EKF: nothing; the InEKF: its invariant coordinates at ``x``).
``predict(model_step, model_jacobian, P, x, mean, um, q, dt,``
``vmod, soff, coff, fe, nfe, gp, ngp, ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw, fpar)``
    One prediction at the prior ``x`` with the odometry ``um`` [the controls'
    units] and the odometry variances ``q[c] = (σ_c Δt)²`` of this step (0 for a
    vehicle that holds).  With ``mean`` the estimate ``x`` is stepped too; without
    it (a covariance rollout along nominal states) ``x`` is left as given.
``update(row_value, row_gradient, P, x, mean, t, sel, z, kinds, idx, par, cols, ncols,``
``wrap, R, hval, y, B, S, SR, K, D, scale, sig, xv, Pw, ppos, hidx, psd_rtol, fpar)``
    One update with the ``t`` rows ``sel[:t]`` (joint row indices of the suite),
    ``z[sel[u]]`` their measurements [the rows' units, angles unwrapped or not].
    Without ``mean`` ``z`` is not read: ``x`` is the nominal state.
``export(P, x, Pw, ppos, hidx) -> P_state``
    The covariance in state coordinates ``x̂ − x`` (first order), what every
    engine records and returns; may return ``P`` itself.
``symmetrize(P)``
    After a step without an update.

The remaining arguments are the packed team and rows of
:func:`estimation.compiled.pack_team` / :func:`~estimation.compiled.pack_rows`
(``fpar`` the filter's :attr:`Filter.params`) and scratch arrays the caller
allocates once per run: ``fv1`` (E,), ``gv1`` (G,), ``fv`` (N, E), ``gv`` (N, G),
``y``, ``z`` (m,), ``sel`` (m,) int, ``hval`` (m, C), ``B``, ``K``, ``D`` (m, n),
``S``, ``SR`` (m, m), ``scale`` (m,), ``sig`` (2n+1, n+m),
``xv`` (n,), ``Pw`` (n, n) — as ``mc_run`` in :mod:`estimation.compiled_kernels`
does.  (Python compiles a call of more than 30 arguments as ``f(*args)``,
which numba cannot inline: ``update`` has exactly 30.)  A replay kernel calls
``filter_predict`` with the recorded odometry and ``filter_update`` with the
rows heard at that step, and nothing else.

:mod:`estimation.compiled` generates one kernel module per filter, so a
scenario compiles only its own filter.  Outside the kernels every covariance is
in state coordinates; a filter's NEES is taken in its own error coordinates
(:attr:`Filter.coordinates`, :meth:`Filter.nees_inputs`).

Members: ``ekf`` (Joseph form, PSD floor), ``ukf`` (unscented, circular means),
``inekf`` (right-invariant on SE(2)ᴺ), ``inekf-iter`` (the same, its updates
iterated by Gauss–Newton).  Another installed package adds one
through the entry-point group ``coopnav.filters`` (each entry point a :class:`Filter`).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np

from estimation.filters import ekf as _ekf
from estimation.filters import inekf as _inekf
from estimation.filters import iterated_inekf as _iinekf
from estimation.filters import ukf as _ukf
from estimation.models import Team, wrap_angle


def state_error(est: np.ndarray, truth: np.ndarray, team: Team | None = None) -> np.ndarray:
    """``x̂ − x`` with every angle wrapped, over the last axis [the states' units].

    ``team`` gives the layout (per-vehicle sizes and angles); default all unicycles.
    """
    e = np.asarray(est, dtype=float) - truth
    team = Team.of_state(e.shape[-1]) if team is None else team
    angles = team.angle_mask()
    e[..., angles] = wrap_angle(e[..., angles])
    return e


def same_coordinates(P: np.ndarray, est: np.ndarray, team: Team | None = None) -> np.ndarray:
    """The covariance as it is: the filter's error coordinates are the state's."""
    return P


def no_check(team: object) -> None:
    """Every team is fine."""


@dataclass(frozen=True)
class Filter:
    """A registered filter: its name, the module of its compiled steps, how its error is taken.

    Attributes
    ----------
    name : str
        Registry name (``[filter] kind``).
    module : module
        Holds ``begin``, ``predict``, ``update``, ``export``, ``symmetrize``.
    description : str
        One line for ``--help``.
    params : tuple of float
        The filter's fixed numbers, packed for the kernels as ``fpar``.
    coordinates : str
        The error coordinates its covariance and NEES live in (reported in ``metrics.json``).
    error : callable ``(est, truth, team) -> e``
        The error in those coordinates, batched over leading axes.
    covariance : callable ``(P, est, team) -> P_own``
        A state-coordinate covariance (what the engines return) in those
        coordinates, at the estimate ``est``.
    check_team : callable ``(team) -> None``
        ``ValueError`` for a team the filter cannot run.
    """

    name: str
    module: ModuleType
    description: str = ""
    params: tuple[float, ...] = ()
    coordinates: str = "x̂ − x (state coordinates, headings wrapped)"
    error: Callable = field(default=state_error)
    covariance: Callable = field(default=same_coordinates)
    check_team: Callable = field(default=no_check)

    def packed_params(self) -> np.ndarray:
        """:attr:`params` as the kernels' ``fpar`` (never empty: one float64 array type)."""
        return np.array(self.params if self.params else (0.0,), dtype=np.float64)

    def sources(self) -> list[str]:
        """The files the compiled steps draw on: the module and the filter modules it uses."""
        package = Path(__file__).parent
        seen: set[str] = set()
        todo = [self.module]
        while todo:
            mod = todo.pop()
            path = inspect.getfile(mod)
            if path in seen:
                continue
            seen.add(path)
            for v in vars(mod).values():
                owner = v if inspect.ismodule(v) else inspect.getmodule(v)
                if owner is None or not hasattr(owner, "__file__") or owner.__file__ is None:
                    continue
                if Path(owner.__file__).parent == package:
                    todo.append(owner)
        return sorted(seen)

    def nees_inputs(
        self, est: np.ndarray, truth: np.ndarray, P: np.ndarray, team: Team | None = None
    ) -> tuple:
        """``(e, P_own)``: the error and the covariance in the filter's own coordinates.

        ``team`` gives the state layout (default all unicycles).
        """
        return self.error(est, truth, team), self.covariance(P, est, team)


#: Built-in filters by name (plug-ins: entry-point group ``coopnav.filters``, each
#: entry point a :class:`Filter`).
FILTERS: dict[str, Filter] = {
    "ekf": Filter("ekf", _ekf, "extended Kalman filter, Joseph form, PSD floor"),
    "ukf": Filter(
        "ukf",
        _ukf,
        "unscented Kalman filter, scaled sigma points, circular means",
        params=_ukf.PARAMS,
    ),
    "inekf": Filter(
        "inekf",
        _inekf,
        "right-invariant EKF on SE(2)^N",
        coordinates="right-invariant: ξ = log(X̂ X⁻¹) per vehicle, (ρx, ρy, φ)",
        error=_inekf.log_error,
        covariance=_inekf.invariant_covariance,
        check_team=_inekf.check_team,
    ),
    "inekf-iter": Filter(
        "inekf-iter",
        _iinekf,
        "right-invariant EKF on SE(2)^N, iterated (Gauss-Newton) updates",
        params=_iinekf.PARAMS,
        coordinates="right-invariant: ξ = log(X̂ X⁻¹) per vehicle, (ρx, ρy, φ)",
        error=_inekf.log_error,
        covariance=_inekf.invariant_covariance,
        check_team=_inekf.check_team,
    ),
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
