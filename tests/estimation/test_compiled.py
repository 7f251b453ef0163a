"""The generated kernel module (:mod:`estimation.compiled`): the scratch of a run."""

import numpy as np

from estimation import compiled


def test_the_scratch_of_a_run_has_the_shapes_the_filters_are_given():
    fe = np.zeros((2, 3, 2), np.int64)
    gp = np.zeros((2, 4, 5), np.int64)
    n, m, nu, C = 6, 3, 4, 5
    got = compiled.kernels()._scratch(n, m, nu, C, fe, gp)
    shapes = [a.shape for a in got]
    assert shapes == [
        (nu,), (nu,), (3,), (4,), (2, 3), (2, 4), (m,), (m,), (m,), (m, C),
        (m, n), (m, n), (m, n), (m, m), (m, m), (m,), (2 * n + 1, n + m), (n,), (n, n),
    ]  # fmt: skip
    assert got[8].dtype == np.int64
    assert all(not a.any() for a in got[2:8])  # Jacobian entries, innovations and rows start at 0
