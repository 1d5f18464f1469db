"""Host-side helpers of the door checks (numpy, never traced)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def require_finite(name: str, x) -> None:
    """ValueError naming ``name`` and the first non-finite entry of ``x``."""
    x = np.asarray(x)
    if not np.all(np.isfinite(x)):
        bad = np.argwhere(~np.isfinite(x))[0]
        raise ValueError(f"{name} must be finite; found {x[tuple(bad)]} at index {tuple(bad.tolist())}")


def broadcast_table(value, shape: tuple, dtype, name: str):
    """``value`` (a scalar or a table) broadcast to a parameter table of ``shape``; a
    ValueError naming ``name`` when it does not fit."""
    v = np.asarray(value, np.float64)
    try:
        return jnp.asarray(np.broadcast_to(v, shape), dtype)
    except ValueError:
        raise ValueError(f"{name}: shape {v.shape} does not fit {shape}") from None
