"""Wear of walls (seed, section 3.3): impacts and the Finnie wear each causes, summed in bins
along the walls' surfaces, and the power the particles dissipate on each bin (sliding
included), whose time average over the flow stress is the wear if all of it went into
cutting. Pure, jittable; 2-D."""

from __future__ import annotations

import jax.numpy as jnp

from ..forces import wall_velocity_at
from ..particles import wall_geometry
from ..state import SimConfig, SimState
from .balances import contact_pairs
from .fields import segment_bin_sum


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
    return _impacts(before, after)[1:]


def _impacts(before: SimState, after: SimState):
    """:func:`wall_impacts` with the particle index of each slot first."""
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
    return i, new, speed, angle, seg, qx1, qy1


def impact_wear_bins(before: SimState, after: SimState, hardness: float, bin_size: float, max_bins: int,
                     efficiency: float = 1.0):
    """(S, max_bins) [m^3; 2-D: m^2 per metre] the Finnie wear (:func:`finnie_wear`) of the
    impacts that began between two consecutive states (:func:`wall_impacts`), in the bins of
    their contact points along each segment (as :func:`~dem_jax.measure.fields.surface_bins`).
    Sum it over every step of a window for the wear the window's impacts cause."""
    w = after.walls
    if w.n == 0:
        return jnp.zeros((0, max_bins), after.particles.pos.dtype)
    i, new, speed, angle, seg, qx, qy = _impacts(before, after)
    volume = finnie_wear(after.particles.mass[i], speed, angle, hardness, efficiency)
    return segment_bin_sum(w, seg, qx, qy, new, volume, bin_size, max_bins)


def wall_power_bins(state: SimState, params, config: SimConfig, bin_size: float, max_bins: int):
    """(S, max_bins) [W; 2-D: W/m] the power the particles' contacts dissipate on each wall
    segment, in the bins of :func:`~dem_jax.measure.fields.surface_bins` (the model's
    dissipation: the dashpots and, while sliding, the friction F_t v_t).

    Its time average P over a run, divided by the surface's flow stress p, is the volume
    the seed's Finnie model removes with every particle cutting ("the proportion of kinetic
    energy that goes into producing wear", section 3.3: the idealised wear, c = 1); see
    :func:`wear_rate`."""
    w = state.walls
    if w.n == 0:
        return jnp.zeros((0, max_bins), state.particles.pos.dtype)
    pair = contact_pairs(state, params, config)[1]
    g = pair.geometry
    return segment_bin_sum(w, pair.seg, g.cx, g.cy, g.touching, pair.response.dissipation, bin_size, max_bins)


def wear_rate(power, hardness: float, bin_size: float, efficiency: float = 1.0):
    """Wear depth rate [m/s] of surface bins from their mean dissipated power ``power``
    [W/m, 2-D] (:func:`wall_power_bins` averaged over time): efficiency * P / (hardness *
    bin_size), ``hardness`` the flow stress [Pa], ``bin_size`` [m] the bins' length (a
    scalar or one per bin); efficiency 1 is the seed's idealised
    wear (its estimate of the real fraction: 0.1 - 0.2). Multiply by 3.6e9 for mm per 1000 h."""
    return efficiency * jnp.asarray(power) / (hardness * bin_size)
