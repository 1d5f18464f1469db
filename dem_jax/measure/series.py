"""Smoothing of bin sequences (the seed's cubic smoothing spline, section 3)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def smoothing_lambda(spacing: float, cutoff: float, removal: float = 0.9) -> float:
    """The penalty of :func:`smooth_sequence` that removes ``removal`` of any variation of
    wavelength ``cutoff`` [m] (and more of shorter ones) for samples ``spacing`` [m] apart."""
    g = (2 - 2 * np.cos(2 * np.pi * spacing / cutoff)) ** 2
    return float((1 / (1 - removal) - 1) / g)


def smooth_sequence(y, lam: float, axis: int = -1):
    """Penalised least-squares smoothing of a bin sequence: argmin_f |y - f|^2 + lam |D2 f|^2
    with D2 the second difference (the discrete cubic smoothing spline of the seed, section
    3; Whittaker-Henderson). Its gain at wavenumber k is 1 / (1 + lam (2 - 2 cos k h)^2): choose
    lam with :func:`smoothing_lambda` (the seed: remove > 90 % of variation below d_max)."""
    y = jnp.moveaxis(jnp.asarray(y), axis, -1)
    n = y.shape[-1]
    if n < 3:
        return jnp.moveaxis(y, -1, axis)
    d2 = np.diff(np.eye(n), 2, axis=0)
    a = jnp.asarray(np.eye(n) + lam * d2.T @ d2, y.dtype)
    f = jnp.linalg.solve(a, y.reshape(-1, n).T).T.reshape(y.shape)
    return jnp.moveaxis(f, -1, axis)
