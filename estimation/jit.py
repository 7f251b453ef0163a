"""How a part's numba function is written once and compiled into the kernels.

A part's function — a vehicle model's ``step``, a sensor kind's ``value``, a
filter's ``update`` and their helpers — is plain Python over arrays, marked
with :func:`inline`.  numpy code calls it as it stands (a sensor's value over a
batch of states, the dual numbers of the observability analysis), and numba
code may call it as it would a function marked
``numba.extending.register_jitable(inline="always")``, which :func:`inline`
also does.

The compiled kernels (:mod:`estimation.compiled`) call its :func:`twin`
instead: a ``numba.njit(inline="always")`` copy of the same code whose calls to
other :func:`inline` functions (by name, or as an attribute of a module) are
themselves twins.  numba splices a twin's untyped code into the kernel before
type inference, so the kernel is typed once, as one function.  An overload
inlined the ``register_jitable`` way is typed anew, with every overload it
calls, at each of its call sites, each time inference revisits that site
(numba 0.68, ``_OverloadFunctionTemplate.generic``): in the EKF's Monte Carlo
kernel that was 77 of the 142 s of its cold compile (type inference; the
machine loaded), and is 4 s with twins.  Both ways inline the same operations,
so the kernels compute the same numbers bit for bit.

A plug-in part marked with ``register_jitable`` itself still compiles (its
functions are not twinned and take numba's own path); marking it with
:func:`inline` makes its share of the compile as fast as the built-in parts'.
"""

from __future__ import annotations

import types
from collections.abc import Callable

import numba
from numba.extending import register_jitable

#: The attribute :func:`inline` sets on a function it marks.
MARK = "__coopnav_inline__"


def inline(fn: Callable) -> Callable:
    """Mark ``fn`` as a part function: callable from numpy code, and from numba code, inlined.

    Returns ``fn`` itself, registered with numba as
    ``register_jitable(inline="always")``; the kernels compile its :func:`twin`.
    """
    register_jitable(inline="always")(fn)
    setattr(fn, MARK, True)
    return fn


def is_inline(obj: object) -> bool:
    """Whether ``obj`` is a function marked with :func:`inline`."""
    return isinstance(obj, types.FunctionType) and getattr(obj, MARK, False) is True


def _names(code: types.CodeType) -> set[str]:
    """Every global or attribute name ``code`` and the code nested in it read."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _names(const)
    return names


#: The twins made so far, by the function they copy.
_TWINS: dict[Callable, Callable] = {}


def twin(fn: Callable) -> Callable:
    """The ``numba.njit(inline="always")`` copy of a :func:`inline` function (one per function).

    Its globals are ``fn``'s with every :func:`inline` function it names replaced
    by that function's twin, and every module it names whose attributes it reads
    replaced by a module of the same name whose :func:`inline` functions are
    twins.  A function not marked with :func:`inline` is returned as it is.
    """
    if not is_inline(fn):
        return fn
    if fn not in _TWINS:
        names = _names(fn.__code__)
        scope = dict(fn.__globals__)
        for name in names & scope.keys():
            value = scope[name]
            if is_inline(value) and value is not fn:
                scope[name] = twin(value)
            elif isinstance(value, types.ModuleType):
                marked = [a for a in names if is_inline(getattr(value, a, None))]
                if marked:
                    proxy = types.ModuleType(value.__name__)
                    proxy.__dict__.update(vars(value))
                    for a in marked:
                        setattr(proxy, a, twin(getattr(value, a)))
                    scope[name] = proxy
        copy = types.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__, fn.__closure__)
        copy.__qualname__ = fn.__qualname__
        copy.__module__, copy.__doc__ = fn.__module__, fn.__doc__
        _TWINS[fn] = numba.njit(inline="always")(copy)
    return _TWINS[fn]
