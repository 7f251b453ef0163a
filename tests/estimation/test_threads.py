"""The kernels' loops over chunks of a range, on threads."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import numba
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from estimation import jit, threads


@given(st.integers(0, 500), st.integers(1, 16))
def test_chunks_cover_the_range_once_in_order(n, workers):
    parts = threads.chunks(n, workers)
    covered = [i for lo, hi in parts for i in range(lo, hi)]
    assert covered == list(range(n))
    assert all(hi > lo for lo, hi in parts)
    assert len(parts) == min(n, workers)  # one chunk per thread
    sizes = [hi - lo for lo, hi in parts]
    assert not sizes or max(sizes) - min(sizes) <= 1


def test_the_default_is_numbas_thread_count(monkeypatch):
    calls = []
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 1)
    threads.over_range(lambda lo, hi: calls.append((lo, hi, threading.current_thread())), 9)
    assert calls == [(0, 9, threading.main_thread())]  # one thread: one call, on this thread


@pytest.mark.parametrize(("n", "workers"), [(-1, 2), (3, 0)])
def test_chunks_refuse_a_negative_range_or_no_thread(n, workers):
    with pytest.raises(ValueError, match="expected n >= 0 and threads >= 1"):
        threads.chunks(n, workers)


@numba.njit(nogil=True, pipeline_class=jit.Compiler)
def _square_into(x, out, lo, hi):
    """``out[i] = x[i]²`` for ``i`` in ``lo:hi``: a kernel of the shape the threads run."""
    for i in range(lo, hi):
        out[i] = x[i] * x[i]


@pytest.mark.parametrize("workers", [1, 2])
def test_over_range_fills_every_item_as_one_call_would(workers):
    x = np.linspace(-3.0, 3.0, 37)
    out = np.full_like(x, np.nan)
    threads.over_range(_square_into, x.shape[0], x, out, workers=workers)
    np.testing.assert_array_equal(out, x * x)


def test_over_range_raises_a_chunks_error_after_every_chunk_ended():
    seen = []
    lock = threading.Lock()

    def kernel(lo, hi):
        with lock:
            seen.append((lo, hi))
        if lo == 0:
            raise RuntimeError("chunk 0 failed")

    with pytest.raises(RuntimeError, match="chunk 0 failed"):
        threads.over_range(kernel, 40, workers=2)
    assert sorted(seen) == threads.chunks(40, 2)


def test_over_range_of_nothing_calls_nothing():
    threads.over_range(lambda lo, hi: pytest.fail("called"), 0)


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity here")
def test_cores_are_the_ones_this_process_may_run_on():
    # a child pinned to one CPU sees one core, whatever the machine has
    one = min(os.sched_getaffinity(0))
    code = (
        f"import os; os.sched_setaffinity(0, {{{one}}}); "
        "from estimation import threads; print(threads.cores())"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "1"
