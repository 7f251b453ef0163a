"""Compiled helpers every filter shares: the team's Euler step through the model dispatch.

The kernels hand a filter the generated dispatch functions (``model_step``,
``model_jacobian``, ``row_value``, ``row_gradient`` of
:mod:`estimation.compiled`) as arguments, as filterpy's filters take ``fx`` and
``hx``: a filter never names a model or a sensor.
"""

from __future__ import annotations

from estimation.jit import inline


@inline
def team_step(model_step, x, um, dt, vmod, soff, coff) -> None:
    """In place: every vehicle's Euler step ``x ← f(x, ũ)`` (its model's ``step``)."""
    for i in range(vmod.shape[0]):
        model_step(vmod[i], x, soff[i], um, coff[i], dt, x)
