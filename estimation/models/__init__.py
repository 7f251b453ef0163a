"""Vehicle models as parts: the interface, the registry, and the team's numpy front.

A vehicle model (:class:`VehicleModel`) owns one vehicle's state and control,
its Euler step and that step's Jacobians, how odometry noise enters, which state
entries are the position and the heading, and the OMPL state space it flies on.
Its formulas are written **once**, in the model's module, as functions over
indexable sequences (``x[a + k]`` is state entry k of the vehicle whose block
starts at ``a``) built from ``np.cos``/``np.sin`` only, so one source serves:

* numpy arrays batched over leading axes (:func:`team_step`, :func:`team_jacobians`,
  through :class:`_Entries`, which indexes the last axis);
* the dual numbers of :mod:`estimation.observability.dual` (the Lie fields);
* the compiled kernels (:mod:`estimation.compiled` compiles the functions as they stand).

A team is a tuple of models, one per vehicle (:class:`Team`); the joint state and
control concatenate the vehicles' blocks in order.  Today's unicycle
(:class:`~estimation.models.unicycle.Unicycle`, thesis eq. 3.11) is the first
member; another installed package adds one through the entry-point group
``coopnav.models`` (:func:`model_class`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np

from estimation.jit import inline


@inline
def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-π, π) [rad]; arrays or scalars (the numba kernel compiles it too)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class _Entries:
    """An array's trailing entries as a sequence: ``z[k] = x[..., k]``, assignable.

    A tuple key indexes the trailing axes: ``z[t, q] = x[..., t, q]``.
    """

    __slots__ = ("x",)

    def __init__(self, x: np.ndarray) -> None:
        self.x = x

    def __getitem__(self, k: int | tuple[int, ...]) -> np.ndarray:
        return self.x[(Ellipsis, *k) if isinstance(k, tuple) else (Ellipsis, k)]

    def __setitem__(self, k: int | tuple[int, ...], v: object) -> None:
        self.x[(Ellipsis, *k) if isinstance(k, tuple) else (Ellipsis, k)] = v

    def __len__(self) -> int:
        return self.x.shape[-1]


class VehicleModel:
    """What a vehicle model declares; a subclass is one kind of vehicle.

    Class attributes
    ----------------
    name : str
        Registry name (``[[vehicles]] model = NAME``).
    state_names, control_names : tuple of str
        The vehicle's state and control entries, with units in the docstring.
    position : tuple of int
        Offsets of the position entries in the state block (2-D or 3-D) [m].
    heading : int
        Offset of the heading [rad].
    angles : tuple of int
        Offsets of the state entries that are angles (wrapped in errors).
    state_entries : tuple of (int, int)
        The nonzero entries ``(r, c)`` of ``Φ − I``, ``Φ = ∂x_k/∂x_{k−1}``; no
        entry's column may be another entry's row (``(Φ − I)² = 0``), so that the
        covariance prediction can apply them in place (:meth:`check_structure`).
    control_entries : tuple of (int, int)
        The nonzero entries ``(r, c)`` of the input matrix ``B(x)`` of the Euler
        step ``x_k = x_{k−1} + B(x_{k−1}) u Δt + …``: ``Γ = ∂x_k/∂u_{k−1} = B Δt``.
    noise_keys : tuple of str
        The scenario's ``[noise]`` key of each control's odometry sigma, in control order.
    limit_keys : dict of str to float
        Extra keyword arguments of :meth:`ompl_space` (e.g. the airplane's
        ``max_pitch`` [rad]) with their defaults; a scenario sets them by name.
    steering : tuple of (int, str)
        The controls a planner may bend, as ``(control offset, kind)``: kind
        ``"lateral"`` is a heading rate (a sideways offset ``e(t)`` of a path flown at
        speed ``v`` needs ``e''(t) / v`` of it), ``"vertical"`` a height rate (a
        vertical offset needs ``e'(t)``).  The first control is always the speed.

    Static functions (written once, compiled as they stand)
    -------------------------------------------------------
    ``step(x, a, u, c, dt, out)``
        ``out[a:a+s] = f(x[a:a+s], u[c:c+q], dt)``; ``out`` may be ``x``.
    ``jacobian(x, a, u, c, dt, fv, gv)``
        ``fv[e]`` the value of ``state_entries[e]`` of ``Φ − I`` and ``gv[e]`` of
        ``control_entries[e]`` of ``B`` (``Γ = B Δt``), at ``(x, u)``.

    Odometry noise enters additively on the controls, ``ũ = u + σ n`` with one
    independent sigma per control, and only while the vehicle is under way.
    """

    name: ClassVar[str]
    state_names: ClassVar[tuple[str, ...]]
    control_names: ClassVar[tuple[str, ...]]
    position: ClassVar[tuple[int, ...]]
    heading: ClassVar[int]
    angles: ClassVar[tuple[int, ...]]
    state_entries: ClassVar[tuple[tuple[int, int], ...]]
    control_entries: ClassVar[tuple[tuple[int, int], ...]]
    noise_keys: ClassVar[tuple[str, ...]]
    limit_keys: ClassVar[dict[str, float]] = {}
    steering: ClassVar[tuple[tuple[int, str], ...]] = ((1, "lateral"),)

    @staticmethod
    def step(x, a, u, c, dt, out) -> None:  # pragma: no cover - interface
        """One Euler step of the vehicle whose blocks start at ``a`` (state) and ``c`` (control)."""
        raise NotImplementedError

    @staticmethod
    def jacobian(x, a, u, c, dt, fv, gv) -> None:  # pragma: no cover - interface
        """The nonzero entries of ``Φ − I`` into ``fv`` and of ``Γ`` into ``gv``."""
        raise NotImplementedError

    @classmethod
    def state_dim(cls) -> int:
        """Entries of the vehicle's state."""
        return len(cls.state_names)

    @classmethod
    def control_dim(cls) -> int:
        """Entries of the vehicle's control."""
        return len(cls.control_names)

    @classmethod
    def check_structure(cls) -> None:
        """Raise ``ValueError`` if the declared Jacobian structure cannot be applied in place."""
        s, q = cls.state_dim(), cls.control_dim()
        rows = {r for r, _ in cls.state_entries}
        for r, c in cls.state_entries:
            if not (0 <= r < s and 0 <= c < s) or r == c:
                raise ValueError(f"{cls.name}: state entry {(r, c)} outside Φ − I's off-diagonal")
            if c in rows:
                raise ValueError(
                    f"{cls.name}: state entry {(r, c)} reads row {c}, which another entry writes"
                )
        for r, c in cls.control_entries:
            if not (0 <= r < s and 0 <= c < q):
                raise ValueError(f"{cls.name}: control entry {(r, c)} outside Γ ({s}×{q})")

    @classmethod
    def control_limits(
        cls, v: np.ndarray, max_speed: float, max_turn_rate: float, **limits: float
    ) -> np.ndarray:
        """The largest ``|u_j|`` of each control at horizontal speed ``v``: ``v.shape + (q,)``.

        The speed's own bound is ``max_speed`` (it is never negative), the turn
        rate's ``max_turn_rate`` [rad/s]; a model with more controls overrides this
        (the airplane's climb rate, ``v sin γ_max``).  ``limits`` are the model's
        :attr:`limit_keys`.  The one source of the limits every plan is held to.
        """
        v = np.asarray(v, dtype=float)
        return np.stack(
            [np.full(v.shape, float(max_speed)), np.full(v.shape, float(max_turn_rate))], -1
        )

    @classmethod
    def ompl_space(cls, turning_radius: float, **limits: float):  # pragma: no cover - interface
        """The OMPL state space one vehicle flies on (OMPL imported lazily).

        ``limits`` are the model's :attr:`limit_keys`.
        """
        raise NotImplementedError

    @classmethod
    def ompl_write(cls, state, pose) -> None:
        """Write the vehicle's state block ``pose`` into a state of its OMPL space.

        Default: a planar pose ``(x, y, θ)`` (``setX``, ``setY``, ``setYaw``).
        """
        state.setX(float(pose[cls.position[0]]))
        state.setY(float(pose[cls.position[1]]))
        state.setYaw(float(pose[cls.heading]))

    @classmethod
    def ompl_read(cls, state) -> tuple[float, ...]:
        """The vehicle's state block from a state of its OMPL space (default ``(x, y, θ)``)."""
        return (state.getX(), state.getY(), state.getYaw())


#: Built-in vehicle models by name (plug-ins: entry-point group ``coopnav.models``).
MODELS: dict[str, type[VehicleModel]] = {}


def register_model(cls: type[VehicleModel]) -> type[VehicleModel]:
    """Class decorator: add a model to :data:`MODELS` under ``cls.name`` (structure checked)."""
    cls.check_structure()
    if cls.name in MODELS and MODELS[cls.name] is not cls:
        raise ValueError(f"a vehicle model named {cls.name!r} is already registered")
    MODELS[cls.name] = cls
    return cls


def model_names() -> tuple[str, ...]:
    """Registered model names, built-ins first (plug-ins included)."""
    return tuple(_all_models())


def model_class(name: str) -> type[VehicleModel]:
    """The model registered as ``name``; ``ValueError`` naming the choices otherwise."""
    models = _all_models()
    if name not in models:
        raise ValueError(f"unknown vehicle model {name!r}; expected one of {', '.join(models)}")
    return models[name]


def _all_models() -> dict[str, type[VehicleModel]]:
    from estimation import plugins

    out = dict(MODELS)
    for name, cls in plugins.discover("coopnav.models", _BUILT_IN).items():
        if name not in out:
            out[name] = register_model(cls)
    return out


# --------------------------------------------------------------------------- team
@dataclass(frozen=True)
class Team:
    """The vehicles of one joint state, in order: their models and block offsets.

    Attributes
    ----------
    models : tuple of VehicleModel subclasses
        One per vehicle.
    altitudes : tuple of float, optional
        The known, fixed altitude z of each vehicle [m], used where a vehicle's
        model has a planar position (a ground vehicle); a vehicle whose model has
        ``z`` in its state ignores its entry.  Default 0 for every vehicle.
    """

    models: tuple[type[VehicleModel], ...]
    altitudes: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not self.models or not all(
            isinstance(m, type) and issubclass(m, VehicleModel) for m in self.models
        ):
            raise ValueError(f"expected a non-empty tuple of vehicle models, got {self.models!r}")
        object.__setattr__(self, "models", tuple(self.models))
        alt = (0.0,) * len(self.models) if self.altitudes is None else self.altitudes
        if (
            isinstance(alt, str)
            or not hasattr(alt, "__len__")
            or len(alt) != len(self.models)
            or not all(isinstance(a, int | float | np.number) and np.isfinite(a) for a in alt)
        ):
            raise ValueError(
                f"expected altitudes as {len(self.models)} finite numbers [m], got {alt!r}"
            )
        object.__setattr__(self, "altitudes", tuple(float(a) for a in alt))

    def has_altitude(self, i: int) -> bool:
        """Vehicle ``i``'s altitude is a state entry (its position is 3-D)."""
        return len(self.models[i].position) >= 3

    def known_altitude(self, i: int) -> float:
        """Vehicle ``i``'s fixed altitude [m]; NaN when its altitude is a state entry."""
        return np.nan if self.has_altitude(i) else self.altitudes[i]

    @classmethod
    def uniform(cls, n: int, model: type[VehicleModel] | None = None) -> Team:
        """``n`` vehicles of one model (default the unicycle)."""
        from estimation.models.unicycle import Unicycle

        return cls((model or Unicycle,) * n)

    @classmethod
    def of_state(cls, dim: int) -> Team:
        """The all-unicycle team of a joint state of dimension ``dim`` (today's layout)."""
        from estimation import layout

        return cls.uniform(layout.vehicles_in_state(dim))

    @property
    def size(self) -> int:
        """Number of vehicles N."""
        return len(self.models)

    @cached_property
    def step_blocks(self) -> tuple[tuple[type[VehicleModel], int, int], ...]:
        """``(model, state offset, control offset)`` of each vehicle, as Python ints."""
        return tuple(
            (m, int(a), int(c))
            for m, a, c in zip(self.models, self.state_offsets, self.control_offsets, strict=True)
        )

    @property
    def state_offsets(self) -> np.ndarray:
        """First state index of each vehicle's block, shape (N,)."""
        return np.cumsum([0] + [m.state_dim() for m in self.models[:-1]]).astype(np.int64)

    @property
    def control_offsets(self) -> np.ndarray:
        """First control index of each vehicle's block, shape (N,)."""
        return np.cumsum([0] + [m.control_dim() for m in self.models[:-1]]).astype(np.int64)

    @property
    def state_dim(self) -> int:
        """Joint state dimension."""
        return sum(m.state_dim() for m in self.models)

    @property
    def control_dim(self) -> int:
        """Joint control dimension."""
        return sum(m.control_dim() for m in self.models)

    def position_idx(self, i: int) -> tuple[int, ...]:
        """Joint state indices of vehicle ``i``'s position."""
        a = int(self.state_offsets[i])
        return tuple(a + p for p in self.models[i].position)

    def heading_idx(self, i: int) -> int:
        """Joint state index of vehicle ``i``'s heading."""
        return int(self.state_offsets[i]) + self.models[i].heading

    def position_var(self, P: np.ndarray) -> np.ndarray:
        """Each vehicle's position variance, ``(..., n, n)`` → ``(..., N)`` [m²].

        The trace of its position block: ``Pxx + Pyy`` for a ground vehicle,
        ``Pxx + Pyy + Pzz`` for an airplane (its 3-D position error).
        """
        d = np.diagonal(np.asarray(P), axis1=-2, axis2=-1)
        return np.stack(
            [d[..., list(self.position_idx(i))].sum(axis=-1) for i in range(self.size)], -1
        )

    def angle_mask(self) -> np.ndarray:
        """Which joint state entries are angles, shape (state_dim,), bool."""
        out = np.zeros(self.state_dim, dtype=bool)
        for a, m in zip(self.state_offsets, self.models, strict=True):
            out[[a + k for k in m.angles]] = True
        return out

    def noise_keys(self) -> tuple[str, ...]:
        """The ``[noise]`` key of each joint control entry's sigma."""
        return tuple(k for m in self.models for k in m.noise_keys)


def _team_arrays(x: object, u: object, team: Team | None) -> tuple[np.ndarray, np.ndarray, Team]:
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    team = Team.of_state(np.shape(x)[-1]) if team is None else team
    if x.ndim < 1 or x.shape[-1] != team.state_dim:
        raise ValueError(f"expected states (..., {team.state_dim}) for the team, got {x.shape}")
    if u.ndim < 1 or u.shape[-1] != team.control_dim:
        raise ValueError(
            f"expected controls (..., {team.control_dim}) for states of {team.size} vehicles, "
            f"got {u.shape}"
        )
    return x, u, team


def team_step(x: np.ndarray, u: np.ndarray, dt: float, team: Team | None = None) -> np.ndarray:
    """One Euler step of every vehicle of the team, by each vehicle's own ``step``.

    For the unicycle this is thesis eq. 3.11 (see
    :mod:`estimation.models.unicycle`).  Broadcasts over leading axes; headings
    are not wrapped.

    Parameters
    ----------
    x : ndarray, shape (..., n)
        Joint state (``n = team.state_dim``; 3N for unicycles [m, m, rad, …]).
    u : ndarray, shape (..., q)
        Joint control (2N for unicycles [m/s, rad/s, …]).
    dt : float
        Time step [s].
    team : Team, optional
        The vehicles; default all unicycles, N from ``x``.
    """
    x, u, team = _team_arrays(x, u, team)
    shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    out = np.array(np.broadcast_to(x, shape + x.shape[-1:]))
    step_vehicles(_Entries(np.broadcast_to(x, out.shape)), _Entries(u), dt, team, _Entries(out))
    return out


def step_vehicles(x, u, dt: float, team: Team, out) -> None:
    """Write each vehicle's Euler step of ``x`` under ``u`` into its block of ``out``.

    The team's composition rule, the one source of :func:`team_step` and of the
    row-by-row integration of a plan: vehicle ``i``'s ``step`` reads the joint
    ``x`` and ``u`` [its controls at its control offset] and writes only its own
    state block of ``out``, which must hold ``x`` on entry (the blocks do not
    interact).  ``x``, ``u`` and ``out`` are anything the models' ``step``
    indexes: one row each (1-D arrays), or :func:`team_step`'s batched views.
    ``dt`` [s].
    """
    for m, a, c in team.step_blocks:
        m.step(x, a, u, c, dt, out)


def team_jacobians(
    x: np.ndarray, u: np.ndarray, dt: float, team: Team | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`team_step`: ``F = blockdiag(Φ_i)``, ``G = blockdiag(Γ_i)``.

    Each ``Φ_i = I + Σ_e fv_e E_{r c}`` and ``Γ_i = B_i Δt = Σ_e gv_e Δt E_{r c}``
    from the model's declared entries and its ``jacobian`` values (for the
    unicycle, thesis eq. 3.16).

    Returns
    -------
    F : ndarray, shape (..., n, n)
        ∂x_k/∂x_{k-1}.
    G : ndarray, shape (..., n, q)
        ∂x_k/∂u_{k-1}.
    """
    x, u, team = _team_arrays(x, u, team)
    shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    n, q = team.state_dim, team.control_dim
    F = np.zeros(shape + (n, n))
    G = np.zeros(shape + (n, q))
    idx = np.arange(n)
    F[..., idx, idx] = 1.0
    xs, us = _Entries(np.broadcast_to(x, shape + (n,))), _Entries(u)
    for m, a, c in zip(team.models, team.state_offsets, team.control_offsets, strict=True):
        a, c = int(a), int(c)
        fv = np.zeros(shape + (len(m.state_entries),))
        gv = np.zeros(shape + (len(m.control_entries),))
        m.jacobian(xs, a, us, c, dt, _Entries(fv), _Entries(gv))
        for e, (r, s) in enumerate(m.state_entries):
            F[..., a + r, a + s] = fv[..., e]
        for e, (r, s) in enumerate(m.control_entries):
            G[..., a + r, c + s] = gv[..., e] * dt
    return F, G


def input_field(team: Team, j: int, z: Sequence) -> list:
    """The vector field ``g_j(z)`` of joint control ``j`` in ``ẋ = Σ_j g_j(x) u_j``.

    For a drift-free, control-affine model with an Euler step
    ``x_k = x_{k−1} + B(x_{k−1}) u Δt`` this is ``f(z, e_j, Δt = 1) − z``: the
    model's own step, so the Lie analysis has no copy of the kinematics.  ``z``
    may hold dual numbers.
    """
    out = list(z)
    e = [0.0] * team.control_dim
    e[j] = 1.0
    for m, a, c in zip(team.models, team.state_offsets, team.control_offsets, strict=True):
        m.step(z, int(a), e, int(c), 1.0, out)
    return [o - zi for o, zi in zip(out, z, strict=True)]


def linear_1d_model() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 1-D two-vehicle model of thesis eq. 3.1–3.2.

    State ``[x1, ẋ1, x2, ẋ2]``, input the accelerations ``[a1, a2]``,
    measurements relative range ``x1 − x2`` and relative velocity ``ẋ1 − ẋ2``.

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 2)
    C : ndarray, shape (2, 4)
    """
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]], dtype=float)
    B = np.array([[0, 0], [1, 0], [0, 0], [0, 1]], dtype=float)
    C = np.array([[1, 0, -1, 0], [0, 1, 0, -1]], dtype=float)
    return A, B, C


# The built-ins register in this order (their kernel ids): the unicycle first.
# isort: off
from estimation.models import unicycle as _unicycle  # noqa: E402,F401
from estimation.models import airplane as _airplane  # noqa: E402,F401
# isort: on

#: The built-in models' names: a plug-in may not take one.
_BUILT_IN = tuple(MODELS)
