"""Linear observability rank (thesis §3.1): ``O = [C; CA; …; CA^{n-1}]`` and its null space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimation import models
from estimation.observability.checks import RANK_RTOL, check_rtol, finite_array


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


def rank_result(obs: np.ndarray, rtol: float) -> RankResult:
    """Rank, singular values and null space of ``obs`` by its SVD."""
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
    A = finite_array(A, "A")
    C = finite_array(C, "C")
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
    return rank_result(linear_observability_matrix(A, C), check_rtol(rtol))
