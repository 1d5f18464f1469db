"""Rigid boundary objects: groups of wall segments with a pose that moves during a run.

Seed, section 2: "objects are constructed from segments ... Arbitrary rigid body and surface
motions can also be specified. External forces, such as cables ..., can be attached".

Each body b has a reference point and an angle. Its pose at time t:

  ref(t)   = ref0 + v tau(t) + A sin(2 pi f t) + r_o (cos(W tau) - 1, sin(W tau)) + s(t) u
  angle(t) = angle0 + omega tau(t)

(the r_o term: the reference point orbits the point ref0 - (r_o, 0) at W rad/s, as the
cylinder of a centrifugal mill on its arm, seed section 5; with omega = 0 the cylinder keeps
its orientation, turning at -W relative to the arm; with omega = -W it turns at -W absolute)

plus, for a free body, the displacement q = (q_x, q_y, q_angle) of its free degrees of freedom,

where tau(t) = t, or with a start-up ramp of ``ramp_time`` T > 0 (velocity and spin rising
linearly from 0 to v and omega over T, as a mill motor starting): tau = t^2 / (2 T) for
t < T and t - T / 2 after;

with a prescribed velocity v, spin omega (about the reference point), vibration amplitude A
(a vector) and frequency f, all traced (gradients flow through them), and an optional
force-controlled degree of freedom s along the unit axis u: m s'' = F_contact . u + F_load(t)
+ m g . u - k_servo (s - s_servo) - c_servo s'. F_load is piecewise constant in time (a load
schedule, such as the shear tester's 400, 300, 200, 100 N). The axis u = 0 means no free DOF.

Free bodies: any of x, y and the angle may instead be free (``free`` (B, 3)), moved by Newton's
and Euler's laws about the reference point, which is then the body's centre of mass:
m q_xy'' = F_contact + m g + F_cables, I q_angle'' = T_contact + T_cables (torques about ref).
The other degrees of freedom keep their prescribed motion. Cables (:class:`Cables`) are
tension-only spring-dashpots from a point of a body to a fixed anchor whose rest length follows
a piecewise-linear schedule (a winch paying out or hauling in).

Segments carry local end points (in the body frame) and a body index; segment -1 bodies are
fixed. ``place`` writes the world geometry and the rigid velocity field into ``Walls``.

In 3-D (``ref0`` (B, 3)) bodies move planes and triangles (:class:`~dem_jax.walls.planes.Planes`):
a prescribed velocity, vibration, a force-controlled axis and free translations, and a
prescribed turn (``omega``, ``ramp_time``) about the body's ``turn_axis`` through its reference
point, which turns its triangles (an infinite plane may not turn); no orbit, free angle or
cables (refused by :func:`make_bodies`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..struct import pytree_dataclass
from . import segments
from .planes import Planes


@pytree_dataclass
class Cables:
    """C cables (all (C, ...) arrays; C may be 0), each from a point on a body to a fixed anchor.

    body: (C,) int32, the body the cable pulls. point0: (C, 2) [m] the attachment point at t = 0
      (world frame, like the segments; it moves rigidly with the body).
    anchor: (C, 2) [m] the fixed end (a fairlead or a boom sheave).
    stiffness: (C,) [N/m] and damping: (C,) [N s/m] (per metre of depth, as every 2-D force).
    times: (C, L) [s] ascending and lengths: (C, L) [m]: the rest length, linear between the
      knots and constant outside them (a winch schedule; one knot: a fixed length).
    tension: (C,) [N] the last step's tension, max(0, k stretch + c stretch rate) while taut
      (stretch = distance - rest length > 0) and 0 while slack: a cable only pulls.
    """

    body: jnp.ndarray
    point0: jnp.ndarray
    anchor: jnp.ndarray
    stiffness: jnp.ndarray
    damping: jnp.ndarray
    times: jnp.ndarray
    lengths: jnp.ndarray
    tension: jnp.ndarray

    @property
    def n(self) -> int:
        return self.body.shape[0]


def make_cables(body, point, anchor, stiffness, damping=0.0, lengths=None, times=None, dtype=None) -> Cables:
    """Build Cables. body, point (C, 2), anchor (C, 2), stiffness, damping: per cable;
    lengths (C, L) [m] with times (C, L) [s]: the rest-length schedule (default: each cable's
    distance at t = 0, constant, so it starts taut at zero tension)."""
    dtype = dtype or jnp.zeros(()).dtype
    point = np.asarray(point, np.float64).reshape(-1, 2)
    c = point.shape[0]
    anchor = np.broadcast_to(np.asarray(anchor, np.float64), (c, 2))
    if lengths is None:
        lengths = np.linalg.norm(anchor - point, axis=1)[:, None]
    lengths = np.asarray(lengths, np.float64).reshape(c, -1) if c else np.zeros((0, 1))
    times = np.zeros_like(lengths) if times is None else np.broadcast_to(np.asarray(times, np.float64), lengths.shape)
    if np.any(np.diff(times, axis=1) <= 0):
        raise ValueError("Cables.times must be strictly ascending in each row (one row of schedule knots per cable)")
    if np.any(lengths < 0):
        raise ValueError(f"Cables.lengths must be >= 0 [m]; got a minimum of {lengths.min()}")
    k = np.broadcast_to(np.asarray(stiffness, np.float64), (c,))
    cd = np.broadcast_to(np.asarray(damping, np.float64), (c,))
    if np.any(k <= 0) or np.any(cd < 0):
        raise ValueError(f"Cables.stiffness must be > 0 and damping >= 0; got {k.tolist()}, {cd.tolist()}")
    return Cables(
        body=jnp.asarray(np.broadcast_to(np.asarray(body), (c,)), jnp.int32), point0=jnp.asarray(point, dtype),
        anchor=jnp.asarray(anchor, dtype), stiffness=jnp.asarray(k, dtype), damping=jnp.asarray(cd, dtype),
        times=jnp.asarray(times, dtype), lengths=jnp.asarray(lengths, dtype), tension=jnp.zeros((c,), dtype))


def no_cables(dtype=None) -> Cables:
    return make_cables(np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 2)), np.ones(0), dtype=dtype)


def winch_lengths(length0: float, times, rates):
    """(times, lengths): the knots of a rest-length schedule that starts at ``length0`` [m]
    and changes at ``rates[i]`` [m/s] (negative: hauling in) from ``times[i]`` to
    ``times[i + 1]`` [s] (the last rate holds to ``times[-1]``, then the length stays)."""
    times = np.asarray(times, np.float64)
    rates = np.asarray(rates, np.float64)
    if rates.shape != (times.size - 1,):
        raise ValueError(f"winch_lengths: {times.size} times bound {times.size - 1} rates, got {rates.size}")
    lengths = length0 + np.concatenate([[0.0], np.cumsum(rates * np.diff(times))])
    return times, lengths


@pytree_dataclass
class Bodies:
    """B rigid bodies (all (B, ...) arrays; B may be 0) in D = 2 or 3 dimensions.

    ref0: (B, D) [m] reference point at t = 0 (rotation centre, torque reference).
    angle0: (B,) [rad]. vel: (B, D) [m/s] prescribed translation. omega: (B,) [rad/s].
    vib_amp: (B, D) [m] and vib_freq: (B,) [Hz] sinusoidal vibration of the reference point.
    ramp_time: (B,) [s] start-up time over which vel and omega rise linearly from 0 (0: none).
    orbit_radius: (B,) [m] and orbit_omega: (B,) [rad/s] circular orbit of the reference point.
    axis: (B, D) unit vector of the force-controlled DOF (zeros: none).
    mass: (B,) [kg] (in 2-D per unit depth) of the force-controlled DOF.
    load_times: (B, L) [s] ascending switch times; load_values: (B, L) [N] applied force along
      the axis from each switch time on (before the first: load_values[:, 0]).
    servo_k: (B,) [N/m], servo_c: (B,) [N s/m], servo_target: (B,) [m] optional servo on s.
    s, s_dot, s_acc: (B,) [m, m/s, m/s^2] state of the force-controlled DOF.
    free: (B, D + 1) 1 where a translation (x, y[, z]) or the angle is a free degree of
      freedom, else 0.
    turn_axis: (B, 3) unit vector the angle turns about (3-D; in 2-D always z).
    inertia: (B,) [kg m^2] moment of inertia about the reference point (free angle).
    q, q_dot, q_acc: (B, D + 1) [m ..., rad and per s, per s^2] displacement of the free DOFs.
    cables: the :class:`Cables` pulling on the bodies.
    ref: (B, D) [m], angle: (B,) [rad], v_ref: (B, D) [m/s], spin: (B,) [rad/s]: the pose,
      reference-point velocity and angular velocity at the current step (spin = omega once
      any ramp is over).
    force: (B, D) [N] total contact force the particles exert on the body (last step).
    torque: (B,) [N m] its moment about the reference point (3-D: the moment's component
      along turn_axis). power: (B,) [W] delivered by the body to the particles,
      -(force . v_ref + torque spin).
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
    free: jnp.ndarray
    turn_axis: jnp.ndarray
    inertia: jnp.ndarray
    q: jnp.ndarray
    q_dot: jnp.ndarray
    q_acc: jnp.ndarray
    cables: Cables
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

    @property
    def dim(self) -> int:
        return self.ref0.shape[1]


def make_bodies(ref0, angle0=None, vel=None, omega=None, vib_amp=None, vib_freq=None, axis=None, mass=None,
                load_times=None, load_values=None, servo_k=None, servo_c=None, servo_target=None, ramp_time=None,
                orbit_radius=None, orbit_omega=None, free=None, inertia=None, free_vel=None, cables=None,
                turn_axis=None, dtype=None) -> Bodies:
    """Build Bodies; every argument is (B, ...) and defaults to zero (a fixed body).

    ref0 (B, D) sets the dimension: D = 2 (bodies of wall segments) or 3 (bodies of planes and
    triangles: translations, and a prescribed turn at ``omega`` about ``turn_axis`` (B, 3),
    default z, through ref; triangles turn, infinite planes may not).
    free: (B, D + 1) booleans, the free degrees of freedom (x, y[, z],
    angle); a free body needs ``mass`` > 0 (and ``inertia`` > 0 with a free angle), its ``ref0``
    is its centre of mass, and no prescribed motion may act on a free coordinate. free_vel:
    (B, D + 1) [m/s ..., rad/s] the free DOFs' velocities at t = 0. cables: :class:`Cables`
    (default none)."""
    dtype = dtype or jnp.zeros(()).dtype
    ref0 = np.asarray(ref0, np.float64)
    d = ref0.shape[-1] if ref0.ndim == 2 else 2
    if d not in (2, 3):
        raise ValueError(f"make_bodies: ref0 must be (B, 2) or (B, 3) [m]; got shape {ref0.shape}")
    ref0 = ref0.reshape(-1, d)
    b = ref0.shape[0]
    z1, z2 = np.zeros(b), np.zeros((b, d))

    def arr(v, default):
        return jnp.asarray(default if v is None else np.broadcast_to(np.asarray(v, np.float64), np.shape(default)), dtype)

    lt = np.zeros((b, 1)) if load_times is None else np.asarray(load_times, np.float64).reshape(b, -1)
    lv = np.zeros_like(lt) if load_values is None else np.asarray(load_values, np.float64).reshape(b, -1)
    if lt.shape != lv.shape:
        raise ValueError(f"Bodies: load_times {lt.shape} and load_values {lv.shape} must have the same shape")
    if np.any(np.diff(lt, axis=1) < 0):
        raise ValueError("Bodies.load_times must be ascending in each row")
    ax = z2 if axis is None else np.asarray(axis, np.float64).reshape(b, d)
    norm = np.linalg.norm(ax, axis=1)
    if np.any((norm > 0) & ~np.isclose(norm, 1.0)):
        raise ValueError(f"Bodies.axis must be unit vectors or zero; got norms {norm.tolist()}")
    mass_np = z1 if mass is None else np.broadcast_to(np.asarray(mass, np.float64), (b,))
    if np.any((norm > 0) & (mass_np <= 0)):
        raise ValueError("Bodies.mass must be > 0 for a body with a force-controlled axis")
    m = jnp.asarray(mass_np, dtype)
    fr = np.zeros((b, d + 1)) if free is None else np.broadcast_to(np.asarray(free, bool), (b, d + 1)).astype(np.float64)
    inertia_np = z1 if inertia is None else np.broadcast_to(np.asarray(inertia, np.float64), (b,))
    _check_free(fr, mass_np, inertia_np, norm, vel, omega, vib_amp, orbit_radius, b)
    fv = np.zeros((b, d + 1)) if free_vel is None else np.broadcast_to(np.asarray(free_vel, np.float64), (b, d + 1)) * fr
    cables = no_cables(dtype) if cables is None else cables
    turn = np.tile([0.0, 0.0, 1.0], (b, 1)) if turn_axis is None else np.broadcast_to(
        np.asarray(turn_axis, np.float64), (b, 3))
    if not np.allclose(np.linalg.norm(turn, axis=1), 1.0):
        raise ValueError(f"Bodies.turn_axis must be unit vectors; got norms {np.linalg.norm(turn, axis=1).tolist()}")
    if d == 2 and turn_axis is not None and not np.allclose(turn, [0.0, 0.0, 1.0]):
        raise ValueError("Bodies.turn_axis: 2-D bodies turn about z; leave it out")
    if d == 3:
        unsupported = {"orbit_radius": orbit_radius, "orbit_omega": orbit_omega,
                       "free angle": None if free is None else fr[:, 3], "free_vel angle": None if free_vel is None else fv[:, 3]}
        unsupported = [k for k, v in unsupported.items() if v is not None and np.any(np.asarray(v) != 0)]
        if unsupported or cables.n:
            raise ValueError("make_bodies: 3-D bodies translate and turn at a prescribed omega about turn_axis; "
                             f"drop {unsupported + (['cables'] if cables.n else [])}")
    if cables.n and (int(np.min(cables.body)) < 0 or int(np.max(cables.body)) >= b):
        raise ValueError(f"Cables.body must be in [0, {b}) (the number of Bodies); got {np.asarray(cables.body).tolist()}")
    return Bodies(
        ref0=jnp.asarray(ref0, dtype), angle0=arr(angle0, z1), vel=arr(vel, z2), omega=arr(omega, z1),
        vib_amp=arr(vib_amp, z2), vib_freq=arr(vib_freq, z1), ramp_time=arr(ramp_time, z1),
        orbit_radius=arr(orbit_radius, z1), orbit_omega=arr(orbit_omega, z1), axis=jnp.asarray(ax, dtype), mass=m,
        load_times=jnp.asarray(lt, dtype), load_values=jnp.asarray(lv, dtype),
        servo_k=arr(servo_k, z1), servo_c=arr(servo_c, z1), servo_target=arr(servo_target, z1),
        s=jnp.zeros((b,), dtype), s_dot=jnp.zeros((b,), dtype), s_acc=jnp.zeros((b,), dtype),
        free=jnp.asarray(fr, dtype), turn_axis=jnp.asarray(turn, dtype), inertia=jnp.asarray(inertia_np, dtype), q=jnp.zeros((b, d + 1), dtype),
        q_dot=jnp.asarray(fv, dtype), q_acc=jnp.zeros((b, d + 1), dtype), cables=cables,
        ref=jnp.asarray(ref0, dtype), angle=arr(angle0, z1), v_ref=arr(vel, z2), spin=arr(omega, z1),
        force=jnp.zeros((b, d), dtype), torque=jnp.zeros((b,), dtype), power=jnp.zeros((b,), dtype),
    )


def _check_free(free, mass, inertia, axis_norm, vel, omega, vib_amp, orbit_radius, b) -> None:
    """Free DOFs need a mass (and an inertia), and no prescribed motion or axis may act on them."""
    def coords(v, shape):
        return np.zeros(shape) if v is None else np.broadcast_to(np.asarray(v, np.float64), shape)

    d = free.shape[1] - 1
    moving_x = (coords(vel, (b, d)) != 0) | (coords(vib_amp, (b, d)) != 0) | (coords(orbit_radius, (b,)) != 0)[:, None]
    for i in range(b):
        if not free[i].any():
            continue
        if mass[i] <= 0:
            per = " per m depth" if d == 2 else ""
            raise ValueError(f"Bodies.mass: free body {i} needs a mass > 0 [kg{per}]; got {mass[i]}")
        if free[i, d] and inertia[i] <= 0:
            raise ValueError(f"Bodies.inertia: body {i} has a free angle and needs an inertia > 0 [kg m^2]; got {inertia[i]}")
        if axis_norm[i] > 0 and free[i, :d].any():
            raise ValueError(f"Bodies: body {i} has both a force-controlled axis and a free translation; keep one")
        pinned = [n for n, f, m in zip("xyz", free[i, :d], moving_x[i]) if f and m]
        if free[i, d] and coords(omega, (b,))[i] != 0:
            pinned.append("angle")
        if pinned:
            raise ValueError(f"Bodies: body {i} has a prescribed motion (vel, vib_amp, orbit or omega) on its free "
                             f"coordinate(s) {pinned}; give a free coordinate's start velocity in free_vel instead")


def no_bodies(dtype=None, dim: int = 2) -> Bodies:
    return make_bodies(np.zeros((0, dim)), dtype=dtype)


def prescribed_pose(bodies: Bodies, t):
    """(ref (B, D), angle (B,)) of the prescribed part of the motion at time t [s]."""
    phase = 2 * jnp.pi * bodies.vib_freq * t
    ramp = bodies.ramp_time
    safe = jnp.where(ramp > 0, ramp, 1.0)
    tau = jnp.where(ramp > 0, jnp.where(t < ramp, 0.5 * t * t / safe, t - 0.5 * ramp), t)
    ref = bodies.ref0 + bodies.vel * tau[:, None] + bodies.vib_amp * jnp.sin(phase)[:, None]
    if bodies.dim == 2:  # an orbit in the plane (3-D bodies translate only)
        turn = bodies.orbit_omega * tau
        ref = ref + bodies.orbit_radius[:, None] * jnp.stack([jnp.cos(turn) - 1.0, jnp.sin(turn)], axis=1)
    return ref, bodies.angle0 + bodies.omega * tau


def pose_and_velocity(bodies: Bodies, t):
    """Full pose and rigid velocity at t: (ref, angle, v_ref (B, D), omega (B,))."""
    (ref, angle), (v_ref, w) = jax.jvp(lambda tt: prescribed_pose(bodies, tt), (t,), (jnp.ones_like(t),))
    d = bodies.dim
    ref = ref + bodies.s[:, None] * bodies.axis + bodies.q[:, :d]
    v_ref = v_ref + bodies.s_dot[:, None] * bodies.axis + bodies.q_dot[:, :d]
    return ref, angle + bodies.q[:, d], v_ref, w + bodies.q_dot[:, d]


def predict(bodies: Bodies, dt):
    """Advance the force-controlled and free DOFs by a Verlet position step (the accelerations
    of the last step) and predict their velocities: (bodies with s, q moved, (s_dot, q_dot)
    predicted). The velocities in ``bodies`` stay those of the last step for the corrector."""
    b = bodies
    pred = (b.s_dot + dt * b.s_acc, b.q_dot + dt * b.q_acc)
    b = b.replace(s=b.s + dt * b.s_dot + 0.5 * dt * dt * b.s_acc, q=b.q + dt * b.q_dot + 0.5 * dt * dt * b.q_acc)
    return b, pred


def rest_length(cables: Cables, t):
    """((C,) rest lengths [m], (C,) their rates [m/s]) of the cables' schedules at time t."""
    def lengths_at(tt):
        return jax.vmap(lambda times, lengths: jnp.interp(tt, times, lengths))(cables.times, cables.lengths)

    return jax.jvp(lengths_at, (t,), (jnp.ones_like(t),))


def cable_loads(bodies: Bodies, t):
    """(force (B, D) [N], torque (B,) [N m] about each reference point, tension (C,) [N]) of
    the cables at time t, from the bodies' current pose and rigid velocity."""
    c = bodies.cables
    dtype = bodies.ref.dtype
    if c.n == 0:
        return jnp.zeros((bodies.n, bodies.dim), dtype), jnp.zeros((bodies.n,), dtype), jnp.zeros((0,), dtype)
    bi = c.body
    arm = rotate((bodies.angle - bodies.angle0)[bi], c.point0 - bodies.ref0[bi])
    span = c.anchor - (bodies.ref[bi] + arm)
    v_point = bodies.v_ref[bi] + bodies.spin[bi][:, None] * jnp.stack([-arm[:, 1], arm[:, 0]], axis=1)
    dist = jnp.linalg.norm(span, axis=1)
    unit = span / jnp.where(dist > 0, dist, 1.0)[:, None]
    length, length_rate = rest_length(c, t)
    stretch = dist - length
    stretch_rate = -jnp.sum(unit * v_point, axis=1) - length_rate
    tension = jnp.where(stretch > 0, jnp.maximum(c.stiffness * stretch + c.damping * stretch_rate, 0.0), 0.0)
    pull = tension[:, None] * unit
    force = jax.ops.segment_sum(pull, bi, bodies.n)
    torque = jax.ops.segment_sum(arm[:, 0] * pull[:, 1] - arm[:, 1] * pull[:, 0], bi, bodies.n)
    return force, torque, tension


def applied_load(bodies: Bodies, t):
    """(B,) [N] the load schedule's force along each body's axis at time t."""
    idx = jnp.sum(bodies.load_times <= t, axis=1) - 1
    return jnp.take_along_axis(bodies.load_values, jnp.clip(idx, 0, None)[:, None], axis=1)[:, 0]


def turn_about(axis, angle, v):
    """v (..., 3) turned by ``angle`` [rad] (...) about the unit vectors ``axis`` (..., 3)
    (Rodrigues' formula)."""
    c, s = jnp.cos(angle)[..., None], jnp.sin(angle)[..., None]
    return v * c + jnp.cross(axis, v) * s + axis * jnp.sum(axis * v, axis=-1, keepdims=True) * (1.0 - c)


def rotate(angle, v):
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def place(walls, bodies: Bodies, t, velocities=None):
    """Move the bodies to time t and place their segments.

    Returns (walls with the geometry and rigid velocity field of every moving segment,
    bodies with ref, angle, v_ref, spin updated). velocities: optional (s_dot (B,), q_dot (B, 3))
    of the force-controlled and free DOFs for the velocity field (the integrator passes its
    predicted values, see :func:`predict`).
    """
    if bodies.n == 0:
        return walls, bodies
    b = bodies if velocities is None else bodies.replace(s_dot=velocities[0], q_dot=velocities[1])
    ref, angle, v_ref, w = pose_and_velocity(b, t)
    bodies = bodies.replace(ref=ref, angle=angle, v_ref=v_ref, spin=w)
    if walls.n == 0:
        return walls, bodies
    moving = walls.body >= 0
    if isinstance(walls, Planes):
        bi = jnp.maximum(walls.body, 0)
        k, turn, on = bodies.turn_axis[bi], (angle - bodies.angle0)[bi], moving[:, None]
        point = ref[bi] + turn_about(k, turn, walls.point0 - bodies.ref0[bi])
        return walls.replace(
            point=jnp.where(on, point, walls.point0),
            normal=jnp.where(on, turn_about(k, turn, walls.normal0), walls.normal0),
            edges=jnp.where(on[..., None], turn_about(k[:, None], turn[:, None], walls.edges0), walls.edges0),
            vel=jnp.where(on, v_ref[bi] + turn_about(k, turn, walls.surface), walls.surface),
            spin=jnp.where(on, w[bi][:, None] * k, 0.0),
            center=jnp.where(on, ref[bi], walls.point0),
        ), bodies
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
        return jnp.zeros((), bodies.ref.dtype)
    moving = walls.body >= 0
    bi = jnp.maximum(walls.body, 0)
    if isinstance(walls, Planes):
        shift = jnp.linalg.norm(bodies.ref - ref_build, axis=1)[bi]
        if walls.kind == "planes":  # infinite planes only translate
            return jnp.max(jnp.where(moving, shift, 0.0))
        ref = bodies.ref[bi]  # a triangle turns within the reach of its farthest vertex
        corners = walls.point[:, None] + jnp.concatenate([jnp.zeros_like(walls.edges[:, :1]), walls.edges], axis=1)
        reach = jnp.max(jnp.linalg.norm(corners - ref[:, None], axis=-1), axis=1)
        return jnp.max(jnp.where(moving, shift + jnp.abs(bodies.angle - angle_build)[bi] * reach, 0.0))
    ref = bodies.ref[bi]
    reach = jnp.maximum(jnp.linalg.norm(walls.a - ref, axis=1), jnp.linalg.norm(walls.b - ref, axis=1))
    arc = walls.bulge != 0  # an arc reaches at most |centre - ref| + R
    cx, cy, radius = segments.arc_center_radius(
        walls.a[:, 0], walls.a[:, 1], walls.b[:, 0], walls.b[:, 1], jnp.where(arc, walls.bulge, 1.0))
    arc_reach = jnp.hypot(cx - ref[:, 0], cy - ref[:, 1]) + radius
    reach = jnp.where(arc, jnp.maximum(reach, arc_reach), reach)
    moved = jnp.linalg.norm(bodies.ref - ref_build, axis=1)[bi] + jnp.abs(bodies.angle - angle_build)[bi] * reach
    return jnp.max(jnp.where(moving, moved, 0.0))


def body_loads(walls, bodies: Bodies, wall_force, wall_moment):
    """(force (B, D), torque (B,)): sums over each body's segments (or planes) of the
    particles' force and its moment about the body's reference point (the segments' velocity
    centre; 3-D: the moment's component along the body's turn axis)."""
    seg_body = jnp.where(walls.body >= 0, walls.body, bodies.n)
    force = jax.ops.segment_sum(wall_force, seg_body, bodies.n + 1)[: bodies.n]
    if isinstance(walls, Planes):  # the moment about ref, along the turn axis
        bi = jnp.maximum(walls.body, 0)
        about_ref = wall_moment + jnp.cross(walls.point - bodies.ref[bi], wall_force)
        moment = jax.ops.segment_sum(about_ref, seg_body, bodies.n + 1)[: bodies.n]
        return force, jnp.sum(moment * bodies.turn_axis, axis=1)
    torque = jax.ops.segment_sum(wall_moment, seg_body, bodies.n + 1)[: bodies.n]
    return force, torque
