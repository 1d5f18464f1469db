"""Impacts on walls and the Finnie wear they cause (seed, section 3). Pure, jittable; 2-D."""

from __future__ import annotations

import jax.numpy as jnp

from ..forces import wall_velocity_at
from ..particles import wall_geometry
from ..state import SimState


def finnie_wear(mass, speed, angle, hardness, efficiency: float = 0.1):
    """Volume [m^3] (2-D: per unit depth when the mass is) cut by one impact (Finnie's model,
    seed section 3): W = c m v^2 / p * f(alpha) with the impact angle alpha to the surface,
    f = sin(2 alpha) - 3 sin^2(alpha) for tan(alpha) <= 1/3 and cos^2(alpha) / 3 above;
    c: the wear efficiency (the seed's estimate 0.1 to 0.2), p: the surface's flow stress [Pa]."""
    a = jnp.clip(angle, 0.0, 0.5 * jnp.pi)
    shallow = jnp.tan(a) <= 1.0 / 3.0
    f = jnp.where(shallow, jnp.sin(2 * a) - 3 * jnp.sin(a) ** 2, jnp.cos(a) ** 2 / 3)
    return efficiency * mass * speed**2 / hardness * f


def wall_impacts(before: SimState, after: SimState):
    """The particle-wall contacts that began between two consecutive states (one step apart)
    and their impact kinematics, over ``after``'s pair slots (Mw,):
    (new (bool), speed [m/s] and angle [rad] to the surface of the particle relative to the
    wall at the contact point, from ``before``'s velocities, segment index, contact point
    (qx, qy))."""
    p0, p1, w = before.particles, after.particles, after.walls
    c = after.contacts
    i, seg, _, g1 = wall_geometry(p1.pos, p1, w, c.wall_pid, c.wall_sid)
    g0 = wall_geometry(p0.pos, p0, before.walls, c.wall_pid, jnp.minimum(c.wall_sid, before.walls.n), shadowed=True)[3]
    new = g1.touching & ~(g0.overlap > 0)  # touching now, not within reach of the segment before
    qx1, qy1 = g1.cx, g1.cy
    rel = p0.vel[i] - jnp.stack(wall_velocity_at(w, seg, qx1, qy1), axis=1)
    speed = jnp.sqrt(jnp.sum(rel * rel, axis=1))
    vn = rel[:, 0] * g1.nx + rel[:, 1] * g1.ny  # towards the wall
    angle = jnp.arcsin(jnp.clip(vn / jnp.where(speed > 0, speed, 1.0), -1.0, 1.0))
    return new, speed, angle, seg, qx1, qy1
