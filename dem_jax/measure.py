"""Bulk measures of a state. Pure, jittable; units SI (2-D: per unit depth).

So far: energies (kinetic, elastic), contact dissipation, momentum, wall loads, coordination.
The seed's binning / smoothing / wear /
flow-rate toolkit is still to come (issue 5).
"""

from __future__ import annotations

import jax.numpy as jnp

from .geometry import wall_pair_points
from .integrate import particle_contact_forces, wall_contact_forces
from .neighbors import minimum_image_dx
from .params import ContactParams
from .state import SimConfig, SimState


def kinetic_energy(state: SimState):
    """Translational plus rotational kinetic energy [J] of the active particles."""
    p = state.particles
    e = 0.5 * p.mass * jnp.sum(p.vel**2, axis=1) + 0.5 * p.inertia * p.omega**2
    return jnp.sum(jnp.where(p.active, e, 0.0))


def pair_overlaps(state: SimState, config: SimConfig):
    """(N, K) overlap [m] of every neighbour slot (0 for empty slots and gaps)."""
    p, c = state.particles, state.contacts
    n = p.n
    j = jnp.minimum(c.nbr_idx, n - 1)
    dx = minimum_image_dx(p.pos[j, 0] - p.pos[:, None, 0], config)
    dy = p.pos[j, 1] - p.pos[:, None, 1]
    d = jnp.sqrt(dx * dx + dy * dy)
    ov = p.radius[:, None] + p.radius[j] - d
    return jnp.where((c.nbr_idx < n) & (ov > 0), ov, 0.0)


def wall_overlaps(state: SimState):
    """(Mw,) overlap [m] of every particle-wall pair slot."""
    p, c, w = state.particles, state.contacts, state.walls
    if w.n == 0:
        return jnp.zeros(c.wall_xi.shape, p.pos.dtype)
    i, _, px, py, qx, qy, live = wall_pair_points(p.pos, w, c.wall_pid, c.wall_sid)
    ov = p.radius[i] - jnp.sqrt((qx - px) ** 2 + (qy - py) ** 2)
    return jnp.where(live & (ov > 0), ov, 0.0)


def elastic_energy(state: SimState, params: ContactParams, config: SimConfig):
    """Energy [J] stored in normal and tangential springs (pairs are listed twice: halved)."""
    c = state.contacts
    pp = 0.5 * jnp.sum(0.5 * params.kn * pair_overlaps(state, config) ** 2 + 0.5 * params.kt * c.nbr_xi**2)
    pw = jnp.sum(0.5 * params.kn * wall_overlaps(state) ** 2 + 0.5 * params.kt * c.wall_xi**2)
    return pp + pw


def contact_dissipation(state: SimState, params: ContactParams, config: SimConfig):
    """Power [W] dissipated in all contacts at this state (dem_jax.contact.pair_forces:
    dashpots, and friction while sliding), evaluated with the state's velocities and springs.
    In steady forcing its time average equals the power the boundary objects deliver."""
    p, c, w = state.particles, state.contacts, state.walls
    dt = config.dt
    _, _, _, pp = particle_contact_forces(p.pos, p.vel, p.omega, p, c.nbr_idx, c.nbr_xi, params, config, dt)
    total = 0.5 * jnp.sum(pp)  # each pair sits in both rows
    if w.n:
        total = total + jnp.sum(wall_contact_forces(p.pos, p.vel, p.omega, p, w, c.wall_pid, c.wall_sid, c.wall_xi, params, dt)[5])
    return total


def potential_energy(state: SimState, params: ContactParams):
    """Gravitational potential energy [J], -sum m g . x."""
    p = state.particles
    return -jnp.sum(jnp.where(p.active, p.mass * (p.pos @ params.gravity), 0.0))


def momentum(state: SimState):
    """Total linear momentum (2,) [kg m/s]."""
    p = state.particles
    return jnp.sum(jnp.where(p.active[:, None], p.mass[:, None] * p.vel, 0.0), axis=0)


def angular_momentum(state: SimState):
    """Total angular momentum about the origin [kg m^2/s] (orbital + spin)."""
    p = state.particles
    orbital = p.mass * (p.pos[:, 0] * p.vel[:, 1] - p.pos[:, 1] * p.vel[:, 0])
    return jnp.sum(jnp.where(p.active, orbital + p.inertia * p.omega, 0.0))


def coordination(state: SimState, config: SimConfig):
    """Mean number of particle-particle contacts per active particle."""
    touching = pair_overlaps(state, config) > 0
    act = state.particles.active
    return jnp.sum(touching) / jnp.maximum(jnp.sum(act), 1)


def total_wall_force(state: SimState):
    """(2,) [N] total force the particles exert on all wall segments."""
    return jnp.sum(state.wall_force, axis=0)

