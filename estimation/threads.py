"""The compiled kernels' loops over runs (or plans), on threads.

A kernel such as ``mc_run(..., lo, hi)`` loops over ``range(lo, hi)`` and
releases the GIL (``nogil``; :class:`estimation.jit.Compiler`).  Every item of
that range is independent of the others, so :func:`over_range` cuts
``range(0, n)`` into contiguous chunks and calls the kernel on them from a
pool of threads: the results are those of one call on the whole range, bit for
bit, whatever the number of threads.  The number of threads is numba's
``numba.config.NUMBA_NUM_THREADS`` (the environment variable
``NUMBA_NUM_THREADS``, by default the cores), so ``NUMBA_NUM_THREADS=1`` runs
every kernel on the calling thread, as it ran the ``prange`` loops these
replace.  (numba's own thread pool is never started.)

One chunk per thread, the last on the calling thread: each chunk is a call of
the compiled kernel, and numba unboxes its arguments (a dozen arrays and two
tuples of a dozen more) anew for each call, tens of microseconds that a
refinement's many small batches pay every time.  With four chunks per thread
(a dynamic share for a core slowed by other work) the refiner's team plans came
out worse: team_chain at 10 s, seeds 1–10, 1.027× the reference against 1.006×
for the ``prange`` kernels in the same session.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import numba

_POOL: ThreadPoolExecutor | None = None
_POOL_THREADS = 0
_LOCK = threading.Lock()


def _pool(threads: int) -> ThreadPoolExecutor:
    """The shared pool, with ``threads`` workers (re-made if the number changed)."""
    global _POOL, _POOL_THREADS
    with _LOCK:
        if _POOL is None or _POOL_THREADS != threads:
            if _POOL is not None:
                _POOL.shutdown(wait=False)
            _POOL = ThreadPoolExecutor(threads, thread_name_prefix="coopnav-kernel")
            _POOL_THREADS = threads
        return _POOL


def cores() -> int:
    """The cores this process may run on: its CPU affinity (a container's share, not the host's)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def chunks(n: int, threads: int) -> list[tuple[int, int]]:
    """``range(0, n)`` as contiguous ``(lo, hi)`` chunks, one per thread (at most ``n``).

    Every index is in exactly one chunk, in order; no chunk is empty, and their
    lengths differ by at most one.
    """
    if n < 0 or threads < 1:
        raise ValueError(f"expected n >= 0 and threads >= 1, got n={n}, threads={threads}")
    parts = min(n, threads)
    bounds = [n * i // parts for i in range(parts + 1)] if parts else [0]
    return [(bounds[i], bounds[i + 1]) for i in range(parts)]


def over_range(kernel: Callable, n: int, *args, workers: int | None = None) -> None:
    """``kernel(*args, lo, hi)`` for chunks ``(lo, hi)`` covering ``range(0, n)``, on threads.

    The chunks run on a shared pool of ``workers`` threads (default
    ``numba.config.NUMBA_NUM_THREADS``; one chunk, or one thread: on the calling
    thread).  Returns when every chunk is done; the first exception a chunk
    raised is raised here, after the others finished.
    """
    threads = int(numba.config.NUMBA_NUM_THREADS if workers is None else workers)
    parts = chunks(n, threads)
    if len(parts) <= 1:
        for lo, hi in parts:
            kernel(*args, lo, hi)
        return
    futures = [_pool(threads - 1).submit(kernel, *args, lo, hi) for lo, hi in parts[:-1]]
    error = None
    try:
        kernel(*args, *parts[-1])  # the last chunk here, beside the pool's
    except BaseException as e:  # noqa: BLE001 - re-raised below, after every chunk ends
        error = e
    for f in futures:
        try:
            f.result()
        except BaseException as e:  # noqa: BLE001 - re-raised below, after every chunk ends
            error = error or e
    if error is not None:
        raise error
