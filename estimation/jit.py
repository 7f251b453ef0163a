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

The kernels' loops are compiled by :class:`Compiler`: numba's nopython
pipeline with its inlining done by :class:`Inline` (numba's pass without the
deep copies it makes of every callee) and one pass more, copy propagation and
dead-code removal right after the inlining of overloads.  Every inlined
call binds its arguments to fresh names, and each such copy of an array is
a reference-count increment and decrement in the loop body; numba's
``parallel=True`` passes remove them (the same ``numba.core.ir_utils.simplify``),
its plain pipeline does not.  With the pass
a plain loop is as fast as the ``prange`` one and compiles in half the time
(docs/parts.md, "Why twins"), so the kernels are plain ``nogil`` loops over a
range of runs and :func:`estimation.threads.over_range` runs chunks of that
range on threads.
"""

from __future__ import annotations

import types
from collections.abc import Callable

import numba
from numba.core import inline_closurecall, ir_utils
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import FunctionPass, register_pass
from numba.core.typed_passes import InlineOverloads
from numba.core.untyped_passes import InlineInlinables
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


#: Stands in for the ``copy`` module inside numba's inliner while :class:`Inline` runs.
_NO_COPIES = types.SimpleNamespace(deepcopy=lambda obj, memo=None: obj)


@register_pass(mutates_CFG=True, analysis_only=False)
class Inline(InlineInlinables):
    """numba's ``InlineInlinables`` without the two deep copies it makes of every callee.

    At each call site of an ``inline="always"`` function (a twin) numba builds the
    callee's IR afresh from its bytecode (``InlineWorker.inline_function`` runs the
    untyped pipeline on it), then ``inline_ir`` deep-copies that IR block by block,
    twice: once "because it gets mutated", once as an "unmutated copy" it returns,
    which this pass (numba's ``_do_work``) discards.  Each block's copy copies the
    whole scope with every variable in it, so on the EKF's kernels these copies
    were two thirds of the inlining (3.5 to 4 s of its 5.6 s, ``cProfile``).  The
    fresh IR is nobody else's, so this pass lets ``inline_ir`` splice it in as it
    is: ``copy.deepcopy``, which numba's inliner calls only there, returns its
    argument while the pass runs (callees inlined into callees included).  The
    kernels' LLVM IR is the same line for line (tests/estimation/test_jit.py).
    """

    _name = "coopnav_inline"

    def run_pass(self, state) -> bool:
        """``InlineInlinables.run_pass`` with numba's inliner copying nothing."""
        real = inline_closurecall.copy
        inline_closurecall.copy = _NO_COPIES
        try:
            return super().run_pass(state)
        finally:
            inline_closurecall.copy = real


@register_pass(mutates_CFG=True, analysis_only=False)
class Simplify(FunctionPass):
    """Copy propagation, then dead-code and empty-block removal, on the typed IR (twice).

    ``numba.core.ir_utils.simplify``, as numba's parfor fusion pass runs it (twice,
    its second round catching the copies the first one exposes).  It only
    renames and deletes: the operations left, and their order, are the same.
    """

    _name = "coopnav_simplify"

    def __init__(self) -> None:
        FunctionPass.__init__(self)

    def run_pass(self, state) -> bool:
        """Simplify ``state.func_ir`` in place; it changed (numba re-checks the CFG)."""
        metadata: dict = {}
        for _ in range(2):
            simplify(state.func_ir, state.typemap, state.calltypes, metadata)
        return True


def copy_propagate(blocks: dict, typemap: dict) -> tuple[dict, dict]:
    """The copies ``a = b`` that hold on entry to and exit from each block of ``blocks``.

    The forward data flow of ``numba.core.ir_utils.copy_propagate``, solved the
    same way (the blocks in order, each pass reading what it has already
    updated, until a pass changes nothing), so its fixed point is the same::

        in_b  = ∩_{p ∈ pred(b)} out_p          (the entry block: ∅)
        out_b = gen_b ∪ (in_b − kill_b)

    numba deep-copies every block's set of copies after each pass to test for
    the fixed point; the sets are never changed in place, only replaced, so
    comparing each block's new set with its old one is the same test.  On the
    EKF's Monte Carlo kernel those deep copies were nine tenths of the pass's
    time (``cProfile`` of the compile).
    """
    cfg = ir_utils.compute_cfg_from_blocks(blocks)
    entry = cfg.entry_point()
    gen, _, kill, into, out = ir_utils.init_copy_propagate_data(blocks, entry, typemap)
    preds = {b: [p for p, _ in cfg.predecessors(b)] for b in blocks if b != entry}
    changed = True
    while changed:
        changed = False
        for b, ps in preds.items():
            held = set(out[ps[0]]) if ps else set()
            for p in ps[1:]:
                held &= out[p]
            into[b] = held
            new = gen[b] | (held - kill[b])
            if new != out[b]:
                out[b] = new
                changed = True
    return into, out


def simplify(func_ir, typemap: dict, calltypes: dict, metadata: dict) -> None:
    """``numba.core.ir_utils.simplify`` with :func:`copy_propagate`: copies, dead code, CFG.

    The same steps in the same order, each numba's own except the data flow:
    replace every copy that holds by its source, restore the user's variable
    names where a copy was undone, remove dead code, then merge and drop empty
    blocks.
    """
    held, _ = copy_propagate(func_ir.blocks, typemap)
    names = ir_utils.get_name_var_table(func_ir.blocks)
    saved = ir_utils.apply_copy_propagate(func_ir.blocks, held, names, typemap, calltypes)
    renamed = ir_utils.restore_copy_var_names(func_ir.blocks, saved, typemap)
    metadata.setdefault("var_rename_map", {}).update(renamed)
    ir_utils.remove_dead(func_ir.blocks, func_ir.arg_names, func_ir, typemap)
    func_ir.blocks = ir_utils.simplify_CFG(func_ir.blocks)


class Compiler(CompilerBase):
    """numba's nopython pipeline, :class:`Inline` for its inlining, :class:`Simplify` after.

    ``InlineInlinables`` is replaced by :class:`Inline` (the same inlining, without
    its copies) and :class:`Simplify` runs after ``InlineOverloads``.  Pass it as
    ``numba.njit(pipeline_class=Compiler)``; numba caches what it compiles as it
    caches any function.
    """

    def define_pipelines(self) -> list:
        """The one pipeline: nopython with :class:`Inline`, then :class:`Simplify`."""
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.add_pass_after(Inline, InlineInlinables)
        pm.passes = [entry for entry in pm.passes if entry[0] is not InlineInlinables]
        pm.add_pass_after(Simplify, InlineOverloads)
        pm.finalize()
        return [pm]
