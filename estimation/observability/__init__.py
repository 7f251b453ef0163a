"""Observability of the vehicle pair, computed: thesis §3.1, §3.2.2 and §3.3 made numerical.

This module owns three analyses and one planning signal built on them.

1. **Linear rank (§3.1).**  :func:`linear_observability` stacks
   ``O = [C; CA; …; CA^{n-1}]`` for the 1-D model of eq. 3.1–3.2 and returns its
   rank (2 of 4) and null space: moving both vehicles together, in position and in
   velocity, changes neither the relative range nor the relative velocity.

2. **Nonlinear rank (§3.2.2).**  The pair is drift-free and control-affine,
   ``ẋ = Σ_j g_j(x) u_j`` with one vector field per input (:data:`INPUT_FIELDS`)::

       g_v1 = [cosθ1, sinθ1, 0, 0, 0, 0]    g_ω1 = [0, 0, 1, 0, 0, 0]
       g_v2 = [0, 0, 0, cosθ2, sinθ2, 0]    g_ω2 = [0, 0, 0, 0, 0, 1]

   The observability codistribution is spanned by the gradients of ``h`` and of
   its repeated Lie derivatives ``L_{g_jk} ⋯ L_{g_j1} h`` along *every* word of
   fields, mixed ones included (Hermann & Krener).  :func:`lie_observability_matrix`
   evaluates those gradients exactly (nested dual numbers, no finite differences)
   at any batch of states, for range only, bearings only, or both.

   **Result: rank 3 of 6 for all three measurement sets, at every state with
   ρ > 0.**  Range and bearings are relative quantities, invariant under the
   rigid motions SE(2) of the whole formation, and the vector fields commute with
   those motions, so every Lie derivative is invariant as well: the three
   generators (:func:`pair_symmetry_directions`)

   * translate both vehicles along x:  ``[1, 0, 0, 1, 0, 0]``,
   * translate both vehicles along y:  ``[0, 1, 0, 0, 1, 0]``,
   * rotate the formation, positions *and* headings, about the origin:
     ``[-y1, x1, 1, -y2, x2, 1]`` (a rotation about any other point differs from
     it by a translation),

   are always unobservable, so the rank is at most 6 − 3 = 3.  It is exactly 3:
   with the line-of-sight angle φ = atan2(y2 − y1, x2 − x1) and ψi = θi − φ,
   ``L_{g_v1} ρ = −cos ψ1``, ``L_{g_ω1} L_{g_v1} ρ = sin ψ1`` (a mixed derivative)
   and likewise for vehicle 2, so ``(ρ, ψ1, ψ2)``, the three invariants of the
   formation, are all observable.  Bearings give ``ψ1, ψ2`` directly and the
   range through ``L_{g_v1} β1 = −sin ψ1 / ρ`` (or ``L_{g_ω1} L_{g_v1} β1`` when
   sin ψ1 = 0).  At states where a vehicle flies along the line of sight
   (sin ψ = 0) first-order derivatives lose rank and the mixed second-order ones
   restore it; hence the default ``order=2``.

   *Why the thesis reports rank 4 (eq. 3.22, :func:`thesis_eq_3_22`).*  Its ``h``
   is the full measurement of eq. 3.12 (range and both bearings; §3.3 then uses
   the range alone), and its first Lie derivative is computed as ``∇h · x`` (the
   state put where the vector field ``f`` belongs), which yields ``[ρ, −θ1, −θ2]``
   and hence the rows ``−e_θ1`` and ``−e_θ2``: absolute headings appear
   observable.  They are not — rotating the whole formation changes no relative
   measurement — and the correct derivatives (``L_f ρ = v2 cos ψ2 − v1 cos ψ1``
   for ``f = Σ g_j u_j``, a combination of the derivatives along the single
   fields) carry only the relative headings.  The correct rank is 3 for range
   only as well as for range with bearings, with the rotation of the formation
   as the third unobservable direction besides the two translations.  The
   thesis's conclusion, that the system is not observable, stands.

   The rank is taken after balancing (:func:`lie_observability_rank`): positions
   in units of ρ and each row scaled to unit maximum, so one relative tolerance
   serves at 1 m and at 300 km.

3. **Empirical local Gramian of the initial positions (§3.3).**  As in the
   thesis's E-uniform analysis the input, and with it both headings over time,
   is given; the unknowns are the four initial positions
   ``p0 = [x1o, y1o, x2o, y2o]``.  With ``p_i(t_k) = p_io + Σ v cosθ Δt`` (eq.
   3.32–3.35) the headings do not depend on ``p0`` and ``∂p_i(t_k)/∂p_io = I``,
   so ``J_k = ∂h(x_k)/∂p0`` is simply the position columns of ``H`` (eq. 3.20);
   :func:`observability_gramian` also offers the same by central finite
   differences of outputs simulated from perturbed starts, and the tests hold the
   two together.  ``W = Σ_k J_kᵀ R⁻¹ J_k`` (``R = I`` unless given).

   For range only ``J_k = [−u_k, u_k]`` with ``u_k`` the unit line of sight, so
   ``W = [[1, −1], [−1, 1]] ⊗ M`` with ``M = Σ_k u_k u_kᵀ``: the two translations
   are always in the null space, and the remaining two eigenvalues are ``2 eig(M)``.
   ``M`` is singular exactly when the line of sight never turns (``u_k = ±u_0``
   for all k): straight parallel
   flight and in-phase sinusoids (Δ constant), and out-of-phase sinusoids that
   start side by side (Δx ≡ 0 because cos is even; the thesis's ``C = ±A``
   ambiguity of eq. 3.63 collapses to a double root at A = 0).  Then the
   null space is 3-D: the translations and a displacement of the relative vector
   perpendicular to itself, i.e. an infinitesimal rotation of the two start
   positions about each other (the first-order trace of the thesis's
   equal-separation circle, eq. 3.52).  A global rotation of the positions with
   the headings held fixed is *not* a symmetry here, so a trajectory whose line
   of sight turns has a 2-D null space.  :func:`relative_gramian` projects the
   translations out; its eigenvalues are the informative ones.

   The local Gramian cannot tell a double root (out of phase at A = 0) from a
   curve of indistinguishable starts (straight, in phase).
   :func:`indistinguishability` can: it searches the starts at a given distance
   for the one whose outputs differ least, which is zero only on a curve.

4. **Planning signal.**  :func:`gramian_cost` scores a batch of candidate paths
   by the smallest eigenvalue or the inverse condition number of the relative
   Gramian (lower cost = more observable).  ``W`` is a sum over samples, so a
   planner can accumulate it along a tree (parent's ``W`` plus the new edge's,
   without repeating the shared node) and score the sum with
   :func:`cost_from_gramian`.

All functions validate their inputs and raise :class:`ValueError` saying what was
expected and what came.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from estimation import models
from estimation.ekf import MIN_PREDICTED_RANGE

#: Measurement sets: name → (range?, bearings?).
MEASUREMENTS = {"range": (True, False), "bearing": (False, True), "range+bearing": (True, True)}
#: Names of the input vector fields, in control order ``[v1, ω1, v2, ω2]``.
INPUT_FIELDS = ("v1", "omega1", "v2", "omega2")
#: Indices of ``[x1, y1, x2, y2]`` in the joint state.
POSITION_COLUMNS = np.array([0, 1, 3, 4])
#: Default relative tolerance for numerical rank: a singular value (Lie, linear) or an
#: eigenvalue (Gramian) counts as zero when it is at most this times the largest one.
#: Both computations are exact up to round-off (≈1e-15 relative), so 1e-9 leaves six
#: orders of margin; for the range Gramian it means a line of sight that turns by less
#: than ≈ 3e-5 rad over the whole trajectory counts as not turning.
RANK_RTOL = 1e-9
#: Below this distance [m] the range and bearing Jacobians are undefined.
MIN_RANGE = MIN_PREDICTED_RANGE
#: Orthonormal basis (columns) of the complement of the two translations in p0 space:
#: the relative displacements of vehicle 2 with respect to vehicle 1 along x and y.
RELATIVE_BASIS = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0]]) / np.sqrt(2.0)
#: Orthonormal basis (columns) of the two translations in p0 space.
TRANSLATION_BASIS = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 1.0]]) / np.sqrt(2.0)


# --------------------------------------------------------------------------- validation
def _measurement_flags(measurement: str) -> tuple[bool, bool]:
    try:
        return MEASUREMENTS[measurement]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown measurement {measurement!r}; expected one of {', '.join(MEASUREMENTS)}"
        ) from None


def _finite_array(a: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"expected {name} as an array of numbers, got {type(a).__name__}"
        ) from None
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _check_states(states: object, min_steps: int = 1) -> np.ndarray:
    try:
        X = np.asarray(states, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"expected states as an array of numbers, got {type(states).__name__}"
        ) from None
    if X.ndim < 2 or X.shape[-1] != 6 or X.shape[-2] < min_steps:
        raise ValueError(f"expected states with shape (..., K+1, 6), got {X.shape}")
    return _finite_array(X, "states")


def _check_rtol(rtol: float) -> float:
    if not (np.isfinite(rtol) and 0.0 < rtol < 1.0):
        raise ValueError(f"expected rtol in (0, 1), got {rtol!r}")
    return float(rtol)


def _check_meas_cov(meas_cov: object, m: int) -> np.ndarray:
    """R⁻¹ for ``m`` measurement rows (identity when ``meas_cov`` is None)."""
    if meas_cov is None:
        return np.eye(m)
    R = _finite_array(meas_cov, "meas_cov")
    if R.shape != (m, m):
        raise ValueError(f"expected meas_cov with shape {(m, m)}, got {R.shape}")
    if not np.allclose(R, R.T) or np.linalg.eigvalsh(R).min() <= 0:
        raise ValueError("meas_cov must be symmetric positive definite")
    return np.linalg.inv(R)


def _check_separation(states: np.ndarray) -> np.ndarray:
    rho = models.range_model(states)
    if (rho < MIN_RANGE).any():
        raise ValueError(
            f"the vehicles coincide (range < {MIN_RANGE:g} m) at some state; "
            "range and bearing are undefined there"
        )
    return rho


# --------------------------------------------------------------------------- §3.1 linear
@dataclass(frozen=True)
class RankResult:
    """Numerical rank of an observability matrix.

    Attributes
    ----------
    matrix : ndarray, shape (rows, n)
        The observability matrix.
    rank : int
        Number of singular values above ``rtol`` times the largest.
    singular_values : ndarray, shape (min(rows, n),)
        Descending.
    null_space : ndarray, shape (n, n - rank)
        Orthonormal basis of the unobservable directions (columns).
    rtol : float
        Tolerance used.
    """

    matrix: np.ndarray
    rank: int
    singular_values: np.ndarray
    null_space: np.ndarray
    rtol: float

    @property
    def n(self) -> int:
        """Dimension of the state."""
        return self.matrix.shape[1]


def _rank_result(obs: np.ndarray, rtol: float) -> RankResult:
    _, s, Vt = np.linalg.svd(obs)
    r = int((s > rtol * s[0]).sum()) if s.size and s[0] > 0 else 0
    return RankResult(matrix=obs, rank=r, singular_values=s, null_space=Vt[r:].T, rtol=rtol)


def linear_observability_matrix(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Observability matrix ``O = [C; CA; CA²; …; CA^{n−1}]`` of eq. 3.5.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        System matrix.
    C : ndarray, shape (m, n)
        Output matrix.

    Returns
    -------
    ndarray, shape (n m, n)
    """
    A = _finite_array(A, "A")
    C = _finite_array(C, "C")
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"expected a square A with shape (n, n), got {A.shape}")
    if C.ndim != 2 or C.shape[1] != A.shape[0]:
        raise ValueError(f"expected C with shape (m, {A.shape[0]}), got {C.shape}")
    blocks = [C]
    for _ in range(A.shape[0] - 1):
        blocks.append(blocks[-1] @ A)
    return np.vstack(blocks)


def linear_observability(
    A: np.ndarray | None = None, C: np.ndarray | None = None, rtol: float = RANK_RTOL
) -> RankResult:
    """Rank and unobservable directions of a linear system (default: thesis eq. 3.1–3.2).

    For the 1-D pair with state ``[x1, ẋ1, x2, ẋ2]`` and measurements ``x1 − x2`` and
    ``ẋ1 − ẋ2`` the rank is 2 of 4; the null space is spanned by the common
    translation ``[1, 0, 1, 0]`` and the common velocity ``[0, 1, 0, 1]``.

    Parameters
    ----------
    A, C : ndarray, optional
        System and output matrices; both default to :func:`estimation.models.linear_1d_model`.
    rtol : float
        Relative singular-value tolerance (:data:`RANK_RTOL`).
    """
    if (A is None) != (C is None):
        raise ValueError("give both A and C, or neither for the thesis 1-D model")
    if A is None:
        A, _, C = models.linear_1d_model()
    return _rank_result(linear_observability_matrix(A, C), _check_rtol(rtol))


# --------------------------------------------------------------------------- dual numbers
class _Dual:
    """Dual number ``re + ep·ε`` with ``ε² = 0``, for exact forward derivatives.

    Nesting (``re`` and ``ep`` themselves duals) gives higher derivatives.
    ``level`` tags the nesting so that a dual of an outer differentiation is a
    constant to an inner one (no perturbation confusion).
    """

    __slots__ = ("re", "ep", "level")
    __array_ufunc__ = None  # make numpy defer to our reflected operators

    def __init__(self, re: object, ep: object, level: int) -> None:
        self.re, self.ep, self.level = re, ep, level

    def _bin(self, other: object, rule: Callable) -> _Dual:
        lv = max(self.level, _level(other))
        ar, ae = _split(self, lv)
        br, be = _split(other, lv)
        return _Dual(*rule(ar, ae, br, be), lv)

    def __add__(self, o: object) -> _Dual:
        return self._bin(o, lambda ar, ae, br, be: (ar + br, ae + be))

    __radd__ = __add__

    def __sub__(self, o: object) -> _Dual:
        return self._bin(o, lambda ar, ae, br, be: (ar - br, ae - be))

    def __rsub__(self, o: object) -> _Dual:
        return self._bin(o, lambda ar, ae, br, be: (br - ar, be - ae))

    def __mul__(self, o: object) -> _Dual:
        return self._bin(o, lambda ar, ae, br, be: (ar * br, ar * be + ae * br))

    __rmul__ = __mul__

    def __truediv__(self, o: object) -> _Dual:
        return self._bin(o, lambda ar, ae, br, be: (ar / br, (ae * br - ar * be) / (br * br)))

    def __rtruediv__(self, o: object) -> _Dual:
        return self._bin(o, lambda ar, ae, br, be: (br / ar, (be * ar - br * ae) / (ar * ar)))

    def __neg__(self) -> _Dual:
        return _Dual(-self.re, -self.ep, self.level)


def _level(a: object) -> int:
    return a.level if isinstance(a, _Dual) else 0


def _split(a: object, level: int) -> tuple[object, object]:
    """``(re, ep)`` of ``a`` seen at ``level``; anything of a lower level is a constant."""
    if isinstance(a, _Dual) and a.level == level:
        return a.re, a.ep
    return a, 0.0


def _sin(a: object) -> object:
    if not isinstance(a, _Dual):
        return np.sin(a)
    return _Dual(_sin(a.re), _cos(a.re) * a.ep, a.level)


def _cos(a: object) -> object:
    if not isinstance(a, _Dual):
        return np.cos(a)
    return _Dual(_cos(a.re), -_sin(a.re) * a.ep, a.level)


def _sqrt(a: object) -> object:
    if not isinstance(a, _Dual):
        return np.sqrt(a)
    r = _sqrt(a.re)
    return _Dual(r, a.ep / (2.0 * r), a.level)


def _atan2(y: object, x: object) -> object:
    lv = max(_level(y), _level(x))
    if lv == 0:
        return np.arctan2(y, x)
    yr, ye = _split(y, lv)
    xr, xe = _split(x, lv)
    # d atan2(y, x) = (x dy − y dx) / (x² + y²)
    return _Dual(_atan2(yr, xr), (xr * ye - yr * xe) / (xr * xr + yr * yr), lv)


# --------------------------------------------------------------------------- §3.2.2 Lie rank
Field = Callable[[Sequence[object]], list[object]]


def _g_v1(z: Sequence[object]) -> list[object]:
    return [_cos(z[2]), _sin(z[2]), 0.0, 0.0, 0.0, 0.0]


def _g_w1(z: Sequence[object]) -> list[object]:
    return [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]


def _g_v2(z: Sequence[object]) -> list[object]:
    return [0.0, 0.0, 0.0, _cos(z[5]), _sin(z[5]), 0.0]


def _g_w2(z: Sequence[object]) -> list[object]:
    return [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]


#: Input vector fields ``g_j`` of ``ẋ = Σ_j g_j(x) u_j`` (eq. 3.29), control order.
_FIELDS: dict[str, Field] = {"v1": _g_v1, "omega1": _g_w1, "v2": _g_v2, "omega2": _g_w2}


def _h_range(z: Sequence[object]) -> list[object]:
    dx, dy = z[3] - z[0], z[4] - z[1]
    return [_sqrt(dx * dx + dy * dy)]


def _h_bearing(z: Sequence[object]) -> list[object]:
    # Unwrapped eq. 3.12: wrapping adds a piecewise-constant 2π k, which no derivative sees.
    dx, dy = z[3] - z[0], z[4] - z[1]
    return [_atan2(dy, dx) - z[2], _atan2(-dy, -dx) - z[5]]


def _measurement_fn(measurement: str) -> Callable[[Sequence[object]], list[object]]:
    use_range, use_bearing = _measurement_flags(measurement)

    def h(z: Sequence[object]) -> list[object]:
        return (_h_range(z) if use_range else []) + (_h_bearing(z) if use_bearing else [])

    return h


def _lie(phi: Callable, field: Field) -> Callable:
    """``x ↦ L_g φ(x) = ∇φ(x) · g(x)``: evaluate φ at ``x + g(x) ε`` and keep the ε part."""

    def lie_phi(z: Sequence[object]) -> list[object]:
        lv = max(_level(c) for c in z) + 1
        out = phi([_Dual(zi, gi, lv) for zi, gi in zip(z, field(z), strict=True)])
        return [_split(o, lv)[1] for o in out]

    return lie_phi


def lie_words(order: int) -> list[tuple[str, ...]]:
    """Every word of input fields of length 0..``order``, shortest first.

    A word ``(a, b)`` stands for ``L_{g_b} L_{g_a} h`` (``g_a`` applied first).
    """
    if not (isinstance(order, int | np.integer) and not isinstance(order, bool) and order >= 0):
        raise ValueError(f"expected order as a non-negative integer, got {order!r}")
    return [w for n in range(order + 1) for w in itertools.product(INPUT_FIELDS, repeat=n)]


def lie_observability_matrix(
    x: np.ndarray, measurement: str = "range", order: int = 2
) -> np.ndarray:
    """Gradients of the measurement and its Lie derivatives along the input fields.

    Rows are ``∇ L_w h_i`` for every measurement component ``h_i`` (range first,
    then β1, β2) and every word ``w`` of :func:`lie_words` (``order``), evaluated
    exactly by forward differentiation with nested dual numbers.

    Parameters
    ----------
    x : ndarray, shape (..., 6)
        Joint states [m, m, rad, m, m, rad] with the vehicles apart (ρ > 1e-6 m).
    measurement : {'range', 'bearing', 'range+bearing'}
        Measurement set (eq. 3.12).
    order : int
        Longest word of Lie derivatives; 2 reaches the maximal rank 3 at every state
        with ρ > 0.  The number of rows grows as 4^order.

    Returns
    -------
    ndarray, shape (..., m · len(lie_words(order)), 6)
        Row ``i · n_words + j`` is ``∇ L_{w_j} h_i``.
    """
    x = _finite_array(x, "x")
    if x.ndim < 1 or x.shape[-1] != 6:
        raise ValueError(f"expected x with shape (..., 6), got {x.shape}")
    h = _measurement_fn(measurement)
    words = lie_words(order)
    _check_separation(x)
    batch = x.shape[:-1]
    rows: list[np.ndarray] = []
    for word in words:
        phi = h
        for name in word:
            phi = _lie(phi, _FIELDS[name])
        grad = []
        for i in range(6):
            z = [_Dual(x[..., j], 1.0 if j == i else 0.0, 1) for j in range(6)]
            grad.append([np.broadcast_to(_split(o, 1)[1], batch) for o in phi(z)])
        rows.append(np.stack([np.stack(g, axis=-1) for g in zip(*grad, strict=True)], axis=-2))
    # rows[w] has shape (..., m, 6); order them component-major.
    stacked = np.swapaxes(np.stack(rows, axis=-3), -3, -2)  # (..., m, n_words, 6)
    return stacked.reshape(batch + (-1, 6))


def _balanced(obs: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``O D`` with ``D = diag(ρ, ρ, 1, ρ, ρ, 1)``, each row then scaled to unit max.

    Scaling columns and rows by nonzero factors changes neither the rank nor (mapped
    back through ``D``) the null space, but it puts metres and radians, and Lie
    derivatives of different orders (which scale with different powers of 1/ρ), on
    one scale, so the relative tolerance means the same at 3 m and at 30 km.
    Returns the balanced matrix and the diagonal of ``D`` (..., 6).
    """
    rho = models.range_model(x)[..., None]
    d = np.where(np.isin(np.arange(6), models.HEADING_IDX), 1.0, rho)  # (..., 6)
    B = obs * d[..., None, :]
    top = np.abs(B).max(axis=-1, keepdims=True)
    return np.divide(B, top, out=np.zeros_like(B), where=top > 0), d


def lie_observability_rank(
    x: np.ndarray, measurement: str = "range", order: int = 2, rtol: float = RANK_RTOL
) -> np.ndarray:
    """Nonlinear observability rank at each state (Hermann–Krener rank condition).

    The rank is that of :func:`lie_observability_matrix` after balancing rows and
    columns (positions in units of the range ρ, each row scaled to unit maximum),
    with singular values counted above ``rtol`` times the largest.

    Parameters
    ----------
    x : ndarray, shape (..., 6)
        Joint states.
    measurement, order
        As :func:`lie_observability_matrix`.
    rtol : float
        Relative singular-value tolerance (:data:`RANK_RTOL`).

    Returns
    -------
    ndarray of int, shape (...)
        Rank of the observability matrix at each state (3 at every state with ρ > 0).
    """
    rtol = _check_rtol(rtol)
    x = _finite_array(x, "x")
    B, _ = _balanced(lie_observability_matrix(x, measurement, order), x)
    s = np.linalg.svd(B, compute_uv=False)
    return (s > rtol * s[..., :1]).sum(axis=-1)


def lie_observability(
    x: np.ndarray, measurement: str = "range", order: int = 2, rtol: float = RANK_RTOL
) -> RankResult:
    """Rank and unobservable directions at one state ``x`` (6,).

    ``matrix`` is the raw observability matrix; ``singular_values`` are those of its
    balanced form (see :func:`lie_observability_rank`); ``null_space`` is an
    orthonormal basis of the unobservable directions in state coordinates.
    """
    x = _finite_array(x, "x")
    if x.shape != (6,):
        raise ValueError(f"expected one state with shape (6,), got {x.shape}")
    rtol = _check_rtol(rtol)
    obs = lie_observability_matrix(x, measurement, order)
    B, d = _balanced(obs, x)
    res = _rank_result(B, rtol)
    null = np.linalg.qr(d[:, None] * res.null_space)[0] if res.null_space.size else res.null_space
    return RankResult(
        matrix=obs, rank=res.rank, singular_values=res.singular_values, null_space=null, rtol=rtol
    )


def pair_symmetry_directions(x: np.ndarray) -> np.ndarray:
    """Generators of the rigid motions of the formation at ``x``, rows of shape (..., 3, 6).

    Translation along x, translation along y, and rotation of positions and
    headings about the origin: the directions no relative measurement can see.
    """
    x = _finite_array(x, "x")
    if x.ndim < 1 or x.shape[-1] != 6:
        raise ValueError(f"expected x with shape (..., 6), got {x.shape}")
    G = np.zeros(x.shape[:-1] + (3, 6))
    G[..., 0, [0, 3]] = 1.0
    G[..., 1, [1, 4]] = 1.0
    G[..., 2, 0], G[..., 2, 1], G[..., 2, 2] = -x[..., 1], x[..., 0], 1.0
    G[..., 2, 3], G[..., 2, 4], G[..., 2, 5] = -x[..., 4], x[..., 3], 1.0
    return G


def thesis_eq_3_22(x: np.ndarray) -> np.ndarray:
    """The thesis's observability matrix (eq. 3.22) as printed, for comparison, (..., 6, 6).

    Rows: the range and both bearing rows of ``H`` (eq. 3.20), then the gradients of
    its "first Lie derivative" ``[ρ, −θ1, −θ2]``, obtained as ``∇h · x`` (the state in
    place of the vector field).  Its rank is 4, but its rows ``−e_θ1`` and ``−e_θ2``
    are not in the observability codistribution: they are not orthogonal to the
    rotation of the formation (:func:`pair_symmetry_directions`), which no relative
    measurement can detect.
    """
    x = _finite_array(x, "x")
    if x.ndim < 1 or x.shape[-1] != 6:
        raise ValueError(f"expected x with shape (..., 6), got {x.shape}")
    _check_separation(x)
    H = models.measurement_jacobian(x, use_bearing=True)  # (..., 3, 6)
    rows = np.zeros(x.shape[:-1] + (3, 6))
    rows[..., 0, :] = H[..., 0, :]
    rows[..., 1, 2] = -1.0
    rows[..., 2, 5] = -1.0
    return np.concatenate([H, rows], axis=-2)


# --------------------------------------------------------------------------- §3.3 Gramian
def position_jacobians(states: np.ndarray, measurement: str = "range") -> np.ndarray:
    """``J_k = ∂h(x_k)/∂[x1o, y1o, x2o, y2o]`` along given states, shape (..., K+1, m, 4).

    With the headings fixed by the input, ``∂p_i(t_k)/∂p_io = I`` (eq. 3.32–3.35),
    so ``J_k`` is the position columns of ``H(x_k)`` (eq. 3.20): for the range
    ``[−u_k, u_k]`` with ``u_k = (p2 − p1)/ρ``; for each bearing ``[n_k, −n_k]/ρ``
    with ``n_k = (Δy, −Δx)/ρ``.  Rows at samples where the vehicles coincide
    (ρ < :data:`MIN_RANGE`) are zero: no measurement is taken there, as in the EKF.
    """
    X = _check_states(states)
    use_range, use_bearing = _measurement_flags(measurement)
    parts = []
    with np.errstate(divide="ignore", invalid="ignore"):
        if use_range:
            parts.append(models.range_jacobian(X)[..., None, :])
        if use_bearing:
            parts.append(models.bearing_jacobian(X))
    J = np.concatenate(parts, axis=-2)[..., POSITION_COLUMNS]
    apart = models.range_model(X) >= MIN_RANGE
    return np.where(apart[..., None, None], J, 0.0)


def _simulated_outputs(
    states: np.ndarray, controls: np.ndarray, dt: float, p0_shift: np.ndarray, measurement: str
) -> np.ndarray:
    """Outputs along trajectories re-simulated (eq. 3.11) from shifted initial positions."""
    use_range, use_bearing = _measurement_flags(measurement)
    x = np.broadcast_to(states[0], p0_shift.shape[:-1] + (6,)).copy()
    x[..., POSITION_COLUMNS] += p0_shift
    out = [x]
    for k in range(controls.shape[0]):
        x = models.pair_step(x, controls[k], dt)
        out.append(x)
    X = np.stack(out, axis=-2)
    parts = []
    if use_range:
        parts.append(models.range_model(X)[..., None])
    if use_bearing:
        parts.append(models.bearing_model(X))
    return np.concatenate(parts, axis=-1)


def observability_gramian(
    states: np.ndarray,
    measurement: str = "range",
    meas_cov: np.ndarray | None = None,
    max_range: float = np.inf,
    method: str = "analytic",
    controls: np.ndarray | None = None,
    dt: float | None = None,
    eps: float = 1e-2,
) -> np.ndarray:
    """Empirical local observability Gramian of the initial positions, shape (..., 4, 4).

    ``W = Σ_k J_kᵀ R⁻¹ J_k`` over the samples ``k = 0..K`` whose range is within
    ``max_range`` (and at least :data:`MIN_RANGE`, where the EKF gates too), with
    ``J_k = ∂h(x_k)/∂[x1o, y1o, x2o, y2o]`` and the headings given by the input
    (thesis §3.3).  ``W`` is the Fisher information of the
    initial positions from the whole measurement record; its null space is the
    local counterpart of the thesis's space of unobservability.

    Parameters
    ----------
    states : ndarray, shape (..., K+1, 6)
        Nominal joint states, batched over leading axes.
    measurement : {'range', 'bearing', 'range+bearing'}
        Measurement set.
    meas_cov : ndarray, shape (m, m), optional
        Measurement covariance R; identity when omitted (then ``W = Σ J_kᵀ J_k``).
    max_range : float
        Samples with a larger range carry no measurement [m].
    method : {'analytic', 'fd'}
        ``'analytic'`` uses :func:`position_jacobians`; ``'fd'`` re-simulates the
        trajectory from initial positions shifted by ±``eps`` and differentiates
        the outputs centrally (needs ``controls``, ``dt``; one trajectory only).
    controls : ndarray, shape (K, 4), optional
        Commanded controls (``'fd'`` only).
    dt : float, optional
        Step [s] (``'fd'`` only).
    eps : float
        Finite-difference step [m] (``'fd'`` only).
    """
    X = _check_states(states)
    use_range, use_bearing = _measurement_flags(measurement)
    m = int(use_range) + 2 * int(use_bearing)
    Rinv = _check_meas_cov(meas_cov, m)
    if not (max_range > 0):
        raise ValueError(f"expected a positive max_range [m], got {max_range!r}")
    if method == "analytic":
        J = position_jacobians(X, measurement)
    elif method == "fd":
        J = _fd_position_jacobians(X, controls, dt, eps, measurement)
    else:
        raise ValueError(f"unknown method {method!r}; expected 'analytic' or 'fd'")
    rho = models.range_model(X)
    active = (rho <= max_range) & (rho >= MIN_RANGE)
    J = np.where(active[..., None, None], J, 0.0)
    # W = Σ_k J_kᵀ R⁻¹ J_k
    return np.einsum("...kai,ab,...kbj->...ij", J, Rinv, J)


def _fd_position_jacobians(
    X: np.ndarray, controls: object, dt: object, eps: float, measurement: str
) -> np.ndarray:
    if X.ndim != 2:
        raise ValueError(f"method 'fd' takes one trajectory (K+1, 6), got states {X.shape}")
    if controls is None or dt is None:
        raise ValueError("method 'fd' needs controls and dt")
    U = _check_controls(controls, X.shape)
    dt = _check_dt(dt)
    if not (np.isfinite(eps) and eps > 0):
        raise ValueError(f"expected a positive finite eps [m], got {eps!r}")
    shifts = np.concatenate([np.eye(4), -np.eye(4)]) * eps  # (8, 4)
    Y = _simulated_outputs(X, U, dt, shifts, measurement)  # (8, K+1, m)
    diff = Y[:4] - Y[4:]
    if MEASUREMENTS[measurement][1]:
        diff[..., -2:] = models.wrap_angle(diff[..., -2:])  # bearings are angles
    return np.moveaxis(diff / (2.0 * eps), 0, -1)  # (K+1, m, 4)


def _check_controls(controls: object, states_shape: tuple[int, ...]) -> np.ndarray:
    U = np.asarray(controls, dtype=float)
    want = states_shape[:-2] + (states_shape[-2] - 1, 4)
    if U.shape != want:
        raise ValueError(
            f"expected controls with shape {want} for states {states_shape}, got {U.shape}"
        )
    return _finite_array(U, "controls")


def _check_dt(dt: object) -> float:
    try:
        val = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"expected dt as a positive finite number [s], got {dt!r}") from None
    if not (np.isfinite(val) and val > 0):
        raise ValueError(f"expected dt as a positive finite number [s], got {dt!r}")
    return val


def relative_gramian(W: np.ndarray) -> np.ndarray:
    """Gramian on the relative initial position, ``Qᵀ W Q`` with Q = :data:`RELATIVE_BASIS`.

    For relative measurements the translations are exact null directions of ``W``,
    so the eigenvalues of ``W`` are ``{0, 0}`` and those of this (..., 2, 2) matrix.
    """
    W = _finite_array(W, "W")
    if W.ndim < 2 or W.shape[-2:] != (4, 4):
        raise ValueError(f"expected W with shape (..., 4, 4), got {W.shape}")
    return RELATIVE_BASIS.T @ W @ RELATIVE_BASIS


@dataclass(frozen=True)
class GramianSpectrum:
    """Spectrum of one Gramian of the initial positions.

    Attributes
    ----------
    gramian : ndarray, shape (4, 4)
        ``W`` (units of the information, 1/m² when R is given in m²).
    eigenvalues : ndarray, shape (4,)
        Ascending, clipped at 0 (round-off can make a null eigenvalue slightly negative).
    eigenvectors : ndarray, shape (4, 4)
        Columns, matching ``eigenvalues``.
    rank : int
        Eigenvalues above ``rtol · λ_max``.
    null_dim : int
        ``4 − rank``: dimension of the numerical null space.
    relative_eigenvalues : ndarray, shape (2,)
        Ascending eigenvalues of :func:`relative_gramian` (translations projected out).
    rtol : float
        Tolerance used.
    """

    gramian: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    rank: int
    null_dim: int
    relative_eigenvalues: np.ndarray
    rtol: float

    @property
    def null_space(self) -> np.ndarray:
        """Orthonormal basis (4, null_dim) of the unobservable initial displacements."""
        return self.eigenvectors[:, : self.null_dim]

    @property
    def smallest_nonzero(self) -> float:
        """Smallest eigenvalue above the tolerance (``nan`` when W = 0)."""
        return float(self.eigenvalues[self.null_dim]) if self.rank else float("nan")

    @property
    def min_relative_eigenvalue(self) -> float:
        """Smallest eigenvalue beyond the two always-unobservable translations."""
        lam = self.relative_eigenvalues
        return float(lam[0]) if lam[0] > self.rtol * lam[1] else 0.0

    @property
    def condition_number(self) -> float:
        """``λ_max / λ_min`` of the relative Gramian; ``inf`` when it is numerically singular.

        The full ``W`` always has condition number ``inf`` (the translations); this
        is the condition number of what relative measurements could determine.
        """
        lam = self.relative_eigenvalues
        return float(lam[1] / lam[0]) if lam[0] > self.rtol * lam[1] else float("inf")


def gramian_spectrum(W: np.ndarray, rtol: float = RANK_RTOL) -> GramianSpectrum:
    """Eigen-decomposition, rank and null-space dimension of one Gramian ``W`` (4, 4).

    An eigenvalue is numerically zero when it is at most ``rtol`` times the largest
    (:data:`RANK_RTOL`); a zero Gramian (no measurement at all) has rank 0.
    """
    rtol = _check_rtol(rtol)
    W = _finite_array(W, "W")
    if W.shape != (4, 4):
        raise ValueError(f"expected one Gramian with shape (4, 4), got {W.shape}")
    if not np.allclose(W, W.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(W).max())):
        raise ValueError("W must be symmetric")
    lam, vec = np.linalg.eigh(W)
    lam = np.clip(lam, 0.0, None)
    top = lam[-1]
    rank = int((lam > rtol * top).sum()) if top > 0 else 0
    rel = np.clip(np.linalg.eigvalsh(relative_gramian(W)), 0.0, None)
    return GramianSpectrum(
        gramian=W,
        eigenvalues=lam,
        eigenvectors=vec,
        rank=rank,
        null_dim=4 - rank,
        relative_eigenvalues=rel,
        rtol=rtol,
    )


# --------------------------------------------------------------------------- nonlinear check
def indistinguishability(
    states: np.ndarray,
    radius: float,
    measurement: str = "range",
    meas_cov: np.ndarray | None = None,
    n_angles: int = 720,
) -> tuple[float, np.ndarray]:
    """How well the best other start at distance ``radius`` mimics the outputs.

    Translations are exact symmetries, so only the relative initial position
    ``Δ0 = p2o − p1o`` matters.  This returns

        d(r) = min_{‖δ‖ = r} sqrt( Σ_k ‖R^{-1/2} (h_k(Δ0 + δ) − h_k(Δ0))‖² )

    (bearing differences wrapped), found on a grid of ``n_angles`` directions and
    refined by a bounded scalar search.  ``d(r) = 0`` means a curve of
    indistinguishable starts passes at distance r (the thesis's space of
    unobservability: straight, in phase); a first-order null direction with
    ``d(r) > 0`` is observable at second order only (out of phase at A = 0).
    With ``R`` given, ``d`` is in standard deviations of the measurement record.

    Parameters
    ----------
    states : ndarray, shape (K+1, 6)
        One nominal trajectory.
    radius : float
        Distance of the alternative relative start [m].
    measurement, meas_cov
        As :func:`observability_gramian`.
    n_angles : int
        Directions on the search grid.

    Returns
    -------
    d : float
        The minimum output difference.
    delta : ndarray, shape (2,)
        The minimizing relative displacement δ [m].
    """
    X = _check_states(states, min_steps=1)
    if X.ndim != 2:
        raise ValueError(f"expected one trajectory with shape (K+1, 6), got {X.shape}")
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"expected a positive finite radius [m], got {radius!r}")
    if not (isinstance(n_angles, int | np.integer) and n_angles >= 8):
        raise ValueError(f"expected n_angles as an integer ≥ 8, got {n_angles!r}")
    use_range, use_bearing = _measurement_flags(measurement)
    m = int(use_range) + 2 * int(use_bearing)
    Rinv = _check_meas_cov(meas_cov, m)
    L = np.linalg.cholesky(Rinv)  # R⁻¹ = L Lᵀ, so ‖Lᵀ e‖² = eᵀ R⁻¹ e
    _check_separation(X)
    rel = X[:, 3:5] - X[:, 0:2]  # (K+1, 2)
    head = X[:, [2, 5]]

    def outputs(d: np.ndarray) -> np.ndarray:  # d (..., 2) → (..., K+1, m)
        r = rel + d[..., None, :]
        parts = []
        if use_range:
            parts.append(np.hypot(r[..., 0], r[..., 1])[..., None])
        if use_bearing:
            phi = np.arctan2(r[..., 1], r[..., 0])
            parts.append(np.stack([phi - head[:, 0], phi + np.pi - head[:, 1]], axis=-1))
        return np.concatenate(parts, axis=-1)

    y0 = outputs(np.zeros(2))

    def cost(angle: np.ndarray) -> np.ndarray:
        """Squared output difference (smooth at its zeros, unlike its root)."""
        d = radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        e = outputs(d) - y0
        if use_bearing:
            e[..., -2:] = models.wrap_angle(e[..., -2:])
        # ‖Lᵀ e_k‖² = e_kᵀ R⁻¹ e_k, summed over the record
        return (np.einsum("...ka,ab->...kb", e, L) ** 2).sum(axis=(-2, -1))

    grid = np.linspace(0.0, 2 * np.pi, n_angles, endpoint=False)
    values = np.concatenate([cost(chunk) for chunk in np.array_split(grid, max(1, n_angles // 90))])
    i = int(np.argmin(values))
    step = 2 * np.pi / n_angles
    # Search the offset from the grid point, so the tolerance on it is absolute.
    res = minimize_scalar(
        lambda t: float(cost(np.array(grid[i] + t))),
        bounds=(-step, step),
        method="bounded",
        options={"xatol": 1e-14},
    )
    best = min((values[i], grid[i]), (res.fun, grid[i] + res.x))
    return float(np.sqrt(best[0])), radius * np.array([np.cos(best[1]), np.sin(best[1])])


# --------------------------------------------------------------------------- planning cost
_GRAMIAN_MEASURES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    # eigenvalues of the relative Gramian, ascending, shape (..., 2)
    "min_eig": lambda lam: lam[..., 0],
    "inv_cond": lambda lam: np.divide(
        lam[..., 0], lam[..., 1], out=np.zeros_like(lam[..., 0]), where=lam[..., 1] > 0
    ),
}


def _gramian_measure(mode: str) -> Callable[[np.ndarray], np.ndarray]:
    try:
        return _GRAMIAN_MEASURES[mode]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown mode {mode!r}; expected one of {', '.join(_GRAMIAN_MEASURES)}"
        ) from None


def gramian_cost(
    states: np.ndarray,
    controls: np.ndarray,
    dt: float,
    measurement: str = "range",
    mode: str = "min_eig",
    meas_cov: np.ndarray | None = None,
    max_range: float = np.inf,
) -> np.ndarray:
    """Observability cost of candidate paths, batched: lower is more observable.

    The measure is taken on the relative Gramian (:func:`relative_gramian`) of the
    continuous-time information ``W_c = Δt Σ_k J_kᵀ R⁻¹ J_k ≈ ∫ Jᵀ R⁻¹ J dt``
    (so it does not depend on the step size), because the full ``W`` always has
    the two translations in its null space and its smallest eigenvalue is 0 for
    every path.  The cost is the negated measure:

    * ``'min_eig'`` — ``−λ_min(W_c,rel)`` [s/m² with R in m², s without R]; 0 for
      a path whose line of sight never turns;
    * ``'inv_cond'`` — ``−λ_min/λ_max`` of ``W_c,rel``, in [−1, 0], scale free.

    Parameters
    ----------
    states : ndarray, shape (..., K+1, 6)
        Candidate joint state sequences, batched over leading axes.
    controls : ndarray, shape (..., K, 4)
        Their controls.  With the headings fixed by the input the Gramian depends
        on the states alone; the controls are checked for consistent shape.
    dt : float
        Step [s].
    measurement : {'range', 'bearing', 'range+bearing'}
        Measurement set.
    mode : {'min_eig', 'inv_cond'}
        Which measure.
    meas_cov : ndarray, shape (m, m), optional
        Measurement covariance R (identity when omitted).
    max_range : float
        Samples beyond this range carry no information [m].

    Returns
    -------
    ndarray, shape (...)
        Cost of each candidate.
    """
    X = _check_states(states, min_steps=2)
    _check_controls(controls, X.shape)
    dt = _check_dt(dt)
    measure = _gramian_measure(mode)
    W = dt * observability_gramian(X, measurement, meas_cov=meas_cov, max_range=max_range)
    return -measure(np.clip(np.linalg.eigvalsh(relative_gramian(W)), 0.0, None))


def cost_from_gramian(W: np.ndarray, mode: str = "min_eig") -> np.ndarray:
    """The cost of :func:`gramian_cost` from Gramians already summed, shape (...,).

    ``W`` (..., 4, 4) is a sum of :func:`observability_gramian` terms, e.g. a tree
    node's accumulated along its branch; multiply by ``dt`` first to match
    :func:`gramian_cost` in ``'min_eig'`` mode.
    """
    measure = _gramian_measure(mode)
    return -measure(np.clip(np.linalg.eigvalsh(relative_gramian(W)), 0.0, None))
