"""The 2-D domain's metric: minimum-image displacements and gradient-safe unit vectors."""

from __future__ import annotations

import jax.numpy as jnp


def minimum_image_dx(dx, config):
    """x-displacements [m] folded into [-L/2, L/2) in a periodic domain; unchanged otherwise.

    ``config`` is a :class:`dem_jax.state.SimConfig` (``periodic_x``, ``period_x``).
    """
    if not config.periodic_x:
        return dx
    period = config.period_x
    return dx - period * jnp.round(dx / period)


def safe_unit(dx, dy, mask):
    """(ux, uy, d): the unit vector along (dx, dy) and its length, where ``mask`` and d > 0.

    Elsewhere (1, 0) and 0. The double ``where`` keeps the derivatives finite at d = 0.
    """
    d2 = dx * dx + dy * dy
    ok = mask & (d2 > 0)
    d = jnp.sqrt(jnp.where(ok, d2, 1.0))
    return jnp.where(ok, dx / d, 1.0), jnp.where(ok, dy / d, 0.0), jnp.where(ok, d, 0.0)
