"""Balances of a state: energies (kinetic, elastic, potential), the contacts' dissipation,
momenta, coordination, wall loads and centroids. Pure, jittable; units SI (2-D: per unit
depth); 2-D and 3-D (sphere) states alike."""

from __future__ import annotations

import jax.numpy as jnp

from .. import forces, forces3d
from ..contact import get_model
from ..particles import pair_geometry, spheres, wall_geometry
from ..state import SimConfig, SimState


def kinetic_energy(state: SimState):
    """Translational plus rotational kinetic energy [J] of the active particles."""
    p = state.particles
    spin2 = p.omega**2 if p.omega.ndim == 1 else jnp.sum(p.omega**2, axis=1)
    e = 0.5 * p.mass * jnp.sum(p.vel**2, axis=1) + 0.5 * p.inertia * spin2
    return jnp.sum(jnp.where(p.active, e, 0.0))


def _is_3d(state: SimState) -> bool:
    return state.particles.shape == "sphere"


def _slots(state: SimState):
    """(i, j, history, per pair): the particle contacts as the force path holds them: in 2-D
    the (N, K) slots (i the row, each pair in both rows: per pair 1/2), in 3-D the pair list
    (each pair once: 1)."""
    c = state.contacts
    if _is_3d(state):
        return c.pair_i, c.pair_j, c.pair_xi, 1.0
    rows = jnp.broadcast_to(jnp.arange(c.nbr_idx.shape[0], dtype=jnp.int32)[:, None], c.nbr_idx.shape)
    return rows, c.nbr_idx, c.nbr_xi, 0.5


def _slot_geometry(state: SimState, config: SimConfig):
    p, c = state.particles, state.contacts
    n = p.n
    if _is_3d(state):
        return spheres.pair_geometry(p.pos, p, jnp.minimum(c.pair_i, n - 1), jnp.minimum(c.pair_j, n - 1), c.pair_i < n,
                                     config)
    return pair_geometry(p.pos, p, jnp.minimum(c.nbr_idx, n - 1), c.nbr_idx < n, config)


def pair_overlaps(state: SimState, config: SimConfig):
    """Overlap [m] of every particle contact slot (0 for empty slots and gaps): (N, K) in 2-D
    (each pair in both rows), (P,) in 3-D (the pair list, each pair once)."""
    g = _slot_geometry(state, config)
    return jnp.where(g.touching, g.overlap, 0.0)


def wall_overlaps(state: SimState):
    """(Mw,) overlap [m] of every particle-wall pair slot (0 for empty, shadowed and open slots)."""
    p, c, w = state.particles, state.contacts, state.walls
    if w.n == 0:
        return jnp.zeros(c.wall_pid.shape, p.pos.dtype)
    g = wall_geometry(p.pos, p, w, c.wall_pid, c.wall_sid)[3]
    return jnp.where(g.touching, g.overlap, 0.0)


def elastic_energy(state: SimState, params, config: SimConfig):
    """Energy [J] stored in the contacts, as the contact model counts it."""
    model = get_model(config.contact_model)
    energy = model.elastic_energy_3d if _is_3d(state) else model.elastic_energy
    p, c, w = state.particles, state.contacts, state.walls
    n = p.n
    i, j, xi, per_pair = _slots(state)
    values = model.pair_values(params, p.material[jnp.minimum(i, n - 1)], p.material[jnp.minimum(j, n - 1)])
    total = per_pair * jnp.sum(energy(values, _slot_geometry(state, config), xi))
    if w.n:
        i, seg, _, g = wall_geometry(p.pos, p, w, c.wall_pid, c.wall_sid)
        xi = jnp.where(g.touching.reshape(g.touching.shape + (1,) * (c.wall_xi.ndim - 1)), c.wall_xi, 0.0)  # a shadowed slot's copy
        total = total + jnp.sum(energy(model.wall_values(params, p.material[i], w.material[seg]), g, xi))
    return total


def contact_pairs(state: SimState, params, config: SimConfig):
    """The force path's contacts at this state (its velocities and springs): particle slots
    ((N, K) in 2-D, the pair list in 3-D), and wall slots (None without walls)."""
    p, c, w = state.particles, state.contacts, state.walls
    if _is_3d(state):
        path, slots = forces3d, (c.pair_i, c.pair_j, c.pair_xi)
    else:
        path, slots = forces, (c.nbr_idx, c.nbr_xi)
    pp = path.particle_pairs(p.pos, p.vel, p.omega, p, *slots, params, config, config.dt)
    pw = path.wall_pairs(p.pos, p.vel, p.omega, p, w, c.wall_pid, c.wall_sid, c.wall_xi, params, config, config.dt) if w.n else None
    return pp, pw


def contact_dissipation(state: SimState, params, config: SimConfig):
    """Power [W] dissipated in all contacts at this state (the contact model's dissipation:
    dashpots, and friction while sliding), evaluated with the state's velocities and springs.
    In steady forcing its time average equals the power the boundary objects deliver."""
    pp, pw = contact_pairs(state, params, config)
    total = _slots(state)[3] * jnp.sum(pp.response.dissipation)
    if pw is not None:
        total = total + jnp.sum(pw.response.dissipation)
    return total


def potential_energy(state: SimState, params):
    """Gravitational potential energy [J], -sum m g . x."""
    p = state.particles
    return -jnp.sum(jnp.where(p.active, p.mass * (p.pos @ params.gravity), 0.0))


def momentum(state: SimState):
    """Total linear momentum (D,) [kg m/s]."""
    p = state.particles
    return jnp.sum(jnp.where(p.active[:, None], p.mass[:, None] * p.vel, 0.0), axis=0)


def angular_momentum(state: SimState):
    """Total angular momentum about the origin [kg m^2/s] (orbital + spin; a scalar in 2-D,
    (3,) in 3-D)."""
    p = state.particles
    if p.pos.shape[1] == 3:
        per = p.mass[:, None] * jnp.cross(p.pos, p.vel) + p.inertia[:, None] * p.omega
        return jnp.sum(jnp.where(p.active[:, None], per, 0.0), axis=0)
    orbital = p.mass * (p.pos[:, 0] * p.vel[:, 1] - p.pos[:, 1] * p.vel[:, 0])
    return jnp.sum(jnp.where(p.active, orbital + p.inertia * p.omega, 0.0))


def coordination(state: SimState, config: SimConfig):
    """Mean number of particle-particle contacts per active particle."""
    touching = pair_overlaps(state, config) > 0
    act = state.particles.active
    contacts = jnp.sum(touching) * _slots(state)[3]
    return 2 * contacts / jnp.maximum(jnp.sum(act), 1)  # each contact touches two particles


def total_wall_force(state: SimState):
    """(D,) [N] total force the particles exert on all walls."""
    return jnp.sum(state.wall_force, axis=0)


def centroid(state: SimState, select, weight: str = "mass"):
    """(2,) [m] centroid of the active particles where ``select`` (N,) bool is True,
    mass-weighted (or ``weight="count"``). The tumbler's signal (seed, section 10)."""
    p = state.particles
    w = jnp.where(p.active & select, p.mass if weight == "mass" else 1.0, 0.0)
    return jnp.sum(w[:, None] * p.pos, axis=0) / jnp.maximum(jnp.sum(w), jnp.finfo(p.pos.dtype).tiny)
