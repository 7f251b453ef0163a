"""The evaluator's error class and its check of a run count, in a light module.

The commands import it to refuse bad arguments before they load the evaluator
(numba, the kernels, scipy) or start compiling anything.
"""

from __future__ import annotations

import numpy as np


class EvaluationError(ValueError):
    """An evaluation that cannot give valid metrics: bad arguments or non-finite statistics."""


#: Most runs one evaluation takes: it keeps (3N + 1) · 8 + N + 1 bytes a run
#: (:mod:`planner.evaluation.montecarlo`).
MAX_RUNS = 10_000_000


def check_runs(runs: object, name: str = "runs") -> int:
    """``runs`` if it is an integer in [2, :data:`MAX_RUNS`].

    Raises
    ------
    EvaluationError
        Otherwise (a ``ValueError``), the message starting with ``name``.
    """
    if (
        isinstance(runs, bool)
        or not isinstance(runs, int | np.integer)
        or not (2 <= runs <= MAX_RUNS)
    ):
        raise EvaluationError(f"{name}: expected an integer in [2, {MAX_RUNS}], got {runs!r}")
    return int(runs)
