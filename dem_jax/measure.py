"""Bulk measures of a state. Pure, jittable; units SI (2-D: per unit depth).

So far: energies (kinetic, elastic), contact dissipation, momentum, wall loads, coordination,
the centroid of a material and the mixing index. The seed's binning / smoothing / wear /
flow-rate toolkit is still to come (issue 5).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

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


def centroid(state: SimState, select, weight: str = "mass"):
    """(2,) [m] centroid of the active particles where ``select`` (N,) bool is True,
    mass-weighted (or ``weight="count"``). The tumbler's signal (seed, section 10)."""
    p = state.particles
    w = jnp.where(p.active & select, p.mass if weight == "mass" else 1.0, 0.0)
    return jnp.sum(w[:, None] * p.pos, axis=0) / jnp.maximum(jnp.sum(w), jnp.finfo(p.pos.dtype).tiny)


def mixing_index(pos, species, active, lo, hi, bin_size: float, smooth: float = 0.0, weights=None):
    """Segregation of two species: 0 perfectly mixed, 1 perfectly segregated (DESIGN.md).

    The local fraction phi_g of species 1 in square bins g of ``bin_size`` [m] over lo..hi,
    its occupancy-weighted standard deviation sigma about the global fraction Phi, scaled by
    the fully segregated value sqrt(Phi (1 - Phi)):  I = sigma / sqrt(Phi (1 - Phi)). (A random
    mixture of n particles per bin gives about 1 / sqrt(n), not 0.)

    With ``smooth`` = l > 0 [m] each particle counts in every bin centre g with the Gaussian
    weight exp(-|x - g|^2 / (2 l^2)) instead of only in its own bin: a smooth function of the
    positions, for gradients; it tends to the binned form as l -> 0 (keep l above ~bin / 20
    in float32: the weights of a bin's own particles must not underflow).

    pos: (N, 2) [m]; species: (N,) 0/1 (or a fraction in [0, 1]); active: (N,) bool;
    weights: (N,) per-particle weight (mass for a mass fraction; default 1, by number).
    """
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    nx, ny = (int(v) for v in np.maximum(1, np.ceil((hi - lo) / bin_size)))
    w = jnp.where(active, 1.0 if weights is None else weights, 0.0).astype(pos.dtype)
    a = w * jnp.asarray(species, pos.dtype)
    if smooth > 0:
        gx = jnp.asarray(lo[0] + bin_size * (np.arange(nx) + 0.5), pos.dtype)
        gy = jnp.asarray(lo[1] + bin_size * (np.arange(ny) + 0.5), pos.dtype)
        kx = jnp.exp(-((pos[:, 0:1] - gx[None]) ** 2) / (2 * smooth**2))  # (N, nx)
        ky = jnp.exp(-((pos[:, 1:2] - gy[None]) ** 2) / (2 * smooth**2))  # (N, ny)
        n_g = jnp.einsum("i,ix,iy->xy", w, kx, ky).ravel()
        a_g = jnp.einsum("i,ix,iy->xy", a, kx, ky).ravel()
    else:
        c = jnp.floor((pos - jnp.asarray(lo, pos.dtype)) / bin_size).astype(jnp.int32)
        cell = jnp.clip(c[:, 0], 0, nx - 1) + nx * jnp.clip(c[:, 1], 0, ny - 1)
        n_g = jax.ops.segment_sum(w, cell, nx * ny)
        a_g = jax.ops.segment_sum(a, cell, nx * ny)
    total = jnp.sum(w)
    phi = jnp.sum(a) / total
    occupied = n_g > 0
    local = jnp.where(occupied, a_g / jnp.where(occupied, n_g, 1.0), phi)
    ratio = jnp.sum(n_g * (local - phi) ** 2) / jnp.maximum(jnp.sum(n_g), jnp.finfo(pos.dtype).tiny) / (phi * (1 - phi))
    ok = ratio > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, ratio, 1.0)), 0.0)  # double where: finite gradient at 0
