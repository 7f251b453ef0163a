"""The part functions' two faces: plain Python for numpy, numba twins for the kernels."""

from __future__ import annotations

import re

import numba
import numpy as np
import pytest
from numba.core import ir_utils
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import FunctionPass, register_pass
from numba.core.typed_passes import InlineOverloads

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


@jit.inline
def _axpy(a, x, y):
    """``y += a x`` where ``x > 0``, else ``y -= a``: branches, as a filter's helpers have."""
    for i in range(x.shape[0]):
        if x[i] > 0.0:
            y[i] += a * x[i]
        else:
            y[i] -= a


@jit.inline
def _two(a, x, y, t):
    """Calls ``_axpy`` once or twice: each inlined call binds (copies) its array names."""
    if t > 1:
        _axpy(a, x, y)
    _axpy(-a, y, x)


_two_twin = jit.twin(_two)


def _loop(x, y, steps):
    """A kernel-shaped loop: a scratch copy, the twin inlined twice, a ``continue``."""
    s = 0.0
    for k in range(steps):
        z = x.copy()
        _two_twin(0.5, z, y, k % 3)
        if k == 5:
            continue
        _two_twin(0.25, y, z, k)
        s += z[0]
    return s


def _refcounts(dispatcher) -> int:
    """Reference-count calls in the LLVM IR of ``dispatcher``'s one specialisation."""
    ir = dispatcher.inspect_llvm(dispatcher.signatures[0])
    return ir.count("@NRT_incref") + ir.count("@NRT_decref")


def test_the_loop_compiler_drops_argument_copies_and_computes_the_same():
    plain = numba.njit(_loop)
    simplified = numba.njit(pipeline_class=jit.Compiler)(_loop)
    x, y = np.linspace(-1.0, 1.0, 5), np.linspace(1.0, 2.0, 5)
    expected = _loop(x.copy(), y.copy(), 9)
    assert plain(x.copy(), y.copy(), 9) == expected  # bit for bit, both pipelines
    assert simplified(x.copy(), y.copy(), 9) == expected
    assert _refcounts(simplified) < _refcounts(plain)


_FLOWS: list[tuple] = []


@register_pass(mutates_CFG=False, analysis_only=True)
class _RecordCopyFlow(FunctionPass):
    """Where :class:`jit.Simplify` runs: numba's copy data flow and ours, on the same IR."""

    _name = "test_record_copy_flow"

    def __init__(self) -> None:
        FunctionPass.__init__(self)

    def run_pass(self, state) -> bool:
        blocks, typemap = state.func_ir.blocks, state.typemap
        theirs = ir_utils.copy_propagate(blocks, typemap)
        _FLOWS.append((theirs, jit.copy_propagate(blocks, typemap)))
        return False


class _Recorder(CompilerBase):
    def define_pipelines(self) -> list:
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.add_pass_after(_RecordCopyFlow, InlineOverloads)
        pm.finalize()
        return [pm]


def _nested(P, x, n):
    """Nested loops, branches and a ``break`` over the twin: many blocks and copies."""
    acc = 0.0
    for k in range(n):
        for j in range(P.shape[0]):
            if P[j, 0] > k:
                _two_twin(0.1, P[j], x, j)
            elif j == 3:
                break
            else:
                acc += x[j]
    return acc


@pytest.mark.parametrize(
    "fn, args",
    [
        (_loop, (np.linspace(-1.0, 1.0, 5), np.linspace(1.0, 2.0, 5), 9)),
        (_nested, (np.arange(20.0).reshape(5, 4), np.ones(4), 3)),
    ],
)
def test_the_copy_data_flow_reaches_numbas_fixed_point(fn, args):
    _FLOWS.clear()
    numba.njit(pipeline_class=_Recorder)(fn)(*args)
    (numba_in, numba_out), (ours_in, ours_out) = _FLOWS[-1]
    assert any(numba_in.values())  # copies hold on entry to some block: not a vacuous match
    assert ours_in == numba_in and ours_out == numba_out


class _StockInline(CompilerBase):
    """:class:`jit.Compiler` with numba's own ``InlineInlinables`` (its copies made)."""

    def define_pipelines(self) -> list:
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.add_pass_after(jit.Simplify, InlineOverloads)
        pm.finalize()
        return [pm]


def _llvm(dispatcher) -> str:
    """The LLVM IR of ``dispatcher``'s one specialisation, the names unique to a compile dropped."""
    ir = dispatcher.inspect_llvm(dispatcher.signatures[0])
    ir = re.sub(r"@\.bytes\.-?[0-9a-f]+", "@.bytes", ir)  # string constants, by their hash
    ir = re.sub(r"B\d+v\d+B", "BvB", ir)  # the unique id in each specialisation's name
    return re.sub(r"\[\d+ x i8\]", "[x i8]", ir)  # ... and the length of strings holding it


@pytest.mark.parametrize(
    "fn, args",
    [
        (_loop, (np.linspace(-1.0, 1.0, 5), np.linspace(1.0, 2.0, 5), 9)),
        (_nested, (np.arange(20.0).reshape(5, 4), np.ones(4), 3)),
    ],
)
def test_inlining_without_copies_compiles_what_numbas_inlining_compiles(fn, args, monkeypatch):
    compiled = []
    for pipeline in (jit.Compiler, _StockInline):
        # numba numbers the inlined blocks from a process-wide counter: both from the same start
        monkeypatch.setattr(ir_utils._the_max_label, "_value", 0)
        f = numba.njit(pipeline_class=pipeline)(fn)
        compiled.append((f(*(a.copy() if isinstance(a, np.ndarray) else a for a in args)), f))
    (value, ours), (stock_value, stock) = compiled
    assert value == stock_value
    passes = ours.get_metadata(ours.signatures[0])["pipeline_times"]["nopython"]
    assert any(name.endswith("coopnav_inline") for name in passes)  # the pass did the inlining
    assert not any(name.endswith("_inline_inlinables") for name in passes)
    assert "fmul" in _llvm(ours)  # the twin's arithmetic is there: not an empty module
    assert _llvm(ours) == _llvm(stock)
