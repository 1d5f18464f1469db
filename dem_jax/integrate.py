"""The predictor-corrector velocity-Verlet step.

``step(state, params, config) -> state`` is pure; the forces come from :mod:`dem_jax.forces`.

Integration (seed eqs. 4-5; velocity Verlet with a velocity predictor, second order; the seed
uses a second-order predictor-corrector):
  v_half = v + dt/2 a(t);  x(t+dt) = x + dt v_half;  (same for omega, angle)
  v_pred = v + dt a(t)                                  (predictor)
  a(t+dt) = F(x(t+dt), v_pred) / m + g;  v(t+dt) = v_half + dt/2 a(t+dt)   (corrector).
The dashpots and the tangential spring increment use the predicted full-step velocities:
with the half-step velocities instead (LAMMPS' choice, ``SimConfig.force_velocities=
"half-step"``), the damping lags by dt/2 and the recovered restitution is off by up to 26 %
at 25 steps per collision (eps = 0.1, measured).
"""

from __future__ import annotations

import jax.numpy as jnp

from .errors import ErrorCode
from .forces import compute_forces
from .particles import Particles
from .space import squared_displacement
from .state import SimConfig, SimState
from .walls import bodies as bodies_mod


def _accelerations(force, torque, particles: Particles, gravity):
    act = particles.active
    acc = jnp.where(act[:, None], force / particles.mass[:, None] + gravity, 0.0)
    alpha = jnp.where(act, torque / particles.inertia, 0.0)
    return acc, alpha


def force_velocities(p, acc, alpha, vel_half, omega_half, config: SimConfig):
    """The velocities and spins the velocity-dependent forces see: the predicted full-step
    ones (default) or, with ``SimConfig.force_velocities="half-step"``, the half-step ones
    (LAMMPS' fix nve/sphere: the same run as LAMMPS, step for step)."""
    if config.force_velocities == "half-step":
        return vel_half, omega_half
    return p.vel + config.dt * acc, p.omega + config.dt * alpha


def wrap_positions(pos, config: SimConfig):
    """Positions (N, D) [m] brought back into the domain along each periodic axis."""
    for axis, periodic in enumerate(config.periodic):
        if periodic:
            x0 = config.domain_lo[axis]
            pos = pos.at[:, axis].set(x0 + jnp.mod(pos[:, axis] - x0, config.period(axis)))
    return pos


def drain(pos, vel_half, vel_pred, omega_half, omega_pred, act, config: SimConfig):
    """The open bottom (``SimConfig.outflow_y`` in 2-D, ``outflow_z`` in 3-D): an active
    particle whose centre fell below it leaves the run, turned inactive, at rest, parked two
    cells below the domain. Returns the arguments (but config) updated; unchanged without one."""
    if config.outflow is None:
        return pos, vel_half, vel_pred, omega_half, omega_pred, act
    axis, height = config.outflow
    gone = act & (pos[:, axis] < height)
    park = jnp.asarray(config.domain_lo[axis] - 2 * config.cell_size, pos.dtype)
    pos = pos.at[:, axis].set(jnp.where(gone, park, pos[:, axis]))
    stop = lambda v: jnp.where(gone.reshape(gone.shape + (1,) * (v.ndim - 1)), 0.0, v)  # noqa: E731
    return pos, stop(vel_half), stop(vel_pred), stop(omega_half), stop(omega_pred), act & ~gone


def update_bodies(b, walls, wall_force, wall_moment, params, t, predicted, dt):
    """Loads on each body, and the corrector of its force-controlled DOF (m s'' = F . u + ...)
    and of its free DOFs (m q'' = F + m g + F_cables, I q_angle'' = T + T_cables).

    ``b`` holds the moved s, q (:func:`dem_jax.walls.bodies.predict`) and, in s_dot/s_acc and
    q_dot/q_acc, the values of the previous step; ``predicted`` = (s_dot, q_dot) predicted.
    """
    if b.n == 0:
        return b
    s_dot_pred, q_dot_pred = predicted
    force, torque = bodies_mod.body_loads(walls, b, wall_force, wall_moment)
    cable_force, cable_torque, tension = bodies_mod.cable_loads(b, t)
    on_axis = jnp.any(b.axis != 0, axis=1)
    f_axis = (
        jnp.sum(force * b.axis, axis=1)
        + bodies_mod.applied_load(b, t)
        + b.mass * (b.axis @ params.gravity)
        - b.servo_k * (b.s - b.servo_target)
        - b.servo_c * s_dot_pred
    )
    s_acc = jnp.where(on_axis, f_axis / jnp.where(on_axis, b.mass, 1.0), 0.0)
    s_dot = b.s_dot + 0.5 * dt * (b.s_acc + s_acc)
    free = b.free > 0
    load = jnp.concatenate([force + cable_force + b.mass[:, None] * params.gravity,
                            (torque + cable_torque)[:, None]], axis=1)
    d = b.dim
    inertia = jnp.stack([b.mass] * d + [b.inertia], axis=1)
    q_acc = jnp.where(free, load / jnp.where(free, inertia, 1.0), 0.0)
    q_dot = b.q_dot + 0.5 * dt * (b.q_acc + q_acc)
    dq = q_dot - q_dot_pred
    v_ref = b.v_ref + (s_dot - s_dot_pred)[:, None] * b.axis + dq[:, :d]
    spin = b.spin + dq[:, d]
    power = -(jnp.sum(force * v_ref, axis=1) + torque * spin)  # delivered to the particles
    return b.replace(s_dot=s_dot, s_acc=s_acc, q_dot=q_dot, q_acc=q_acc, v_ref=v_ref, spin=spin, force=force,
                     torque=torque, power=power, cables=b.cables.replace(tension=tension))


def move_bodies(state, dt):
    """The bodies moved to the step's end time t_new (the free DOFs by Verlet, their velocities
    predicted) and their walls placed: (bodies, walls, predicted velocities, t_new)."""
    b, walls = state.bodies, state.walls
    t_new = (state.step + 1).astype(state.particles.pos.dtype) * dt
    predicted = (b.s_dot, b.q_dot)
    if b.n:
        b, predicted = bodies_mod.predict(b, dt)
        walls, b = bodies_mod.place(walls, b, t_new, predicted)
    return b, walls, predicted, t_new


def step_flags(pos, vel, omega, act, contacts, walls, b, config: SimConfig, missed):
    """The step's error flags (int32) and the largest displacement since the last build [m]
    of any particle or moving wall (the skin check)."""
    disp2 = squared_displacement(pos, contacts.ref_pos, config)
    max_disp = jnp.sqrt(jnp.max(jnp.where(act, disp2, 0.0)))
    max_disp = jnp.maximum(max_disp, bodies_mod.wall_displacement_bound(walls, b, contacts.body_ref, contacts.body_angle))
    finite = jnp.all(jnp.isfinite(pos) & jnp.isfinite(vel)) & jnp.all(jnp.isfinite(omega))
    lo = jnp.asarray(config.domain_lo, pos.dtype)
    hi = jnp.asarray(config.domain_hi, pos.dtype)
    inside = jnp.all(~act[:, None] | ((pos >= lo) & (pos <= hi)))
    free = jnp.any(b.free > 0, axis=1)
    bodies_inside = jnp.all(~free[:, None] | ((b.ref >= lo) & (b.ref <= hi)))
    finite = finite & jnp.all(jnp.isfinite(b.q) & jnp.isfinite(b.q_dot))
    flags = (
        jnp.where(max_disp > 0.5 * config.skin, ErrorCode.SKIN_EXCEEDED, 0)
        | jnp.where(finite, 0, ErrorCode.NAN)
        | jnp.where(inside, 0, ErrorCode.ESCAPED)
        | jnp.where(missed, ErrorCode.NARROW_PHASE, 0)
        | jnp.where(bodies_inside, 0, ErrorCode.BODY_ESCAPED)
    ).astype(jnp.int32)
    return flags, max_disp


def step(state: SimState, params, config: SimConfig) -> SimState:
    """One predictor-corrector velocity-Verlet step (eqs. 4-5). Pure; no neighbour rebuild."""
    p = state.particles
    dt = config.dt
    act = p.active
    b, walls, predicted, t_new = move_bodies(state, dt)
    acc, alpha = _accelerations(state.force, state.torque, p, params.gravity)
    vel_half = p.vel + 0.5 * dt * acc
    omega_half = p.omega + 0.5 * dt * alpha
    pos = wrap_positions(jnp.where(act[:, None], p.pos + dt * vel_half, p.pos), config)
    angle = p.angle + dt * omega_half
    # Predictor: full-step velocities for the velocity-dependent forces (second order).
    vel_pred, omega_pred = force_velocities(p, acc, alpha, vel_half, omega_half, config)
    pos, vel_half, vel_pred, omega_half, omega_pred, act = drain(pos, vel_half, vel_pred, omega_half, omega_pred, act,
                                                                 config)
    p = p.replace(active=act)
    force, torque, contacts, wall_force, wall_moment, missed = compute_forces(
        pos, vel_pred, omega_pred, p.replace(angle=angle), walls, state.contacts, params, config, dt
    )
    b = update_bodies(b, walls, wall_force, wall_moment, params, t_new, predicted, dt)
    acc, alpha = _accelerations(force, torque, p, params.gravity)
    vel = vel_half + 0.5 * dt * acc
    omega = omega_half + 0.5 * dt * alpha

    # In-run checks: flags only, the host driver raises.
    flags, max_disp = step_flags(pos, vel, omega, act, contacts, walls, b, config, missed)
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
