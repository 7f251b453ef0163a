"""Dual numbers ``re + ep·ε`` (``ε² = 0``) for exact forward derivatives, nestable.

They implement the numpy ufuncs the sensor row formulas and the vehicle
kinematics use (``+ − × ÷``, ``sqrt``, ``arctan2``, ``sin``, ``cos``), so
:meth:`estimation.sensors.SensorSuite.evaluate` runs on them unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class Dual:
    """Dual number ``re + ep·ε`` with ``ε² = 0``; ``re`` and ``ep`` may be arrays or duals.

    Nesting gives higher derivatives.  ``level`` tags the nesting so that a dual
    of an outer differentiation is a constant to an inner one (no perturbation
    confusion).
    """

    __slots__ = ("re", "ep", "level")

    def __init__(self, re: object, ep: object, level: int) -> None:
        self.re, self.ep, self.level = re, ep, level

    def __array_ufunc__(self, ufunc: np.ufunc, method: str, *inputs: object, **kwargs: object):
        rule = _UFUNCS.get(ufunc)
        if method != "__call__" or kwargs or rule is None:
            return NotImplemented
        return rule(*inputs)

    def __add__(self, o: object) -> Dual:
        return add(self, o)

    def __radd__(self, o: object) -> Dual:
        return add(o, self)

    def __sub__(self, o: object) -> Dual:
        return subtract(self, o)

    def __rsub__(self, o: object) -> Dual:
        return subtract(o, self)

    def __mul__(self, o: object) -> Dual:
        return multiply(self, o)

    def __rmul__(self, o: object) -> Dual:
        return multiply(o, self)

    def __truediv__(self, o: object) -> Dual:
        return divide(self, o)

    def __rtruediv__(self, o: object) -> Dual:
        return divide(o, self)

    def __neg__(self) -> Dual:
        return Dual(-self.re, -self.ep, self.level)


def level(a: object) -> int:
    """Nesting level of ``a`` (0 for a plain number or array)."""
    return a.level if isinstance(a, Dual) else 0


def split(a: object, lv: int) -> tuple[object, object]:
    """``(re, ep)`` of ``a`` seen at level ``lv``; anything of a lower level is a constant."""
    if isinstance(a, Dual) and a.level == lv:
        return a.re, a.ep
    return a, 0.0


def _binary(rule: Callable) -> Callable[[object, object], Dual]:
    def op(a: object, b: object) -> Dual:
        lv = max(level(a), level(b))
        ar, ae = split(a, lv)
        br, be = split(b, lv)
        return Dual(*rule(ar, ae, br, be), lv)

    return op


add = _binary(lambda ar, ae, br, be: (ar + br, ae + be))
subtract = _binary(lambda ar, ae, br, be: (ar - br, ae - be))
multiply = _binary(lambda ar, ae, br, be: (ar * br, ar * be + ae * br))
divide = _binary(lambda ar, ae, br, be: (ar / br, (ae * br - ar * be) / (br * br)))
# d atan2(y, x) = (x dy − y dx) / (x² + y²)
arctan2 = _binary(
    lambda yr, ye, xr, xe: (np.arctan2(yr, xr), (xr * ye - yr * xe) / (xr * xr + yr * yr))
)


def sqrt(a: Dual) -> Dual:
    """``d sqrt(a) = da / (2 sqrt(a))``."""
    r = np.sqrt(a.re)
    return Dual(r, a.ep / (2.0 * r), a.level)


def sin(a: Dual) -> Dual:
    """``d sin(a) = cos(a) da``."""
    return Dual(np.sin(a.re), np.cos(a.re) * a.ep, a.level)


def cos(a: Dual) -> Dual:
    """``d cos(a) = −sin(a) da``."""
    return Dual(np.cos(a.re), -np.sin(a.re) * a.ep, a.level)


_UFUNCS: dict[np.ufunc, Callable] = {
    np.add: add,
    np.subtract: subtract,
    np.multiply: multiply,
    np.true_divide: divide,
    np.negative: Dual.__neg__,
    np.arctan2: arctan2,
    np.sqrt: sqrt,
    np.sin: sin,
    np.cos: cos,
}
