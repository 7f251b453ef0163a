"""Keeping the EKF covariance positive semi-definite when an update exhausts float64.

The Joseph form ``P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ`` is PSD in exact
arithmetic for any gain, but in float64 each entry of ``P⁺`` carries a round-off
error of a few ``ε`` times the magnitudes that were summed (ε = 2.2e-16).  When
a row's noise is far below its prior spread (``σ² ≪ ε · h P hᵀ``, e.g.
``sigma_range = 1e-9`` m against metres of uncertainty) the posterior variance
along that row, ``h P⁺ hᵀ ≈ σ²``, is below that round-off: it comes out with an
arbitrary sign, and ``P⁺`` has a negative eigenvalue (−2.4e-15 m² in issue 11,
which made NEES −9e24).

The rule, applied after every update by the numba kernel and by
:func:`estimation.ekf.update` alike:

* **detect** — a taken row ``u`` whose posterior variance ``h_u P⁺ h_uᵀ`` is below
  ``PSD_RTOL · |h_u| |P⁻| |h_u|ᵀ`` (the round-off scale of that quadratic form at
  the prior, with absolute values entry by entry) has lost every significant digit;
* **repair** — then ``P⁺`` is replaced by its symmetric eigen-clip
  ``V max(Λ, τ) Vᵀ`` with the floor ``τ = PSD_RTOL · max diag P⁺``: eigenvalues
  below float64's resolution of ``P⁺`` are raised to it (a *documented floor*:
  the covariance is then larger than the exact one along the over-precise
  direction, by at most ``τ``).

For ordinary noise the detection never fires and ``P⁺`` is untouched (the
results are bit-for-bit those of the plain Joseph form).  The floor keeps NEES
finite and positive; it does not make an EKF consistent whose linearisation
error exceeds its noise (tiny ``σ`` with large prior spread is *overconfident*,
and ANEES says so).
"""

from __future__ import annotations

import numpy as np

#: Relative resolution of a covariance entry: 64 ε ≈ 1.4e-14 (a few ε per summed term).
PSD_RTOL = 64.0 * np.finfo(np.float64).eps


def lost_rows(P_post: np.ndarray, P_prior: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Runs where a row of ``H`` (zero rows: not taken) lost its posterior variance, shape (...).

    ``h P⁺ hᵀ < PSD_RTOL · |h| |P⁻| |h|ᵀ`` for some nonzero row ``h`` of ``H`` (..., m, 3N).
    """
    post = np.einsum("...ui,...ij,...uj->...u", H, P_post, H)
    scale = np.einsum("...ui,...ij,...uj->...u", np.abs(H), np.abs(P_prior), np.abs(H))
    return ((post < PSD_RTOL * scale) & (scale > 0)).any(axis=-1)


def eigen_floor(P: np.ndarray) -> np.ndarray:
    """``V max(Λ, τ) Vᵀ`` with ``τ = PSD_RTOL · max diag P``, batched over leading axes."""
    w, V = np.linalg.eigh(P)
    tau = PSD_RTOL * np.diagonal(P, axis1=-2, axis2=-1).max(axis=-1)
    w = np.maximum(w, tau[..., None])
    out = (V * w[..., None, :]) @ np.swapaxes(V, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def keep_psd(P_post: np.ndarray, P_prior: np.ndarray, H: np.ndarray) -> np.ndarray:
    """``P_post`` with :func:`eigen_floor` applied to the runs of :func:`lost_rows` only."""
    lost = lost_rows(P_post, P_prior, H)
    if not lost.any():
        return P_post
    out = np.array(P_post, dtype=float)
    out[lost] = eigen_floor(out[lost])
    return out
