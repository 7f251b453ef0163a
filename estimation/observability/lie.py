"""Nonlinear observability rank (thesis §3.2.2): Lie derivatives along the input fields.

The team is drift-free and control-affine, ``ẋ = Σ_j g_j(x) u_j`` with one
vector field per input (per vehicle i, ``g_vi`` moves ``(x_i, y_i)`` along
``(cosθ_i, sinθ_i)`` and ``g_ωi`` turns ``θ_i``).  The observability
codistribution is spanned by the gradients of ``h`` and of its repeated Lie
derivatives along every word of fields, mixed ones included (Hermann & Krener).
They are evaluated exactly with nested dual numbers (:mod:`.dual`) on the
sensor suite's own row formulas.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np

from estimation import layout
from estimation.models import Team, input_field
from estimation.observability import dual
from estimation.observability.checks import (
    RANK_RTOL,
    Measurement,
    check_rtol,
    check_separation,
    check_state,
    finite_array,
    sensor_suite,
)
from estimation.observability.linear import RankResult, rank_result
from estimation.sensors import SensorSuite

Field = Callable[[Sequence[object]], list[object]]


def input_fields(vehicles: int = 2, team: Team | None = None) -> tuple[str, ...]:
    """Names of the input vector fields in control order: ``v1, omega1, v2, omega2, …``.

    For a ``team``, each vehicle's model's control names (the airplane adds ``climb_rate``).
    """
    if team is None:
        return tuple(f"{q}{i + 1}" for i in range(vehicles) for q in ("v", "omega"))
    return tuple(f"{q}{i + 1}" for i, m in enumerate(team.models) for q in m.control_names)


#: Names of the two-vehicle input fields, in control order ``[v1, ω1, v2, ω2]``.
INPUT_FIELDS = input_fields(2)


def _fields(vehicles: int, team: Team | None = None) -> dict[str, Field]:
    """The vector fields ``g_j`` of ``ẋ = Σ_j g_j(x) u_j`` (eq. 3.29), keyed by input name.

    Each is the vehicle model's own step (:func:`estimation.models.input_field`),
    so the analysis holds no copy of the kinematics.
    """
    names = input_fields(vehicles, team)
    team = Team.uniform(vehicles) if team is None else team

    def field(j: int) -> Field:
        return lambda z: input_field(team, j, z)

    made = [field(j) for j in range(team.control_dim)]
    return dict(zip(names, made, strict=True))


def _lie(phi: Callable, field: Field) -> Callable:
    """``x ↦ L_g φ(x) = ∇φ(x) · g(x)``: evaluate φ at ``x + g(x) ε`` and keep the ε part."""

    def lie_phi(z: Sequence[object]) -> list[object]:
        lv = max(dual.level(c) for c in z) + 1
        out = phi([dual.Dual(zi, gi, lv) for zi, gi in zip(z, field(z), strict=True)])
        return [dual.split(o, lv)[1] for o in out]

    return lie_phi


def lie_words(order: int, vehicles: int = 2, team: Team | None = None) -> list[tuple[str, ...]]:
    """Every word of input fields of length 0..``order``, shortest first.

    A word ``(a, b)`` stands for ``L_{g_b} L_{g_a} h`` (``g_a`` applied first).
    """
    if not (isinstance(order, int | np.integer) and not isinstance(order, bool) and order >= 0):
        raise ValueError(f"expected order as a non-negative integer, got {order!r}")
    names = input_fields(vehicles, team)
    return [w for n in range(order + 1) for w in itertools.product(names, repeat=n)]


def lie_observability_matrix(
    x: np.ndarray, measurement: Measurement = "range", order: int = 2, team: Team | None = None
) -> np.ndarray:
    """Gradients of the measurement and its Lie derivatives along the input fields.

    Rows are ``∇ L_w h_i`` for every measurement row ``h_i`` of the suite (for
    ``'range+bearing'``: range, then β12, β21) and every word ``w`` of
    :func:`lie_words` (``order``), evaluated exactly by forward differentiation
    with nested dual numbers.

    Parameters
    ----------
    x : ndarray, shape (..., 3N)
        Joint states with the measured vehicles apart (> 1e-6 m).
    measurement : SensorSuite or {'range', 'bearing', 'range+bearing'}
        Measurement set (eq. 3.12).
    order : int
        Longest word of Lie derivatives; 2 reaches the maximal rank 3 at every
        two-vehicle state with ρ > 0.  The number of rows grows as (2N)^order.
    team : Team, optional
        The vehicles (default all unicycles); a mixed team has per-vehicle sizes.

    Returns
    -------
    ndarray, shape (..., m · len(lie_words(order, N)), 3N)
        Row ``i · n_words + j`` is ``∇ L_{w_j} h_i``.
    """
    x = check_state(x, team=team)
    suite = sensor_suite(measurement)
    n = layout.vehicles_of(x) if team is None else team.size
    words = lie_words(order, n, team)
    check_separation(x, suite, team)
    batch, dim = x.shape[:-1], x.shape[-1]
    fields = _fields(n, team)
    rows: list[np.ndarray] = []
    for word in words:
        phi = (lambda z: suite.evaluate(z, team)) if team is not None else suite.evaluate
        for name in word:
            phi = _lie(phi, fields[name])
        grad = []
        for i in range(dim):
            z = [dual.Dual(x[..., j], 1.0 if j == i else 0.0, 1) for j in range(dim)]
            grad.append([np.broadcast_to(dual.split(o, 1)[1], batch) for o in phi(z)])
        rows.append(np.stack([np.stack(g, axis=-1) for g in zip(*grad, strict=True)], axis=-2))
    # rows[w] has shape (..., m, 3N); order them component-major.
    stacked = np.swapaxes(np.stack(rows, axis=-3), -3, -2)  # (..., m, n_words, 3N)
    return stacked.reshape(batch + (-1, dim))


def _balanced(
    obs: np.ndarray, x: np.ndarray, suite: SensorSuite, team: Team | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``O D`` with ``D`` = ρ on position columns and 1 on headings, rows then scaled to unit max.

    ρ is the largest distance of a measured pair.  Scaling columns and rows by
    nonzero factors changes neither the rank nor (mapped back through ``D``) the
    null space, but it puts metres and radians, and Lie derivatives of different
    orders (which scale with different powers of 1/ρ), on one scale, so the
    relative tolerance means the same at 3 m and at 30 km.  Returns the balanced
    matrix and the diagonal of ``D`` (..., 3N).
    """
    rho = suite.row_distance(x, team).max(axis=-1)[..., None]
    rho = np.where(rho > 0, rho, 1.0)  # rows without a line of sight only (an altimeter)
    team = Team.of_state(x.shape[-1]) if team is None else team
    d = np.where(team.angle_mask(), 1.0, rho)  # (..., n)
    B = obs * d[..., None, :]
    top = np.abs(B).max(axis=-1, keepdims=True)
    return np.divide(B, top, out=np.zeros_like(B), where=top > 0), d


def lie_observability_rank(
    x: np.ndarray,
    measurement: Measurement = "range",
    order: int = 2,
    rtol: float = RANK_RTOL,
    active: np.ndarray | None = None,
    team: Team | None = None,
) -> np.ndarray:
    """Nonlinear observability rank at each state (Hermann–Krener rank condition).

    The rank is that of :func:`lie_observability_matrix` after balancing rows and
    columns (positions in units of the range ρ, each row scaled to unit maximum),
    with singular values counted above ``rtol`` times the largest.

    Parameters
    ----------
    x : ndarray, shape (..., 3N)
        Joint states.
    measurement, order
        As :func:`lie_observability_matrix`.
    rtol : float
        Relative singular-value tolerance (:data:`RANK_RTOL`).
    active : ndarray of bool, shape (..., m), optional
        Measurement rows present at each state (e.g. :meth:`SensorSuite.in_range`):
        the gradients of an absent row and of all its Lie derivatives are dropped.
        Default: every row.
    team : Team, optional
        The vehicles (default all unicycles).

    Returns
    -------
    ndarray of int, shape (...)
        Rank of the observability matrix at each state (3 at every two-vehicle state with ρ > 0).
    """
    rtol = check_rtol(rtol)
    x = finite_array(x, "x")
    suite = sensor_suite(measurement)
    obs = lie_observability_matrix(x, suite, order, team)
    if active is not None:
        on = np.asarray(active, dtype=bool)
        if on.shape != x.shape[:-1] + (suite.dim,):
            raise ValueError(
                f"expected active with shape {x.shape[:-1] + (suite.dim,)}, got {on.shape}"
            )
        words = obs.shape[-2] // suite.dim  # rows are measurement-major (i · words + w)
        obs = obs * np.repeat(on, words, axis=-1)[..., None]
    B, _ = _balanced(obs, x, suite, team)
    s = np.linalg.svd(B, compute_uv=False)
    return (s > rtol * s[..., :1]).sum(axis=-1)


def lie_observability(
    x: np.ndarray, measurement: Measurement = "range", order: int = 2, rtol: float = RANK_RTOL
) -> RankResult:
    """Rank and unobservable directions at one state ``x`` (3N,).

    ``matrix`` is the raw observability matrix; ``singular_values`` are those of its
    balanced form (see :func:`lie_observability_rank`); ``null_space`` is an
    orthonormal basis of the unobservable directions in state coordinates.
    """
    x = check_state(x)
    if x.ndim != 1:
        raise ValueError(f"expected one state with shape (3N,), got {x.shape}")
    rtol = check_rtol(rtol)
    obs = lie_observability_matrix(x, measurement, order)
    B, d = _balanced(obs, x, sensor_suite(measurement))
    res = rank_result(B, rtol)
    null = np.linalg.qr(d[:, None] * res.null_space)[0] if res.null_space.size else res.null_space
    return RankResult(
        matrix=obs, rank=res.rank, singular_values=res.singular_values, null_space=null, rtol=rtol
    )


def symmetry_directions(x: np.ndarray) -> np.ndarray:
    """Generators of the rigid motions of the team at ``x``, rows of shape (..., 3, 3N).

    Translation along x, translation along y, and rotation of every position and
    heading about the origin ``[-y_i, x_i, 1]`` per vehicle: the directions no
    relative measurement can see.
    """
    x = check_state(x)
    n = layout.vehicles_of(x)
    px, py = layout.position_idx(n).T
    G = np.zeros(x.shape[:-1] + (3, x.shape[-1]))
    G[..., 0, px] = 1.0
    G[..., 1, py] = 1.0
    G[..., 2, px] = -x[..., py]
    G[..., 2, py] = x[..., px]
    G[..., 2, layout.heading_idx(n)] = 1.0
    return G


def thesis_eq_3_22(x: np.ndarray) -> np.ndarray:
    """The thesis's observability matrix (eq. 3.22) as printed, for comparison, (..., 6, 6).

    Rows: the range and both bearing rows of ``H`` (eq. 3.20), then the gradients of
    its "first Lie derivative" ``[ρ, −θ1, −θ2]``, obtained as ``∇h · x`` (the state in
    place of the vector field).  Its rank is 4, but its rows ``−e_θ1`` and ``−e_θ2``
    are not in the observability codistribution: they are not orthogonal to the
    rotation of the formation (:func:`symmetry_directions`), which no relative
    measurement can detect.  Defined for the thesis's two vehicles only.
    """
    x = check_state(x)
    if x.shape[-1] != layout.state_dim(2):
        raise ValueError(f"eq. 3.22 is for two vehicles: expected x (..., 6), got {x.shape}")
    suite = sensor_suite("range+bearing")
    check_separation(x, suite)
    H = suite.jacobian(x)  # (..., 3, 6)
    rows = np.zeros(x.shape[:-1] + (3, 6))
    rows[..., 0, :] = H[..., 0, :]
    rows[..., 1, layout.heading_idx(2)[0]] = -1.0
    rows[..., 2, layout.heading_idx(2)[1]] = -1.0
    return np.concatenate([H, rows], axis=-2)
