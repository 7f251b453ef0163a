"""The generated kernel module (:mod:`estimation.compiled`): the filter binding, the scratch."""

from pathlib import Path

import numba
import numpy as np
import pytest

from estimation import compiled, filters
from estimation.batch_rollout import warm_up as warm_rollout
from estimation.montecarlo import warm_up as warm_monte_carlo


@pytest.mark.parametrize("name", list(filters.FILTERS))
def test_the_prediction_and_update_are_functions_of_their_own_the_rest_inlined(name):
    k = compiled.kernels(name)
    module = filters.get(name).module
    source = Path(k.__file__).read_text()
    for entry in compiled.FILTER_ENTRIES:
        bound = getattr(k, f"filter_{entry}")
        if entry in compiled.SEPARATE_ENTRIES:
            # a cached dispatcher of its own, the generated dispatch bound (not an argument)
            assert isinstance(bound, numba.core.registry.CPUDispatcher)
            assert bound._cache.__class__.__name__ == "FunctionCache"  # cache=True
            dispatch = ", ".join(compiled.SEPARATE_ENTRIES[entry])
            assert f"({dispatch}, P, x, mean," in source.split(f"def filter_{entry}(")[1]
        else:
            assert bound is getattr(module, entry)


def test_a_filter_entry_that_does_not_take_the_dispatch_first_is_refused():
    def update(P, x, mean):
        pass

    with pytest.raises(TypeError, match=r"update must take \(row_value, row_gradient, \.\.\.\)"):
        compiled._separate("update", update, "_f0", compiled.SEPARATE_ENTRIES["update"])


def test_the_monte_carlo_and_the_rollout_share_one_compiled_update():
    warm_monte_carlo()
    warm_rollout()
    k = compiled.kernels()
    # compiled here (a cold cache): one specialisation serves both kernels; loaded
    # from numba's cache: none (the kernels carry its machine code)
    assert len(k.filter_update.signatures) <= 1
    assert len(k.filter_predict.signatures) <= 1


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
