"""Observability of the vehicle team, computed: thesis §3.1, §3.2.2 and §3.3 made numerical.

This package owns three analyses and one planning signal built on them, one
module each (inputs are checked in :mod:`.checks`):

1. **Linear rank (§3.1, :mod:`.linear`).**  :func:`linear_observability` stacks
   ``O = [C; CA; …; CA^{n-1}]`` for the 1-D model of eq. 3.1–3.2 and returns its
   rank (2 of 4) and null space: moving both vehicles together, in position and in
   velocity, changes neither the relative range nor the relative velocity.

2. **Nonlinear rank (§3.2.2, :mod:`.lie` with the dual numbers of :mod:`.dual`).**
   The team is drift-free and control-affine, ``ẋ = Σ_j g_j(x) u_j`` with one
   vector field per input (:func:`input_fields`); for the pair::

       g_v1 = [cosθ1, sinθ1, 0, 0, 0, 0]    g_ω1 = [0, 0, 1, 0, 0, 0]
       g_v2 = [0, 0, 0, cosθ2, sinθ2, 0]    g_ω2 = [0, 0, 0, 0, 0, 1]

   The observability codistribution is spanned by the gradients of ``h`` and of
   its repeated Lie derivatives ``L_{g_jk} ⋯ L_{g_j1} h`` along *every* word of
   fields, mixed ones included (Hermann & Krener).  :func:`lie_observability_matrix`
   evaluates those gradients exactly (nested dual numbers running the sensor
   suite's own row formulas, no finite differences) at any batch of states, for
   range only, bearings only, both, or any :class:`~estimation.sensors.SensorSuite`.

   **Result: rank 3 of 6 for all three measurement sets, at every state with
   ρ > 0.**  Range and bearings are relative quantities, invariant under the
   rigid motions SE(2) of the whole formation, and the vector fields commute with
   those motions, so every Lie derivative is invariant as well: the three
   generators (:func:`symmetry_directions`)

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

3. **Empirical local Gramian of the initial positions (§3.3, :mod:`.gramian`).**
   As in the thesis's E-uniform analysis the input, and with it both headings over time,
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

4. **Measures and planning signal (:mod:`.measures`).**  :func:`gramian_spectrum`
   and :func:`indistinguishability` read a Gramian; :func:`gramian_cost` scores a
   batch of candidate paths by the smallest eigenvalue or the inverse condition
   number of the relative Gramian (lower cost = more observable).  ``W`` is a sum over samples, so a
   planner can accumulate it along a tree (parent's ``W`` plus the new edge's,
   without repeating the shared node) and score the sum with
   :func:`cost_from_gramian`.

All functions validate their inputs and raise :class:`ValueError` saying what was
expected and what came.

5. **Teams of N vehicles with beacons (:mod:`.graph`).**  Vehicles joined by
   pair rows form the components of the measurement graph; a component that
   hears no beacon keeps its 3 rigid motions unobservable, one that hears one
   beacon position keeps only the rotation about it, one that hears two keeps
   none.  :func:`predicted_lie_rank` gives ``3N − Σ_c u(c)`` — 3N − 3 for a
   connected range graph without beacon, 3N − 1 with one beacon, 3N with two —
   and the tests hold :func:`lie_observability_rank` to it for N = 3 and 4,
   connected, disconnected, with and without beacons.  The Gramian of the
   initial positions (headings given) loses only the translations of each
   component that hears no beacon: rank 2N − 2 for a connected graph whose lines
   of sight turn, 2N once a beacon is heard from changing directions.

For N vehicles the state is ``(..., 3N)`` and the initial positions ``2N``
(:mod:`estimation.layout`); the analyses above are written for any N, except
:func:`indistinguishability` and :func:`thesis_eq_3_22`, which are the thesis's
two-vehicle constructions.
"""

from estimation.observability.checks import MEASUREMENTS, MIN_RANGE, RANK_RTOL, sensor_suite
from estimation.observability.gramian import (
    RELATIVE_BASIS,
    TRANSLATION_BASIS,
    observability_gramian,
    position_jacobians,
    relative_basis,
    translation_basis,
)
from estimation.observability.graph import predicted_lie_rank, unobservable_per_component
from estimation.observability.lie import (
    INPUT_FIELDS,
    input_fields,
    lie_observability,
    lie_observability_matrix,
    lie_observability_rank,
    lie_words,
    symmetry_directions,
    thesis_eq_3_22,
)
from estimation.observability.linear import (
    RankResult,
    linear_observability,
    linear_observability_matrix,
)
from estimation.observability.measures import (
    GramianSpectrum,
    cost_from_gramian,
    gramian_cost,
    gramian_spectrum,
    indistinguishability,
    relative_gramian,
)

__all__ = [
    "INPUT_FIELDS",
    "MEASUREMENTS",
    "MIN_RANGE",
    "RANK_RTOL",
    "RELATIVE_BASIS",
    "TRANSLATION_BASIS",
    "GramianSpectrum",
    "RankResult",
    "cost_from_gramian",
    "gramian_cost",
    "gramian_spectrum",
    "indistinguishability",
    "input_fields",
    "lie_observability",
    "lie_observability_matrix",
    "lie_observability_rank",
    "lie_words",
    "linear_observability",
    "linear_observability_matrix",
    "observability_gramian",
    "predicted_lie_rank",
    "position_jacobians",
    "relative_basis",
    "relative_gramian",
    "sensor_suite",
    "symmetry_directions",
    "thesis_eq_3_22",
    "translation_basis",
    "unobservable_per_component",
]
