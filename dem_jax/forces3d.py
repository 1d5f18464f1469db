"""The 3-D force path (spheres and planes): gather -> geometry -> contact model -> reduce.

Particle pairs over the pair list (``Contacts.pair_i < pair_j``, each pair once: a third to a
fifth of the (N, K) slots a row layout evaluates), their forces and torques reduced onto both
spheres with ``segment_sum``; wall pairs over one global list reduced the same way. Geometry
from :mod:`dem_jax.particles.spheres`, the law from the model's ``response_3d``.

Kinematics of a contact seen from sphere i, with n the unit normal from i to its partner and
the contact point at arm_i along n from i's centre (arm_j back along n from j's):
  v_rel = v_j - v_i - (arm_i omega_i + arm_j omega_j) x n   (partner's surface relative to i's)
  v_n = -(v_rel . n) (> 0 closing),  v_t = v_rel - (v_rel . n) n.
The force on i is -F_n n + F_t and its torque arm_i n x F_t (plus the model's torque, a
rolling resistance, where it has one).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .contact import Kinematics, get_model
from .forces import PairContacts, computed_once
from .particles.spheres import hand_over_history, pair_geometry, wall_geometry


def _respond(model, values, g, v_rel, spin, w_rel, m_eff, history, dt):
    """The model's response and the force on i (..., 3), from the relative velocity of the
    partner's centre (or wall point) ``v_rel`` and ``spin`` = arm_i omega_i + arm_j omega_j."""
    v_rel = v_rel - jnp.cross(spin, g.n)
    v_dot_n = jnp.sum(v_rel * g.n, axis=-1)
    kin = Kinematics(vn=-v_dot_n, vt=v_rel - v_dot_n[..., None] * g.n, w_rel=w_rel, m_eff=m_eff)
    r = model.response_3d(values, g, kin, history, dt)
    return -r.fn[..., None] * g.n + r.ft, r


def particle_pairs(pos, vel, omega, particles, pair_i, pair_j, history, params, config, dt) -> PairContacts:
    """The contacts of the (P,) pairs (pair_i, pair_j) (padding N); ``fx`` holds the force
    vectors (P, 3) on sphere pair_i (``fy`` is None), ``p`` and ``seg`` the clamped indices
    of the two spheres and ``live`` the real entries."""
    model = get_model(config.contact_model)
    n = pos.shape[0]
    live = pair_i < n
    i, j = jnp.minimum(pair_i, n - 1), jnp.minimum(pair_j, n - 1)
    g = pair_geometry(pos, particles, i, j, live, config)
    m = particles.mass
    values = model.pair_values(params, particles.material[i], particles.material[j])
    vel, omega = computed_once(particles, vel, omega)
    spin = g.arm_i[:, None] * omega[i] + g.arm_j[:, None] * omega[j]
    f, r = _respond(model, values, g, vel[j] - vel[i], spin, omega[j] - omega[i], m[i] * m[j] / (m[i] + m[j]), history,
                    dt)
    return PairContacts(geometry=g, fx=f, fy=None, response=r, p=i, seg=j, live=live)


def wall_pairs(pos, vel, omega, particles, planes, pid, sid, history, params, config, dt) -> PairContacts:
    """The contacts of the (Mw,) sphere-plane slots (pid, sid); ``fx`` holds (Mw, 3) forces."""
    model = get_model(config.contact_model)
    p, s, live, g = wall_geometry(pos, particles, planes, pid, sid)
    values = model.wall_values(params, particles.material[p], planes.material[s])
    wall_vel = planes.vel[s] + jnp.cross(planes.spin[s], g.c - planes.center[s])  # a turning body's field
    f, r = _respond(model, values, g, wall_vel - vel[p], g.arm_i[:, None] * omega[p], planes.spin[s] - omega[p],
                    particles.mass[p], history, dt)
    return PairContacts(geometry=g, fx=f, fy=None, response=r, p=p, seg=s, live=live)


def _torque(c: PairContacts):
    """arm_i n x F_t on the row sphere of each slot (..., 3) [N m], plus the model's own torque
    (a rolling resistance) where it has one."""
    t = jnp.cross(c.geometry.arm_i[..., None] * c.geometry.n, c.response.ft)
    return t if c.response.torque is None else t + c.response.torque


def compute_forces(pos, vel, omega, particles, planes, contacts, params, config, dt):
    """Total contact force (N, 3) and torque (N, 3) on every sphere and the plane loads.

    Returns (force, torque, contacts with updated histories, wall_force (S, 3) [N] on each
    plane, wall_moment (S, 3) [N m] of that force about the plane's ``point``, missed: False).
    """
    n, s = particles.n, planes.n
    c = particle_pairs(pos, vel, omega, particles, contacts.pair_i, contacts.pair_j, contacts.pair_xi, params, config, dt)
    # the pair's force -F on j; the tangential torques arm n x F_t on both (n and F_t turn with
    # the side), a rolling resistance's moment opposite on j
    spin = jnp.cross(c.geometry.n, c.response.ft)
    own = 0.0 if c.response.torque is None else c.response.torque
    at_i, at_j = contacts.pair_i, contacts.pair_j  # an empty entry holds N: the dropped bin
    force = (jax.ops.segment_sum(c.fx, at_i, n + 1, indices_are_sorted=True)
             - jax.ops.segment_sum(c.fx, at_j, n + 1))[:n]
    torque = (jax.ops.segment_sum(c.geometry.arm_i[:, None] * spin + own, at_i, n + 1, indices_are_sorted=True)
              + jax.ops.segment_sum(c.geometry.arm_j[:, None] * spin - own, at_j, n + 1))[:n]
    contacts = contacts.replace(pair_xi=c.response.history)
    missed = jnp.zeros((), bool)
    if s == 0:
        zero = jnp.zeros((0, 3), pos.dtype)
        return force, torque, contacts, zero, zero, missed
    w = wall_pairs(pos, vel, omega, particles, planes, contacts.wall_pid, contacts.wall_sid, contacts.wall_xi, params,
                   config, dt)
    to_particle = jnp.where(w.live, w.p, n)
    force = force + jax.ops.segment_sum(w.fx, to_particle, n + 1)[:n]
    torque = torque + jax.ops.segment_sum(_torque(w), to_particle, n + 1)[:n]
    to_plane = jnp.where(w.live, w.seg, s)
    wall_force = jax.ops.segment_sum(-w.fx, to_plane, s + 1)[:s]
    arm = w.geometry.c - planes.point[w.seg]
    moment = jnp.cross(arm, -w.fx)
    if w.response.torque is not None:  # the reaction of a rolling resistance
        moment = moment - w.response.torque
    wall_moment = jax.ops.segment_sum(moment, to_plane, s + 1)[:s]
    xi = w.response.history
    if planes.kind == "mesh":
        xi = hand_over_history(contacts.wall_pid, contacts.wall_sid, w.geometry.carrier, xi, s)
    return force, torque, contacts.replace(wall_xi=xi), wall_force, wall_moment, missed
