"""What one Monte Carlo run costs: the operation count of its EKF steps, and the limits on it.

The numba kernel's run-step costs about ``n² t + 2 n t² + t³/6`` operations (``n``
states, ``t`` measurement rows taken: the prediction's ``F P Fᵀ``, the gain solve
and the Joseph update as rank-t corrections) plus a fixed 217 ns; one core does
about 1e9 counted operations in 0.285 s (README, "Monte Carlo cost against N",
a least-squares fit within about 25% up to 6 vehicles).

Python handles a signal only between bytecodes, so a Ctrl-C waits for the kernel
call under way to return.  :func:`estimation.montecarlo.simulate` therefore calls
the kernel on slices of runs of at most :data:`CALL_OPERATIONS` each (about 0.25 s
of one core), and a scenario may not make one run cost more than
:data:`MAX_RUN_OPERATIONS` (about a second; a call holds at least one whole run).
"""

from __future__ import annotations

#: The fixed cost of a run-step (odometry, Euler steps, row selection) in counted
#: operations: 217 ns at 0.285 ns an operation.
STEP_OVERHEAD = 760.0
#: Operations one kernel call is given: about 0.25 s of one core.
CALL_OPERATIONS = 2.5e8
#: Most operations one Monte Carlo run may cost: about 1 s of one core.
MAX_RUN_OPERATIONS = 1.0e9


def step_operations(states: int, rows: int) -> float:
    """Operations of one run-step with ``states`` states and ``rows`` rows all taken."""
    n, t = float(states), float(rows)
    return n * n * t + 2.0 * n * t * t + t**3 / 6.0 + STEP_OVERHEAD


def run_operations(states: int, rows: int, steps: int) -> float:
    """Operations of one run of ``steps`` steps (every row taken at every step: an upper bound)."""
    return steps * step_operations(states, rows)


def runs_per_call(states: int, rows: int, steps: int) -> int:
    """Runs one kernel call takes: as many as fit in :data:`CALL_OPERATIONS`, at least one."""
    return max(1, int(CALL_OPERATIONS // run_operations(states, rows, steps)))
