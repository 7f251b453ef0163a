"""The right-invariant EKF on SE(2)ᴺ as a part (Barrau & Bonnabel 2017).

Each vehicle's pose is the group element ``X = (R(θ), p)`` of SE(2); the
team's state is N of them.  The right-invariant error of an estimate ``X̂`` is
``η = X̂ X⁻¹ = exp(ξ)`` with ``ξ = (ρx, ρy, φ)`` per vehicle (in the state's
order), and the filter's covariance is that of ``ξ`` (A. Barrau and
S. Bonnabel, "The invariant extended Kalman filter as a stable observer", IEEE
TAC 62(4), 2017; the SE(2) form as in their "Invariant Kalman filtering",
Annual Review of Control, Robotics, and Autonomous Systems 1, 2018, §3–4).

Coordinates.  To first order ``x̂ − x = A(x̂) ξ`` with, per vehicle::

    A = [[1, 0, −p̂y],        A⁻¹ = [[1, 0,  p̂y],
         [0, 1,  p̂x],               [0, 1, −p̂x],
         [0, 0,  1  ]]              [0, 0,  1  ]]

(``(A − I)² = 0``, so :func:`frame` applies A or A⁻¹ in place).  The kernels
take and return covariances in state coordinates; :func:`begin` and
:func:`export` convert, and the NEES is taken in ``ξ`` with the exact
logarithm (:func:`log_error`).

Prediction.  The unicycle's Euler step (thesis eq. 3.11) is
``X_{k+1} = X_k U_k`` with ``U_k = (R(ω Δt), (v Δt, 0))``: right
multiplication by the input, so the dynamics are group affine and the
noise-free error is constant, ``η_{k+1} = η_k``.  Linearised, with the model's
own Jacobians ``F``, ``Γ`` at ``x̂_k`` (the EKF's)::

    ξ_{k+1} = A(x̂_{k+1})⁻¹ F A(x̂_k) ξ_k + A(x̂_{k+1})⁻¹ Γ w

and ``A(x̂_{k+1})⁻¹ F A(x̂_k) = I`` exactly for the unicycle (the filter is
told nothing about the model: it takes ``F`` from it and the identity
follows).  So ``P⁻ = P + A'⁻¹ Γ Σu Γᵀ A'⁻ᵀ``: the estimate-dependent part of
the EKF's ``F`` is gone, which is what makes the InEKF's linearisation
independent of the heading error.

Update.  Range, bearing and beacon rows are **not** of the invariant form
``y = X b``, so they are linearised to first order in the right-invariant
error at the prediction: ``h(x) ≈ h(x̂) − H A(x̂) ξ`` with ``H`` the sensors'
Jacobian, i.e. ``H_ξ = −H A`` (Barrau & Bonnabel 2017, §V, the "non-invariant
observations" case; the sign is absorbed below).  Computed as: ``P_s = A P Aᵀ``,
the EKF's Joseph update of ``P_s`` with ``H`` (gain ``K_s``, PSD floor), ``P⁺ =
A⁻¹ P_s⁺ A⁻ᵀ`` — the same numbers as the Joseph form with ``H_ξ``, since
``A`` is a change of coordinates — and the estimate retracted on the group::

    ξ̂ = A⁻¹ K_s (z − h(x̂)),    X̂⁺ = exp(ξ̂) X̂

(first order: ``x̂⁺ = x̂ + K_s y``, the EKF's correction).  ``exp`` is SE(2)'s:
``exp(ρ, φ) = (R(φ), V(φ) ρ)``, ``V = [[sin φ, −(1 − cos φ)], [1 − cos φ, sin φ]] / φ``.
"""

from __future__ import annotations

import numpy as np

from estimation import layout
from estimation.filters import ekf
from estimation.filters.ekf import symmetrize  # noqa: F401
from estimation.jit import inline
from estimation.models import _Entries, wrap_angle

#: Below this |φ| [rad] ``V(φ)`` is taken by its series (``1 − φ²/6``, ``φ/2 − φ³/24``).
SMALL_ANGLE = 1e-4


@inline
def frame(P, x, ppos, hidx, sign: float, n: int) -> None:
    """In place: ``P ← A P Aᵀ`` (``sign = 1``) or ``A⁻¹ P A⁻ᵀ`` (``sign = −1``) at the poses ``x``.

    ``A − I`` has, per vehicle i, ``−p̂y`` at (px_i, θ_i) and ``p̂x`` at (py_i, θ_i);
    rows first, then columns (``(A − I)² = 0``: the θ row and column are read,
    never written).  ``P`` and ``x`` may be numpy arrays batched over leading
    axes wrapped in :class:`estimation.models._Entries`.
    """
    for i in range(hidx.shape[0]):
        h = hidx[i]
        px = ppos[i, 0]
        py = ppos[i, 1]
        ax = -sign * x[py]
        ay = sign * x[px]
        for j in range(n):
            P[px, j] += ax * P[h, j]
            P[py, j] += ay * P[h, j]
        for j in range(n):
            P[j, px] += ax * P[j, h]
            P[j, py] += ay * P[j, h]


@inline
def retract(x, d, ppos, hidx) -> None:
    """In place: ``X̂ ← exp(A⁻¹ d) X̂`` per vehicle, ``d`` a correction in state coordinates."""
    for i in range(hidx.shape[0]):
        h = hidx[i]
        px = ppos[i, 0]
        py = ppos[i, 1]
        phi = d[h]
        rx = d[px] + x[py] * phi  # ρ = A⁻¹ d
        ry = d[py] - x[px] * phi
        exp_left(x, px, py, h, rx, ry, phi)


@inline
def exp_left(x, px: int, py: int, h: int, rx: float, ry: float, phi: float) -> None:
    """In place, one pose: ``X̂ ← exp(ξ) X̂`` with ``ξ = (ρx, ρy, φ)`` [m, m, rad].

    ``exp(ρ, φ) = (R(φ), V(φ) ρ)``, so ``p̂ ← R(φ) p̂ + V(φ) ρ`` and ``θ̂ ← θ̂ + φ``.
    """
    if abs(phi) < SMALL_ANGLE:
        a = 1.0 - phi * phi / 6.0
        b = phi / 2.0 - phi * phi * phi / 24.0
    else:
        a = np.sin(phi) / phi
        b = (1.0 - np.cos(phi)) / phi
    co = np.cos(phi)
    si = np.sin(phi)
    X = x[px]
    Y = x[py]
    x[px] = co * X - si * Y + a * rx - b * ry  # R(φ) p̂ + V(φ) ρ
    x[py] = si * X + co * Y + b * rx + a * ry
    x[h] = x[h] + phi


@inline
def begin(P, x, ppos, hidx) -> None:
    """In place: ``P ← A(x)⁻¹ P A(x)⁻ᵀ``, a state-coordinate covariance into ``ξ``."""
    frame(P, x, ppos, hidx, -1.0, P.shape[0])


@inline
def export(P, x, Pw, ppos, hidx):
    """``A(x) P A(x)ᵀ`` into ``Pw``: the covariance in state coordinates (first order)."""
    n = P.shape[0]
    for a in range(n):
        for b in range(n):
            Pw[a, b] = P[a, b]
    frame(Pw, x, ppos, hidx, 1.0, n)
    return Pw


@inline
def predict(
    model_step, model_jacobian, P, x, mean, um, q, dt, vmod, soff, coff, fe, nfe, gp, ngp,
    ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw, fpar,
) -> None:  # fmt: skip
    """``P ← A(x̂')⁻¹ (F A(x̂) P A(x̂)ᵀ Fᵀ + Γ Σu Γᵀ) A(x̂')⁻ᵀ`` (``= P + A'⁻¹ Γ Σu Γᵀ A'⁻ᵀ``).

    ``x̂' = f(x̂, ũ)``; the EKF's prediction does the middle (the model's own
    Jacobians at the prior).  With ``mean`` the estimate becomes ``x̂'``.
    """
    n = P.shape[0]
    frame(P, x, ppos, hidx, 1.0, n)
    for a in range(n):
        xv[a] = x[a]
    ekf.predict(model_step, model_jacobian, P, xv, True, um, q, dt, vmod, soff, coff, fe, nfe,
                gp, ngp, ppos, hidx, amask, fv1, gv1, fv, gv, sig, xv, Pw, fpar)  # fmt: skip
    frame(P, xv, ppos, hidx, -1.0, n)
    if mean:
        for a in range(n):
            x[a] = xv[a]


@inline
def update(
    row_value, row_gradient, P, x, mean, t, sel, z, kinds, idx, par, cols, ncols, wrap, R,
    hval, y, B, S, SR, K, D, scale, sig, xv, Pw, ppos, hidx, psd_rtol, fpar,
) -> None:  # fmt: skip
    """First order in the right-invariant error: ``A P Aᵀ``, the EKF's Joseph update, back, retract.

    The correction ``K_s y`` is gathered in ``xv`` and retracted on the group
    (:func:`retract`); without ``mean`` only ``P`` (``x`` the nominal state).
    """
    n = P.shape[0]
    frame(P, x, ppos, hidx, 1.0, n)
    ekf.innovations(row_value, row_gradient, x, mean, t, sel, z, kinds, idx, par, wrap, hval, y)
    for a in range(n):
        xv[a] = 0.0
    ekf.joseph_update(P, xv, mean, t, sel, cols, ncols, hval, R, y, B, S, SR, K, D, scale,
                      psd_rtol)  # fmt: skip
    frame(P, x, ppos, hidx, -1.0, n)
    if mean:
        retract(x, xv, ppos, hidx)


# --------------------------------------------------------------------------- numpy side
def _indices(n_state: int) -> tuple[np.ndarray, np.ndarray]:
    """``ppos`` (N, 2) and ``hidx`` (N,) of a team of N unicycle poses."""
    N = layout.vehicles_in_state(n_state)
    return (
        np.array([layout.position_idx(N)[i] for i in range(N)], dtype=np.int64),
        np.asarray(layout.heading_idx(N), dtype=np.int64),
    )


def log_error(est: np.ndarray, truth: np.ndarray, team: object = None) -> np.ndarray:
    """``ξ = log(X̂ X⁻¹)`` per vehicle, ``(ρx, ρy, φ)`` in the state's order, batched [m, m, rad].

    ``φ = wrap(θ̂ − θ)``, ``t = p̂ − R(φ) p`` and ``ρ = V(φ)⁻¹ t``.
    """
    est = np.asarray(est, dtype=float)
    truth = np.broadcast_to(np.asarray(truth, dtype=float), est.shape)
    out = np.empty(est.shape)
    ppos, hidx = _indices(est.shape[-1])
    for (px, py), h in zip(ppos, hidx, strict=True):
        phi = wrap_angle(est[..., h] - truth[..., h])
        co, si = np.cos(phi), np.sin(phi)
        tx = est[..., px] - (co * truth[..., px] - si * truth[..., py])
        ty = est[..., py] - (si * truth[..., px] + co * truth[..., py])
        small = np.abs(phi) < SMALL_ANGLE
        safe = np.where(small, 1.0, phi)
        a = np.where(small, 1.0 - phi**2 / 6.0, np.sin(safe) / safe)
        b = np.where(small, phi / 2.0 - phi**3 / 24.0, (1.0 - np.cos(safe)) / safe)
        det = a * a + b * b  # V = [[a, −b], [b, a]], V⁻¹ = [[a, b], [−b, a]] / det
        out[..., px] = (a * tx + b * ty) / det
        out[..., py] = (-b * tx + a * ty) / det
        out[..., h] = phi
    return out


def invariant_covariance(P: np.ndarray, est: np.ndarray, team: object = None) -> np.ndarray:
    """A state-coordinate covariance in the invariant coordinates at ``est``: ``A⁻¹ P A⁻ᵀ``."""
    out = np.array(P, dtype=float, copy=True)
    ppos, hidx = _indices(out.shape[-1])
    frame(_Entries(out), _Entries(np.asarray(est, dtype=float)), ppos, hidx, -1.0, out.shape[-1])
    return out


def check_team(team) -> None:
    """``ValueError`` unless every vehicle's state is an SE(2) pose ``(x, y, θ)``."""
    layout.check_planar_poses(team, "the inekf runs on SE(2) poses (x, y, θ)")
