"""The one force path: gather -> geometry -> contact model -> reduce.

The step (:mod:`dem_jax.integrate`) and the measures (:mod:`dem_jax.measure`) both call it, so
an overlap, a contact point or a force is derived in one place. Particle-particle forces use
the full (N, K) slot list: each pair is computed in both rows, so no scatter is needed (faster
on XLA:CPU than a half list). Wall forces are scattered onto particles and segments with
``segment_sum`` over the global particle-wall pair list, which also gives the force and moment
on each wall segment.

The geometry comes from the particle representation (:mod:`dem_jax.particles`), the law from
the contact model ``SimConfig.contact_model`` names (:mod:`dem_jax.contact`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .contact import ContactResponse, Kinematics, get_model
from .particles import PairGeometry, pair_geometry, wall_geometry
from .struct import pytree_dataclass


@pytree_dataclass
class PairContacts:
    """Per-slot results of a batch of contacts ((N, K) for particle slots, (Mw,) for wall
    slots): the geometry, the force (fx, fy) [N] on the row particle and the model's response
    (fn, ft, the updated history, the dissipated power). For wall slots ``p`` and ``seg`` are
    the clamped particle and segment indices and ``live`` marks a real, unshadowed slot; for
    particle slots they are None."""

    geometry: PairGeometry
    fx: jnp.ndarray
    fy: jnp.ndarray
    response: ContactResponse
    p: jnp.ndarray = None
    seg: jnp.ndarray = None
    live: jnp.ndarray = None


def _assemble(model, values, g: PairGeometry, vx, vy, spin, spin_n, w_rel, m_eff, history, dt):
    """Kinematics from the relative velocity (vx, vy) [m/s] of the partner's centre (or wall
    point) and the spins' parts of the surface velocity along the tangent ``spin`` and, for
    non-round shapes, along the normal ``spin_n`` (None for discs) [m/s], the model's
    response, and the force on i as a vector."""
    tx, ty = -g.ny, g.nx
    vn = -(vx * g.nx + vy * g.ny)
    if spin_n is not None:
        vn = vn + spin_n
    vt = vx * tx + vy * ty - spin
    r = model.response(values, g, Kinematics(vn=vn, vt=vt, w_rel=w_rel, m_eff=m_eff), history, dt)
    return -r.fn * g.nx + r.ft * tx, -r.fn * g.ny + r.ft * ty, r


def computed_once(particles, *arrays):
    """``arrays`` (leading axis N) bitwise unchanged, in a form XLA:CPU computes once before
    the gathers that read them: divided by an exact 1 known only at run time (1 where the
    particle's mass is positive, which every mass is; NaN elsewhere, which the step's checks
    would report).

    The step's predicted velocities v + dt F / m are a chain of cheap elementwise operations,
    which XLA fuses into every consumer, a gather included: each of the N K slots' reads would
    then recompute its partner's prediction from four arrays (docs/performance.md measures
    the cost). XLA does not fuse a division into a consumer that reads its elements more than
    once, so the division ends the chain there. (A quotient such as mass / mass would not do:
    XLA rewrites a / (b / c) as a c / b, which rounds.)
    """
    one = jnp.where(particles.mass > 0, 1.0, jnp.nan).astype(arrays[0].dtype)
    return tuple(a / one.reshape(one.shape + (1,) * (a.ndim - 1)) for a in arrays)


def particle_pairs(pos, vel, omega, particles, idx, history, params, config, dt) -> PairContacts:
    """The contacts of the (N, K) neighbour slots ``idx`` (padding N) with slot ``history``."""
    model = get_model(config.contact_model)
    n = pos.shape[0]
    mask = idx < n
    j = jnp.minimum(idx, n - 1)
    g = pair_geometry(pos, particles, j, mask, config)
    m = particles.mass
    mi, mj = m[:, None], m[j]
    values = model.pair_values(params, particles.material[:, None], particles.material[j])
    # gathers of columns (one index array, not (N, K, 2) index pairs), each computed once
    vx, vy, omega = computed_once(particles, vel[:, 0], vel[:, 1], omega)
    spin_n = None if g.off_i is None else omega[j] * g.off_j - omega[:, None] * g.off_i
    fx, fy, r = _assemble(model, values, g, vx[j] - vx[:, None], vy[j] - vy[:, None],
                          omega[:, None] * g.arm_i + omega[j] * g.arm_j, spin_n, omega[j] - omega[:, None],
                          mi * mj / (mi + mj), history, dt)
    return PairContacts(geometry=g, fx=fx, fy=fy, response=r)


def wall_velocity_at(walls, seg, qx, qy):
    """Velocity [m/s] of segment ``seg`` at the point q (rigid motion: vel + omega x (q - c))."""
    w = walls.omega[seg]
    return (
        walls.vel[seg, 0] - w * (qy - walls.center[seg, 1]),
        walls.vel[seg, 1] + w * (qx - walls.center[seg, 0]),
    )


def wall_pairs(pos, vel, omega, particles, walls, pid, sid, history, params, config, dt) -> PairContacts:
    """The contacts of the (Mw,) particle-wall slots (pid, sid) with slot ``history``."""
    model = get_model(config.contact_model)
    p, seg, live, g = wall_geometry(pos, particles, walls, pid, sid)
    wvx, wvy = wall_velocity_at(walls, seg, g.cx, g.cy)
    values = model.wall_values(params, particles.material[p], walls.material[seg])
    spin_n = None if g.off_i is None else -omega[p] * g.off_i
    fx, fy, r = _assemble(model, values, g, wvx - vel[p, 0], wvy - vel[p, 1], omega[p] * g.arm_i, spin_n,
                          walls.omega[seg] - omega[p], particles.mass[p], history, dt)
    return PairContacts(geometry=g, fx=fx, fy=fy, response=r, p=p, seg=seg, live=live)


def _spin_torque(c: PairContacts):
    """Torque [N m] on the row particle of each slot: the tangential force's, the normal
    force's (non-round shapes), and the model's own."""
    t = c.geometry.arm_i * c.response.ft
    if c.geometry.off_i is not None:
        t = t + c.geometry.off_i * c.response.fn
    return t if c.response.torque is None else t + c.response.torque


def _unconverged(c: PairContacts, real):
    """True when a narrow phase missed its tolerance on a touching ``real`` slot."""
    g = c.geometry
    return jnp.zeros((), bool) if g.converged is None else jnp.any(real & g.touching & ~g.converged)


def particle_contact_forces(pos, vel, omega, particles, idx, history, params, config, dt):
    """Particle-particle forces reduced over the (N, K) slots.

    Returns force (N, 2) [N], torque (N,) [N m], the updated history (N, K, ...) and whether a
    touching slot's narrow phase missed its tolerance (a bool scalar).
    """
    c = particle_pairs(pos, vel, omega, particles, idx, history, params, config, dt)
    force = jnp.stack([c.fx.sum(1), c.fy.sum(1)], axis=1)
    arm = c.geometry.arm_i
    if arm.shape[-1] == 1:  # one lever arm per row (discs): it factors out of the row's sum
        torque = arm[:, 0] * c.response.ft.sum(1)
        if c.response.torque is not None:
            torque = torque + c.response.torque.sum(1)
    else:
        torque = _spin_torque(c).sum(1)
    return force, torque, c.response.history, _unconverged(c, True)


def wall_contact_forces(pos, vel, omega, particles, walls, pid, sid, history, params, config, dt):
    """Particle-wall forces summed onto particles and segments.

    Returns force (N, 2) and torque (N,) on the particles, the updated history (Mw, ...),
    wall_force (S, 2) (force on each segment), wall_moment (S,) (moment of that force, and
    of any model torque, about the segment's ``center``) and the narrow phase's miss (bool).
    """
    n, s = particles.n, walls.n
    w = wall_pairs(pos, vel, omega, particles, walls, pid, sid, history, params, config, dt)
    to_particle = jnp.where(w.live, w.p, n)  # empty slots go to a dropped bin
    on_particles = lambda v: jax.ops.segment_sum(v, to_particle, n + 1)[:n]
    force = jnp.stack([on_particles(w.fx), on_particles(w.fy)], axis=1)
    torque = on_particles(_spin_torque(w))
    to_seg = jnp.where(w.live, w.seg, s)
    on_segments = lambda v: jax.ops.segment_sum(v, to_seg, s + 1)[:s]
    arm_x = w.geometry.cx - walls.center[w.seg, 0]
    arm_y = w.geometry.cy - walls.center[w.seg, 1]
    wall_force = jnp.stack([on_segments(-w.fx), on_segments(-w.fy)], axis=1)
    moment = arm_x * -w.fy - arm_y * -w.fx
    if w.response.torque is not None:
        moment = moment - w.response.torque
    return force, torque, w.response.history, wall_force, on_segments(moment), _unconverged(w, w.live)


def compute_forces(pos, vel, omega, particles, walls, contacts, params, config, dt):
    """Total contact force and torque on every particle, and the wall loads.

    Returns (force (N,2), torque (N,), contacts with updated histories,
    wall_force (S,2), wall_moment (S,), missed: bool, a touching slot's narrow phase missed
    its tolerance).
    """
    force, torque, xi, missed = particle_contact_forces(
        pos, vel, omega, particles, contacts.nbr_idx, contacts.nbr_xi, params, config, dt
    )
    contacts = contacts.replace(nbr_xi=xi)
    if walls.n == 0:
        zero = jnp.zeros((0,), pos.dtype)
        return force, torque, contacts, zero.reshape(0, 2), zero, missed
    wf, wt, wxi, wall_force, wall_moment, wall_missed = wall_contact_forces(
        pos, vel, omega, particles, walls, contacts.wall_pid, contacts.wall_sid, contacts.wall_xi, params, config, dt
    )
    contacts = contacts.replace(wall_xi=wxi)
    return force + wf, torque + wt, contacts, wall_force, wall_moment, missed | wall_missed
