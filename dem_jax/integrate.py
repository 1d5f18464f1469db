"""Force assembly and the predictor-corrector velocity-Verlet step.

``step(state, params, config) -> state`` is pure. Forces use the full (N, K) slot list: each
pair is computed in both rows, so no scatter is needed for particle-particle forces (faster on
XLA:CPU than a half list, DESIGN.md). Wall forces are scattered onto segments with
``segment_sum`` over the global particle-wall pair list, to give the force and moment on
each wall segment.

Integration (seed eqs. 4-5; velocity Verlet with a velocity predictor, second order; the seed
uses a second-order predictor-corrector):
  v_half = v + dt/2 a(t);  x(t+dt) = x + dt v_half;  (same for omega, angle)
  v_pred = v + dt a(t)                                  (predictor)
  a(t+dt) = F(x(t+dt), v_pred) / m + g;  v(t+dt) = v_half + dt/2 a(t+dt)   (corrector).
The dashpots and the tangential spring increment use the predicted full-step velocities:
with the half-step velocities instead, the damping lags by dt/2 and the recovered
restitution is off by up to 26 % at 25 steps per collision (eps = 0.1, measured).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import bodies as bodies_mod
from .contact import pair_forces
from .errors import ErrorCode
from .geometry import wall_pair_points
from .neighbors import minimum_image_dx
from .params import ContactParams, damping_ratio
from .state import Contacts, Particles, SimConfig, SimState, Walls
from .struct import pytree_dataclass


def _table(table, mi, mj):
    """Per-contact lookup of an (M, M') table; a 1x1 table is used as a scalar (no gather)."""
    if table.shape == (1, 1):
        return table[0, 0]
    return table[mi, mj]


def _safe_unit(dx, dy, mask):
    d2 = dx * dx + dy * dy
    ok = mask & (d2 > 0)
    d = jnp.sqrt(jnp.where(ok, d2, 1.0))  # double-where: finite gradients at d = 0
    return jnp.where(ok, dx / d, 1.0), jnp.where(ok, dy / d, 0.0), jnp.where(ok, d, 0.0)


def particle_contact_forces(pos, vel, omega, particles: Particles, idx, xi, params: ContactParams, config: SimConfig, dt):
    """Particle-particle forces over the (N, K) slots.

    Returns force (N, 2) [N], torque (N,) [N m], xi_new (N, K) [m], loss (N, K) [W] (each
    pair appears in both rows).
    """
    n = pos.shape[0]
    mask = idx < n
    j = jnp.minimum(idx, n - 1)
    x, y = pos[:, 0], pos[:, 1]
    vx, vy = vel[:, 0], vel[:, 1]
    r, m = particles.radius, particles.mass
    dx = minimum_image_dx(x[j] - x[:, None], config)
    dy = y[j] - y[:, None]
    nx, ny, d = _safe_unit(dx, dy, mask)
    rj = r[j]
    overlap = r[:, None] + rj - d
    touching = mask & (overlap > 0)
    mi, mj = m[:, None], m[j]
    m_eff = mi * mj / (mi + mj)
    mat_i, mat_j = particles.material[:, None], particles.material[j]
    fx, fy, ft, _, xi_new, loss = pair_forces(
        nx, ny, overlap, touching,
        vx[j] - vx[:, None], vy[j] - vy[:, None],
        omega[:, None] * r[:, None] + omega[j] * rj,
        m_eff, xi, params.kn, params.kt,
        damping_ratio(_table(params.eps, mat_i, mat_j)), params.ct_ratio,
        _table(params.mu, mat_i, mat_j), dt,
    )
    force = jnp.stack([fx.sum(1), fy.sum(1)], axis=1)
    torque = r * ft.sum(1)
    return force, torque, xi_new, loss


def wall_velocity_at(walls: Walls, seg, qx, qy):
    """Velocity [m/s] of segment ``seg`` at the point q (rigid motion: vel + omega x (q - c))."""
    w = walls.omega[seg]
    return (
        walls.vel[seg, 0] - w * (qy - walls.center[seg, 1]),
        walls.vel[seg, 1] + w * (qx - walls.center[seg, 0]),
    )


@pytree_dataclass
class WallPairs:
    """Per-slot results of the particle-wall contacts (all (Mw,)): particle p and segment seg
    (clamped indices), live (a real, unshadowed slot), touching, the contact point q [m], the
    force (fx, fy) [N] on the particle, ft [N] its signed tangential part, xi [m] the updated
    spring, loss [W] the dissipated power."""

    p: jnp.ndarray
    seg: jnp.ndarray
    live: jnp.ndarray
    touching: jnp.ndarray
    qx: jnp.ndarray
    qy: jnp.ndarray
    fx: jnp.ndarray
    fy: jnp.ndarray
    ft: jnp.ndarray
    xi: jnp.ndarray
    loss: jnp.ndarray


def wall_pair_forces(pos, vel, omega, particles: Particles, walls: Walls, pid, sid, wxi, params: ContactParams, dt) -> WallPairs:
    """The contact law of eqs. (2)-(3) over the global list of Mw (particle, segment) slots."""
    p, seg, px, py, qx, qy, live = wall_pair_points(pos, walls, pid, sid)  # a joint counts once
    nx, ny, d = _safe_unit(qx - px, qy - py, live)
    r = particles.radius[p]
    overlap = r - d
    touching = live & (overlap > 0)
    wvx, wvy = wall_velocity_at(walls, seg, qx, qy)
    fx, fy, ft, _, xi, loss = pair_forces(
        nx, ny, overlap, touching,
        wvx - vel[p, 0], wvy - vel[p, 1], omega[p] * r,
        particles.mass[p], wxi, params.kn, params.kt,
        damping_ratio(_table(params.eps_wall, particles.material[p], walls.material[seg])), params.ct_ratio,
        _table(params.mu_wall, particles.material[p], walls.material[seg]), dt,
    )
    return WallPairs(p=p, seg=seg, live=live, touching=touching, qx=qx, qy=qy, fx=fx, fy=fy, ft=ft, xi=xi, loss=loss)


def wall_contact_forces(pos, vel, omega, particles: Particles, walls: Walls, pid, sid, wxi, params: ContactParams, dt):
    """Particle-wall forces summed onto particles and segments.

    Returns force (N, 2) and torque (N,) on the particles, wxi_new (Mw,), wall_force (S, 2)
    (force on each segment) and wall_moment (S,) (moment of that force about the segment's
    ``center``).
    """
    n, s = particles.n, walls.n
    w = wall_pair_forces(pos, vel, omega, particles, walls, pid, sid, wxi, params, dt)
    to_particle = jnp.where(w.live, w.p, n)  # empty slots go to a dropped bin
    force = jnp.stack([jax.ops.segment_sum(w.fx, to_particle, n + 1)[:n], jax.ops.segment_sum(w.fy, to_particle, n + 1)[:n]], axis=1)
    torque = jax.ops.segment_sum(particles.radius[w.p] * w.ft, to_particle, n + 1)[:n]
    to_seg = jnp.where(w.live, w.seg, s)
    arm_x = w.qx - walls.center[w.seg, 0]
    arm_y = w.qy - walls.center[w.seg, 1]
    wall_force = jnp.stack([jax.ops.segment_sum(-w.fx, to_seg, s + 1)[:s], jax.ops.segment_sum(-w.fy, to_seg, s + 1)[:s]], axis=1)
    moment = jax.ops.segment_sum(arm_x * -w.fy - arm_y * -w.fx, to_seg, s + 1)[:s]
    return force, torque, w.xi, wall_force, moment


def compute_forces(pos, vel, omega, particles: Particles, walls: Walls, contacts: Contacts, params: ContactParams, config: SimConfig, dt):
    """Total contact force and torque on every particle, and the wall loads.

    Returns (force (N,2), torque (N,), contacts with updated springs,
    wall_force (S,2), wall_moment (S,)).
    """
    force, torque, xi, _ = particle_contact_forces(
        pos, vel, omega, particles, contacts.nbr_idx, contacts.nbr_xi, params, config, dt
    )
    contacts = contacts.replace(nbr_xi=xi)
    if walls.n == 0:
        zero = jnp.zeros((0,), pos.dtype)
        return force, torque, contacts, zero.reshape(0, 2), zero
    wf, wt, wxi, wall_force, wall_moment = wall_contact_forces(
        pos, vel, omega, particles, walls, contacts.wall_pid, contacts.wall_sid, contacts.wall_xi, params, dt
    )
    contacts = contacts.replace(wall_xi=wxi)
    return force + wf, torque + wt, contacts, wall_force, wall_moment


def _accelerations(force, torque, particles: Particles, gravity):
    act = particles.active
    acc = jnp.where(act[:, None], force / particles.mass[:, None] + gravity, 0.0)
    alpha = jnp.where(act, torque / particles.inertia, 0.0)
    return acc, alpha


def wrap_positions(pos, config: SimConfig):
    if not config.periodic_x:
        return pos
    x0 = config.domain_lo[0]
    return pos.at[:, 0].set(x0 + jnp.mod(pos[:, 0] - x0, config.period_x))


def update_bodies(b, walls, wall_force, wall_moment, params, t, s_dot_pred, dt):
    """Loads on each body, and the corrector of its force-controlled DOF (m s'' = F . u + ...).

    ``b`` holds the predicted s and, in s_dot/s_acc, the values of the previous step.
    """
    force, torque = bodies_mod.body_loads(walls, b, wall_force, wall_moment)
    free = jnp.any(b.axis != 0, axis=1)
    f_axis = (
        jnp.sum(force * b.axis, axis=1)
        + bodies_mod.applied_load(b, t)
        + b.mass * (b.axis @ params.gravity)
        - b.servo_k * (b.s - b.servo_target)
        - b.servo_c * s_dot_pred
    )
    s_acc = jnp.where(free, f_axis / jnp.where(free, b.mass, 1.0), 0.0)
    s_dot = b.s_dot + 0.5 * dt * (b.s_acc + s_acc)
    v_ref = b.v_ref + (s_dot - s_dot_pred)[:, None] * b.axis
    power = -(jnp.sum(force * v_ref, axis=1) + torque * b.spin)  # delivered to the particles
    return b.replace(s_dot=s_dot, s_acc=s_acc, v_ref=v_ref, force=force, torque=torque, power=power)


def step(state: SimState, params: ContactParams, config: SimConfig) -> SimState:
    """One predictor-corrector velocity-Verlet step (eqs. 4-5). Pure; no neighbour rebuild."""
    p = state.particles
    dt = config.dt
    act = p.active
    b, walls = state.bodies, state.walls
    t_new = (state.step + 1).astype(p.pos.dtype) * dt
    if b.n:  # move the bodies: the free DOF by Verlet, its velocity predicted
        s_dot_pred = b.s_dot + dt * b.s_acc
        b = b.replace(s=b.s + dt * b.s_dot + 0.5 * dt * dt * b.s_acc)
        walls, b = bodies_mod.place(walls, b, t_new, s_dot=s_dot_pred)
    acc, alpha = _accelerations(state.force, state.torque, p, params.gravity)
    vel_half = p.vel + 0.5 * dt * acc
    omega_half = p.omega + 0.5 * dt * alpha
    pos = wrap_positions(jnp.where(act[:, None], p.pos + dt * vel_half, p.pos), config)
    angle = p.angle + dt * omega_half
    # Predictor: full-step velocities for the velocity-dependent forces (second order).
    vel_pred = p.vel + dt * acc
    omega_pred = p.omega + dt * alpha
    if config.outflow_y is not None:  # an open bottom: what falls through leaves the run
        gone = act & (pos[:, 1] < config.outflow_y)
        park = jnp.asarray(config.domain_lo[1] - 2 * config.cell_size, pos.dtype)
        pos = pos.at[:, 1].set(jnp.where(gone, park, pos[:, 1]))
        vel_half, vel_pred = (jnp.where(gone[:, None], 0.0, v) for v in (vel_half, vel_pred))
        omega_half, omega_pred = (jnp.where(gone, 0.0, w) for w in (omega_half, omega_pred))
        act = act & ~gone
        p = p.replace(active=act)
    force, torque, contacts, wall_force, wall_moment = compute_forces(
        pos, vel_pred, omega_pred, p, walls, state.contacts, params, config, dt
    )
    if b.n:
        b = update_bodies(b, walls, wall_force, wall_moment, params, t_new, s_dot_pred, dt)
    acc, alpha = _accelerations(force, torque, p, params.gravity)
    vel = vel_half + 0.5 * dt * acc
    omega = omega_half + 0.5 * dt * alpha

    # In-run checks: flags only, the host driver raises.
    disp = minimum_image_dx(pos[:, 0] - contacts.ref_pos[:, 0], config), pos[:, 1] - contacts.ref_pos[:, 1]
    max_disp = jnp.sqrt(jnp.max(jnp.where(act, disp[0] ** 2 + disp[1] ** 2, 0.0)))
    max_disp = jnp.maximum(max_disp, bodies_mod.wall_displacement_bound(walls, b, contacts.body_ref, contacts.body_angle))
    finite = jnp.all(jnp.isfinite(pos) & jnp.isfinite(vel)) & jnp.all(jnp.isfinite(omega))
    lo = jnp.asarray(config.domain_lo, pos.dtype)
    hi = jnp.asarray(config.domain_hi, pos.dtype)
    inside = jnp.all(~act[:, None] | ((pos >= lo) & (pos <= hi)))
    flags = (
        jnp.where(max_disp > 0.5 * config.skin, ErrorCode.SKIN_EXCEEDED, 0)
        | jnp.where(finite, 0, ErrorCode.NAN)
        | jnp.where(inside, 0, ErrorCode.ESCAPED)
    ).astype(jnp.int32)
    diag = state.diag.replace(
        flags=state.diag.flags | flags,
        max_displacement=jnp.maximum(state.diag.max_displacement, max_disp),
    )
    return state.replace(
        particles=p.replace(pos=pos, vel=vel, angle=angle, omega=omega),
        contacts=contacts,
        walls=walls,
        bodies=b,
        force=force,
        torque=torque,
        wall_force=wall_force,
        wall_moment=wall_moment,
        step=state.step + 1,
        diag=diag,
    )
