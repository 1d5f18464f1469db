"""The domain's metric: minimum-image displacements, gradient-safe unit vectors, and a host
search for close pairs."""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np


def fold(d, axis: int, config):
    """Displacements [m] along ``axis`` folded into [-L/2, L/2) where the domain is periodic
    along it (L its period); unchanged otherwise.

    ``config`` is a :class:`dem_jax.state.SimConfig` (``periodic``, ``period``).
    """
    if not config.periodic[axis]:
        return d
    period = config.period(axis)
    return d - period * jnp.round(d / period)


def minimum_image(d, config):
    """Displacement vectors (..., D) [m] with every periodic axis folded to the minimum image."""
    if not any(config.periodic):
        return d
    return jnp.stack([fold(d[..., a], a, config) for a in range(d.shape[-1])], axis=-1)


def squared_displacement(pos, ref, config):
    """|pos - ref|^2 (N,) [m^2], each periodic axis folded to the minimum image."""
    return sum(fold(pos[:, a] - ref[:, a], a, config) ** 2 for a in range(pos.shape[1]))


def safe_unit(dx, dy, mask):
    """(ux, uy, d): the unit vector along (dx, dy) and its length, where ``mask`` and d > 0.

    Elsewhere (1, 0) and 0. The double ``where`` keeps the derivatives finite at d = 0.
    """
    d2 = dx * dx + dy * dy
    ok = mask & (d2 > 0)
    d = jnp.sqrt(jnp.where(ok, d2, 1.0))
    return jnp.where(ok, dx / d, 1.0), jnp.where(ok, dy / d, 0.0), jnp.where(ok, d, 0.0)


def near_pairs(pos, reach) -> tuple[np.ndarray, np.ndarray]:
    """Host: the pairs (i, j), i < j, of rows of ``pos`` (P, D) [m] closer than reach_i + reach_j
    (reach (P,) [m]), found through a cell grid (O(P)); any dimension D."""
    pos, reach = np.asarray(pos, np.float64), np.asarray(reach, np.float64)
    if len(reach) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    keys = np.floor((pos - pos.min(0)) / (2 * reach.max())).astype(np.int64)
    buckets: dict = {}
    for i, k in enumerate(map(tuple, keys)):
        buckets.setdefault(k, []).append(i)
    offsets = list(itertools.product((-1, 0, 1), repeat=pos.shape[1]))
    rows, cols = [], []
    for key, members in buckets.items():
        a = np.array(members)
        b = np.array([j for off in offsets for j in buckets.get(tuple(np.add(key, off)), [])])
        d = np.linalg.norm(pos[a, None] - pos[None, b], axis=2)
        ii, jj = np.nonzero((d < reach[a, None] + reach[None, b]) & (a[:, None] < b[None, :]))
        rows.append(a[ii])
        cols.append(b[jj])
    return np.concatenate(rows), np.concatenate(cols)
