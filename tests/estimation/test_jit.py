"""The part functions' two faces: plain Python for numpy, numba twins for the kernels."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from estimation import jit, models


@jit.inline
def _half(x):
    """A marked function another one calls by name."""
    return 0.5 * x


@jit.inline
def _wrapped_half(x):
    """Calls a marked function by name and one as a module attribute."""
    return models.wrap_angle(_half(x))


def _plain(x):
    """Not marked."""
    return x


def test_inline_returns_the_function_itself_for_numpy_callers():
    assert jit.is_inline(_half) and not isinstance(_half, numba.core.dispatcher.Dispatcher)
    x = np.array([1.0, 7.0, -9.0])
    np.testing.assert_array_equal(_wrapped_half(x), models.wrap_angle(0.5 * x))


def test_a_twin_is_a_numba_function_inlined_before_typing_and_made_once():
    t = jit.twin(_wrapped_half)
    assert isinstance(t, numba.core.dispatcher.Dispatcher)
    assert t.targetoptions["inline"] == "always"
    assert jit.twin(_wrapped_half) is t
    scope = t.py_func.__globals__
    assert scope["_half"] is jit.twin(_half)  # named: its twin
    assert scope["models"].wrap_angle is jit.twin(models.wrap_angle)  # an attribute: its twin
    assert scope["models"] is not models and models.wrap_angle is not scope["models"].wrap_angle
    assert scope["np"] is np  # everything else as it was


def test_a_twin_computes_what_the_function_computes():
    half = jit.twin(_wrapped_half)

    @numba.njit
    def caller(v):
        out = np.empty_like(v)
        for i in range(v.shape[0]):
            out[i] = half(v[i])
        return out

    v = np.linspace(-20.0, 20.0, 41)
    expected = np.array([_wrapped_half(a) for a in v])
    np.testing.assert_array_equal(caller(v), expected)


@pytest.mark.parametrize("obj", [_plain, np.sqrt, 3.0])
def test_what_is_not_marked_is_its_own_twin(obj):
    assert not jit.is_inline(obj)
    assert jit.twin(obj) is obj
