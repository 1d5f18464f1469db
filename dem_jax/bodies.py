"""Rigid boundary objects: groups of wall segments with a pose that moves during a run.

Seed, section 2: "objects are constructed from segments ... Arbitrary rigid body and surface
motions can also be specified. External forces, such as cables ..., can be attached".

Each body b has a reference point and an angle. Its pose at time t:

  ref(t)   = ref0 + v tau(t) + A sin(2 pi f t) + r_o (cos(W tau) - 1, sin(W tau)) + s(t) u
  angle(t) = angle0 + omega tau(t)

(the r_o term: the reference point orbits the point ref0 - (r_o, 0) at W rad/s, as the
cylinder of a centrifugal mill on its arm, seed section 5; with omega = 0 the cylinder keeps
its orientation, with omega = -W it turns against the arm)

where tau(t) = t, or with a start-up ramp of ``ramp_time`` T > 0 (velocity and spin rising
linearly from 0 to v and omega over T, as a mill motor starting): tau = t^2 / (2 T) for
t < T and t - T / 2 after;

with a prescribed velocity v, spin omega (about the reference point), vibration amplitude A
(a vector) and frequency f, all traced (gradients flow through them), and an optional
force-controlled degree of freedom s along the unit axis u: m s'' = F_contact . u + F_load(t)
+ m g . u - k_servo (s - s_servo) - c_servo s'. F_load is piecewise constant in time (a load
schedule, such as the shear tester's 400, 300, 200, 100 N). The axis u = 0 means no free DOF.

Segments carry local end points (in the body frame) and a body index; segment -1 bodies are
fixed. ``place`` writes the world geometry and the rigid velocity field into ``Walls``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import geometry
from .struct import pytree_dataclass


@pytree_dataclass
class Bodies:
    """B rigid bodies (all (B, ...) arrays; B may be 0).

    ref0: (B, 2) [m] reference point at t = 0 (rotation centre, torque reference).
    angle0: (B,) [rad]. vel: (B, 2) [m/s] prescribed translation. omega: (B,) [rad/s].
    vib_amp: (B, 2) [m] and vib_freq: (B,) [Hz] sinusoidal vibration of the reference point.
    ramp_time: (B,) [s] start-up time over which vel and omega rise linearly from 0 (0: none).
    orbit_radius: (B,) [m] and orbit_omega: (B,) [rad/s] circular orbit of the reference point.
    axis: (B, 2) unit vector of the force-controlled DOF (zeros: none).
    mass: (B,) [kg] (per unit depth) of the force-controlled DOF.
    load_times: (B, L) [s] ascending switch times; load_values: (B, L) [N] applied force along
      the axis from each switch time on (before the first: load_values[:, 0]).
    servo_k: (B,) [N/m], servo_c: (B,) [N s/m], servo_target: (B,) [m] optional servo on s.
    s, s_dot, s_acc: (B,) [m, m/s, m/s^2] state of the free DOF.
    ref: (B, 2) [m], angle: (B,) [rad], v_ref: (B, 2) [m/s], spin: (B,) [rad/s]: the pose,
      reference-point velocity and angular velocity at the current step (spin = omega once
      any ramp is over).
    force: (B, 2) [N] total contact force the particles exert on the body (last step).
    torque: (B,) [N m] its moment about the reference point. power: (B,) [W] delivered by the
      body to the particles, -(force . v_ref + torque spin).
    """

    ref0: jnp.ndarray
    angle0: jnp.ndarray
    vel: jnp.ndarray
    omega: jnp.ndarray
    vib_amp: jnp.ndarray
    vib_freq: jnp.ndarray
    ramp_time: jnp.ndarray
    orbit_radius: jnp.ndarray
    orbit_omega: jnp.ndarray
    axis: jnp.ndarray
    mass: jnp.ndarray
    load_times: jnp.ndarray
    load_values: jnp.ndarray
    servo_k: jnp.ndarray
    servo_c: jnp.ndarray
    servo_target: jnp.ndarray
    s: jnp.ndarray
    s_dot: jnp.ndarray
    s_acc: jnp.ndarray
    ref: jnp.ndarray
    angle: jnp.ndarray
    v_ref: jnp.ndarray
    spin: jnp.ndarray
    force: jnp.ndarray
    torque: jnp.ndarray
    power: jnp.ndarray

    @property
    def n(self) -> int:
        return self.ref0.shape[0]


def make_bodies(ref0, angle0=None, vel=None, omega=None, vib_amp=None, vib_freq=None, axis=None, mass=None,
                load_times=None, load_values=None, servo_k=None, servo_c=None, servo_target=None, ramp_time=None,
                orbit_radius=None, orbit_omega=None, dtype=None) -> Bodies:
    """Build Bodies; every argument is (B, ...) and defaults to zero (a fixed body)."""
    dtype = dtype or jnp.zeros(()).dtype
    ref0 = np.asarray(ref0, np.float64).reshape(-1, 2)
    b = ref0.shape[0]
    z1, z2 = np.zeros(b), np.zeros((b, 2))

    def arr(v, default):
        return jnp.asarray(default if v is None else np.broadcast_to(np.asarray(v, np.float64), np.shape(default)), dtype)

    lt = np.zeros((b, 1)) if load_times is None else np.asarray(load_times, np.float64).reshape(b, -1)
    lv = np.zeros_like(lt) if load_values is None else np.asarray(load_values, np.float64).reshape(b, -1)
    if lt.shape != lv.shape:
        raise ValueError(f"Bodies: load_times {lt.shape} and load_values {lv.shape} must have the same shape")
    if np.any(np.diff(lt, axis=1) < 0):
        raise ValueError("Bodies.load_times must be ascending in each row")
    ax = z2 if axis is None else np.asarray(axis, np.float64).reshape(b, 2)
    norm = np.linalg.norm(ax, axis=1)
    if np.any((norm > 0) & ~np.isclose(norm, 1.0)):
        raise ValueError(f"Bodies.axis must be unit vectors or zero; got norms {norm.tolist()}")
    mass_np = z1 if mass is None else np.broadcast_to(np.asarray(mass, np.float64), (b,))
    if np.any((norm > 0) & (mass_np <= 0)):
        raise ValueError("Bodies.mass must be > 0 for a body with a force-controlled axis")
    m = jnp.asarray(mass_np, dtype)
    return Bodies(
        ref0=jnp.asarray(ref0, dtype), angle0=arr(angle0, z1), vel=arr(vel, z2), omega=arr(omega, z1),
        vib_amp=arr(vib_amp, z2), vib_freq=arr(vib_freq, z1), ramp_time=arr(ramp_time, z1),
        orbit_radius=arr(orbit_radius, z1), orbit_omega=arr(orbit_omega, z1), axis=jnp.asarray(ax, dtype), mass=m,
        load_times=jnp.asarray(lt, dtype), load_values=jnp.asarray(lv, dtype),
        servo_k=arr(servo_k, z1), servo_c=arr(servo_c, z1), servo_target=arr(servo_target, z1),
        s=jnp.zeros((b,), dtype), s_dot=jnp.zeros((b,), dtype), s_acc=jnp.zeros((b,), dtype),
        ref=jnp.asarray(ref0, dtype), angle=arr(angle0, z1), v_ref=arr(vel, z2), spin=arr(omega, z1),
        force=jnp.zeros((b, 2), dtype), torque=jnp.zeros((b,), dtype), power=jnp.zeros((b,), dtype),
    )


def no_bodies(dtype=None) -> Bodies:
    return make_bodies(np.zeros((0, 2)), dtype=dtype)


def prescribed_pose(bodies: Bodies, t):
    """(ref (B, 2), angle (B,)) of the prescribed part of the motion at time t [s]."""
    phase = 2 * jnp.pi * bodies.vib_freq * t
    ramp = bodies.ramp_time
    safe = jnp.where(ramp > 0, ramp, 1.0)
    tau = jnp.where(ramp > 0, jnp.where(t < ramp, 0.5 * t * t / safe, t - 0.5 * ramp), t)
    turn = bodies.orbit_omega * tau
    orbit = bodies.orbit_radius[:, None] * jnp.stack([jnp.cos(turn) - 1.0, jnp.sin(turn)], axis=1)
    ref = bodies.ref0 + bodies.vel * tau[:, None] + bodies.vib_amp * jnp.sin(phase)[:, None] + orbit
    return ref, bodies.angle0 + bodies.omega * tau


def pose_and_velocity(bodies: Bodies, t):
    """Full pose and rigid velocity at t: (ref, angle, v_ref (B, 2), omega (B,))."""
    (ref, angle), (v_ref, w) = jax.jvp(lambda tt: prescribed_pose(bodies, tt), (t,), (jnp.ones_like(t),))
    ref = ref + bodies.s[:, None] * bodies.axis
    v_ref = v_ref + bodies.s_dot[:, None] * bodies.axis
    return ref, angle, v_ref, w


def applied_load(bodies: Bodies, t):
    """(B,) [N] the load schedule's force along each body's axis at time t."""
    idx = jnp.sum(bodies.load_times <= t, axis=1) - 1
    return jnp.take_along_axis(bodies.load_values, jnp.clip(idx, 0, None)[:, None], axis=1)[:, 0]


def rotate(angle, v):
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def place(walls, bodies: Bodies, t, s_dot=None):
    """Move the bodies to time t and place their segments.

    Returns (walls with the geometry and rigid velocity field of every moving segment,
    bodies with ref, angle, v_ref updated). s_dot: (B,) optional velocity of the free DOF for
    the velocity field (the integrator passes its predicted value).
    """
    if bodies.n == 0:
        return walls, bodies
    b = bodies if s_dot is None else bodies.replace(s_dot=s_dot)
    ref, angle, v_ref, w = pose_and_velocity(b, t)
    bodies = bodies.replace(ref=ref, angle=angle, v_ref=v_ref, spin=w)
    if walls.n == 0:
        return walls, bodies
    moving = walls.body >= 0
    bi = jnp.maximum(walls.body, 0)
    turn = (angle - bodies.angle0)[bi]
    ref_s, ref0_s = ref[bi], bodies.ref0[bi]
    a = jnp.where(moving[:, None], ref_s + rotate(turn, walls.a0 - ref0_s), walls.a0)
    bb = jnp.where(moving[:, None], ref_s + rotate(turn, walls.b0 - ref0_s), walls.b0)
    walls = walls.replace(
        a=a, b=bb,
        vel=jnp.where(moving[:, None], v_ref[bi], walls.vel),
        omega=jnp.where(moving, w[bi], walls.omega),
        center=jnp.where(moving[:, None], ref_s, walls.center),
    )
    return walls, bodies


def wall_displacement_bound(walls, bodies: Bodies, ref_build, angle_build):
    """Largest distance [m] any moving segment point can have moved since the last build:
    |d ref| + |d angle| * (the body's reach from its reference point)."""
    if bodies.n == 0 or walls.n == 0:
        return jnp.zeros((), walls.a.dtype)
    moving = walls.body >= 0
    bi = jnp.maximum(walls.body, 0)
    ref = bodies.ref[bi]
    reach = jnp.maximum(jnp.linalg.norm(walls.a - ref, axis=1), jnp.linalg.norm(walls.b - ref, axis=1))
    arc = walls.bulge != 0  # an arc reaches at most |centre - ref| + R
    cx, cy, radius = geometry.arc_center_radius(
        walls.a[:, 0], walls.a[:, 1], walls.b[:, 0], walls.b[:, 1], jnp.where(arc, walls.bulge, 1.0))
    arc_reach = jnp.hypot(cx - ref[:, 0], cy - ref[:, 1]) + radius
    reach = jnp.where(arc, jnp.maximum(reach, arc_reach), reach)
    moved = jnp.linalg.norm(bodies.ref - ref_build, axis=1)[bi] + jnp.abs(bodies.angle - angle_build)[bi] * reach
    return jnp.max(jnp.where(moving, moved, 0.0))


def body_loads(walls, bodies: Bodies, wall_force, wall_moment):
    """(force (B, 2), torque (B,)): sums over each body's segments of the particles' force
    and its moment about the body's reference point (the segments' velocity centre)."""
    seg_body = jnp.where(walls.body >= 0, walls.body, bodies.n)
    force = jax.ops.segment_sum(wall_force, seg_body, bodies.n + 1)[: bodies.n]
    torque = jax.ops.segment_sum(wall_moment, seg_body, bodies.n + 1)[: bodies.n]
    return force, torque
