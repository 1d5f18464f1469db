"""Particle generation. So far: sizes on a lattice inside a rectangle, for tests and
benchmarks. Size distributions, groups and polygon fills come with issue 4.
"""

from __future__ import annotations

import jax
import numpy as np

from .state import Particles, make_discs


def lattice_discs(
    key,
    n: int,
    lo,
    width: float,
    d_min: float,
    d_max: float,
    density: float = 2500.0,
    gap: float = 0.05,
    dtype=None,
) -> Particles:
    """``n`` discs with diameters uniform in [d_min, d_max] on a square lattice of pitch
    (1 + gap) d_max, rows of ``width`` [m] filled from ``lo`` upwards; no overlaps.

    The key (jax.random) decides the diameters and a small jitter.
    """
    pitch = (1 + gap) * d_max
    per_row = int(np.floor(width / pitch))
    if per_row < 1:
        raise ValueError(f"width={width} m holds no lattice site of pitch {pitch} m")
    k1, k2 = jax.random.split(key)
    d = np.asarray(jax.random.uniform(k1, (n,), minval=d_min, maxval=d_max), np.float64)
    jitter = np.asarray(jax.random.uniform(k2, (n, 2), minval=-0.5, maxval=0.5), np.float64)
    jitter = jitter * (pitch - d)[:, None] * 0.9
    i = np.arange(n)
    pos = np.stack([(i % per_row + 0.5) * pitch, (i // per_row + 0.5) * pitch], axis=1)
    pos = pos + np.asarray(lo, np.float64) + jitter
    return make_discs(pos, d / 2, density=density, dtype=dtype)
