"""Infinite plane walls of the 3-D engine.

A plane is a point and a unit normal pointing into the side where particles live; a sphere
touches it when its centre is closer than its radius. A plane may carry a surface velocity
(a belt, a floor sliding along itself) that the contact law sees, and may belong to a body
(:mod:`dem_jax.walls.bodies`) that translates it: its point then follows the body's reference
point and the contact law sees the body's velocity plus the surface velocity.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..struct import pytree_dataclass


@pytree_dataclass
class Planes:
    """S infinite planes.

    point0: (S, 3) [m] a point on each plane at t = 0.
    normal: (S, 3) unit normal, pointing into the particles' side.
    surface: (S, 3) [m/s] surface velocity of each plane along itself.
    material: (S,) int32 wall-material index into the contact model's wall tables.
    body: (S,) int32, the body that moves the plane, or -1 (fixed).
    point: (S, 3) [m] the point at the current step (point0 + the body's displacement).
    vel: (S, 3) [m/s] the velocity of the plane's material the contact law sees: the body's
      translation velocity plus ``surface``.
    """

    point0: jnp.ndarray
    normal: jnp.ndarray
    surface: jnp.ndarray
    material: jnp.ndarray
    body: jnp.ndarray
    point: jnp.ndarray
    vel: jnp.ndarray

    @property
    def n(self) -> int:
        return self.point.shape[0]


def make_planes(point, normal, material=None, vel=None, body=None, dtype=None) -> Planes:
    """Build :class:`Planes` from points (S, 3) [m] and normals (S, 3) (normalised here; a zero
    normal is refused). ``vel`` (S, 3) [m/s]: surface velocities, default zero; its normal
    component is removed. ``body`` (S,): the body moving each plane (default -1: fixed)."""
    dtype = dtype or jnp.zeros(()).dtype
    point = np.asarray(point, np.float64).reshape(-1, 3)
    normal = np.asarray(normal, np.float64).reshape(-1, 3)
    if point.shape != normal.shape:
        raise ValueError(f"make_planes: {point.shape[0]} points but {normal.shape[0]} normals")
    length = np.linalg.norm(normal, axis=1)
    if np.any(~(length > 0)):
        raise ValueError(f"make_planes: plane {int(np.argmax(~(length > 0)))} has a zero (or non-finite) normal")
    normal = normal / length[:, None]
    s = point.shape[0]
    vel = np.zeros((s, 3)) if vel is None else np.broadcast_to(np.asarray(vel, np.float64), (s, 3))
    vel = vel - np.sum(vel * normal, axis=1, keepdims=True) * normal
    return Planes(
        point0=jnp.asarray(point, dtype),
        normal=jnp.asarray(normal, dtype),
        surface=jnp.asarray(vel, dtype),
        material=jnp.asarray(np.broadcast_to(0 if material is None else material, (s,)), jnp.int32),
        body=jnp.asarray(np.broadcast_to(-1 if body is None else body, (s,)), jnp.int32),
        point=jnp.asarray(point, dtype),
        vel=jnp.asarray(vel, dtype),
    )


def join_planes(*groups: Planes) -> Planes:
    """The planes of several :class:`Planes` in one (in the order given)."""
    return jax.tree_util.tree_map(lambda *a: jnp.concatenate(a, axis=0), *groups)


def box_planes(lo, hi, material=0, open_top: bool = False, body=-1, dtype=None) -> Planes:
    """The six planes (five with ``open_top``: no lid at z = hi[2]) bounding the box lo..hi [m],
    normals pointing inwards, in the order x = lo, x = hi, y = lo, y = hi, z = lo[, z = hi]."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    points, normals = [], []
    for axis in range(3):
        for side, (p, sign) in enumerate(((lo, 1.0), (hi, -1.0))):
            if open_top and axis == 2 and side == 1:
                continue
            n = np.zeros(3)
            n[axis] = sign
            points.append(p)
            normals.append(n)
    return make_planes(points, normals, material=np.full(len(points), material), body=body, dtype=dtype)


def no_planes(dtype=None) -> Planes:
    return make_planes(np.zeros((0, 3)), np.zeros((0, 3)), dtype=dtype)
