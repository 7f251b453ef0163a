"""Compiled helpers every filter shares: the team's Euler step through the model dispatch.

The kernels hand a filter the generated dispatch functions (``model_step``,
``model_jacobian``, ``row_value``, ``row_gradient`` of
:mod:`estimation.compiled`) as arguments, as filterpy's filters take ``fx`` and
``hx``: a filter never names a model or a sensor.

The functions that receive the dispatch are ``numba.njit(inline="always")``,
not ``register_jitable``: numba inlines njit functions by name before typing,
and a dispatch function handed to an inlined njit function is inlined with it;
an overload (``register_jitable``) is inlined only after typing, which left
every model and sensor call a real call (the EKF's Monte Carlo 9 % slower).
"""

from __future__ import annotations

import numba


@numba.njit(inline="always")  # by name: the dispatch it is handed inlines too
def team_step(model_step, x, um, dt, vmod, soff, coff) -> None:
    """In place: every vehicle's Euler step ``x ← f(x, ũ)`` (its model's ``step``)."""
    for i in range(vmod.shape[0]):
        model_step(vmod[i], x, soff[i], um, coff[i], dt, x)
