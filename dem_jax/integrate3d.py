"""The 3-D step: the same predictor-corrector velocity Verlet as :mod:`dem_jax.integrate`, for
spheres (translations and angular velocities as 3-vectors; a sphere needs no orientation).

  v_half = v + dt/2 a(t);  x(t+dt) = x + dt v_half;  w_half = w + dt/2 alpha(t)
  v_pred = v + dt a(t), w_pred = w + dt alpha(t)           (predictor, for the dashpots;
                                                            or v_half, w_half: SimConfig.force_velocities)
  a(t+dt) = F(x(t+dt), v_pred, w_pred) / m + g;  v(t+dt) = v_half + dt/2 a(t+dt)   (corrector)
"""

from __future__ import annotations

import jax.numpy as jnp

from .forces3d import compute_forces
from .integrate import drain, force_velocities, move_bodies, step_flags, update_bodies, wrap_positions


def accelerations(force, torque, particles, gravity):
    """(a (N, 3) [m/s^2], alpha (N, 3) [rad/s^2]); zero on inactive rows."""
    act = particles.active[:, None]
    acc = jnp.where(act, force / particles.mass[:, None] + gravity, 0.0)
    alpha = jnp.where(act, torque / particles.inertia[:, None], 0.0)
    return acc, alpha


def step(state, params, config):
    """One 3-D step (pure; no neighbour rebuild). ``state`` holds Spheres, Planes and the
    bodies that translate them."""
    p = state.particles
    dt = config.dt
    act = p.active
    b, walls, predicted, t_new = move_bodies(state, dt)
    acc, alpha = accelerations(state.force, state.torque, p, params.gravity)
    vel_half = p.vel + 0.5 * dt * acc
    omega_half = p.omega + 0.5 * dt * alpha
    pos = wrap_positions(jnp.where(act[:, None], p.pos + dt * vel_half, p.pos), config)
    vel_pred, omega_pred = force_velocities(p, acc, alpha, vel_half, omega_half, config)
    pos, vel_half, vel_pred, omega_half, omega_pred, act = drain(pos, vel_half, vel_pred, omega_half, omega_pred, act,
                                                                 config)
    p = p.replace(active=act)
    force, torque, contacts, wall_force, wall_moment, _ = compute_forces(
        pos, vel_pred, omega_pred, p, walls, state.contacts, params, config, dt)
    b = update_bodies(b, walls, wall_force, wall_moment, params, t_new, predicted, dt)
    acc, alpha = accelerations(force, torque, p, params.gravity)
    vel = vel_half + 0.5 * dt * acc
    omega = omega_half + 0.5 * dt * alpha

    flags, max_disp = step_flags(pos, vel, omega, act, contacts, walls, b, config, missed=False)
    diag = state.diag.replace(flags=state.diag.flags | flags,
                              max_displacement=jnp.maximum(state.diag.max_displacement, max_disp))
    return state.replace(particles=p.replace(pos=pos, vel=vel, omega=omega), contacts=contacts, walls=walls, bodies=b,
                         force=force, torque=torque, wall_force=wall_force, wall_moment=wall_moment,
                         step=state.step + 1, diag=diag)
