"""Runs: a pure scan-based ``rollout`` and a chunked host driver ``run``.

``rollout`` is jittable and differentiable (grad / jvp / vmap) end to end. Two rebuild
policies (``SimConfig.rebuild``): "adaptive" checks before every step whether the next step
could carry a particle past skin/2 and rebuilds under a ``lax.cond`` only then; "fixed"
rebuilds at every step number divisible by ``rebuild_every`` (a nested scan without cond, for
``vmap``). Both decide from the state alone, so a run split into chunks (at multiples of
``rebuild_every`` for "fixed") is the same run.

``run`` is the host driver: it validates the inputs, runs jitted chunks, checks the error
flags once per chunk, raises :class:`~dem_jax.errors.SimulationError` (or, with ``grow=True``,
enlarges the overflowing capacity and replays the chunk), shows progress, and returns the
final state plus the recorded observables as numpy arrays.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np

from . import forces, forces3d, integrate, integrate3d
from .compile_options import jit_forward
from .contact import get_model
from .errors import CAPACITY_BITS, Diagnostics, adapted_config, merged_flags, raise_failed
from .integrate import update_bodies
from .neighbors import rebuild
from .particles import Particles
from .space import squared_displacement
from .state import SimConfig, SimState, Walls, empty_contacts
from .validate import validate_all
from .walls.bodies import Bodies, no_bodies, place, wall_displacement_bound


def is_3d(particles) -> bool:
    """True for the 3-D engine's particles (spheres)."""
    return particles.shape == "sphere"


def verlet_step(state: SimState, params, config: SimConfig) -> SimState:
    """One step of the engine the state's particles belong to (2-D or 3-D)."""
    if is_3d(state.particles):
        return integrate3d.step(state, params, config)
    return integrate.step(state, params, config)


@functools.partial(jax.jit, static_argnames=("config",))
def init_state(particles: Particles, walls: Walls, params, config: SimConfig, bodies: Optional[Bodies] = None) -> SimState:
    """Build the contact slots and the initial forces (springs start at zero). Jitted (one
    program per config and shapes; called under a trace it is traced with it). 2-D: Particles
    and Walls (segments); 3-D: Spheres and Planes (and bodies that move them)."""
    bodies = no_bodies(particles.pos.dtype, particles.pos.shape[1]) if bodies is None else bodies
    t0 = jnp.zeros((), particles.pos.dtype)
    walls, bodies = place(walls, bodies, t0)
    model = get_model(config.contact_model)
    contacts = empty_contacts(particles.n, config.max_neighbors, config.max_wall_contacts, walls.n, particles.pos, bodies.n,
                              model.history_shape_for(config.dim), config.pair_capacity(particles.n))
    contacts, diag = rebuild(particles, walls, contacts, config, bodies)
    compute_forces = forces3d.compute_forces if is_3d(particles) else forces.compute_forces
    force, torque, _, wall_force, wall_moment, _ = compute_forces(
        particles.pos, particles.vel, particles.omega, particles, walls, contacts, params, config, 0.0
    )
    if bodies.n:
        bodies = update_bodies(bodies, walls, wall_force, wall_moment, params, t0, (bodies.s_dot, bodies.q_dot), 0.0)
    return SimState(
        particles=particles,
        contacts=contacts,
        walls=walls,
        bodies=bodies,
        force=force,
        torque=torque,
        wall_force=wall_force,
        wall_moment=wall_moment,
        step=jnp.zeros((), jnp.int32),
        diag=Diagnostics.zeros(particles.pos.dtype).merge(diag),
    )


def rebuild_state(state: SimState, config: SimConfig) -> SimState:
    contacts, diag = rebuild(state.particles, state.walls, state.contacts, config, state.bodies)
    merged = state.diag.merge(diag).replace(max_displacement=state.diag.max_displacement)
    return state.replace(contacts=contacts, diag=merged)


def needs_rebuild(state: SimState, config: SimConfig):
    """True when the next step could carry a particle past skin/2 from its last-build position.

    The margin is two steps of travel at the current fastest speed.
    """
    p, ref = state.particles, state.contacts.ref_pos
    d2 = squared_displacement(p.pos, ref, config)
    disp2 = jnp.max(jnp.where(p.active, d2, 0.0))
    speed2 = jnp.max(jnp.where(p.active, jnp.sum(p.vel**2, axis=1), 0.0))
    particles_far = jnp.sqrt(disp2) + 2.0 * config.dt * jnp.sqrt(speed2) > 0.5 * config.skin
    b, w = state.bodies, state.walls
    if b.n == 0 or w.n == 0:
        return particles_far
    c = state.contacts
    moved = wall_displacement_bound(w, b, c.body_ref, c.body_angle)
    ahead = wall_displacement_bound(w, b, b.ref - 2.0 * config.dt * b.v_ref, b.angle - 2.0 * config.dt * b.spin)
    return particles_far | (moved + ahead > 0.5 * config.skin)


def _adaptive_step(state, params, config):
    state = jax.lax.cond(needs_rebuild(state, config), lambda s: rebuild_state(s, config), lambda s: s, state)
    return verlet_step(state, params, config)


def _steps(state, params, config, n, keep=None):
    """n steps; with ``keep`` (see :func:`forget`) the derivatives forget before each step.

    Each step is rematerialised (``jax.checkpoint``): reverse mode keeps only the step's
    input state and recomputes the step's intermediates when it transposes it (they are
    ~10x the state; docs/performance.md); forward and jvp runs are unaffected.
    """
    step = _adaptive_step if config.rebuild == "adaptive" else verlet_step
    step = jax.checkpoint(step, static_argnums=(2,), prevent_cse=False)  # inside a scan: no CSE to prevent
    restore = _unchanging(state, config)

    def body(s, _):
        return step(restore(forget(s, keep)), params, config), None

    return jax.lax.scan(body, state, None, length=n)[0]


def _unchanging(state, config):
    """``restore(s)``: s with the fields that no step between two rebuilds changes taken from
    ``state``: the particles' radius, mass, inertia, material (and ``active`` without an
    outflow), the walls when no body moves them, and with rebuild="fixed" the slot lists and
    the rebuild's reference poses.

    Read from the scan's closure instead of its carry, reverse mode keeps them once instead of
    once a step (they are ~35 % of the state at K = 8) and spends no per-step work on them;
    values are unchanged.
    """
    p, c = state.particles, state.contacts
    names = ("radius", "mass", "inertia", "material", "semi_axes", "sharpness")
    fixed_p = {k: getattr(p, k) for k in names if hasattr(p, k)}
    if config.outflow is None:
        fixed_p["active"] = p.active
    fixed_c = {}
    if config.rebuild == "fixed":
        fixed_c = dict(nbr_idx=c.nbr_idx, pair_i=c.pair_i, pair_j=c.pair_j, wall_pid=c.wall_pid, wall_sid=c.wall_sid,
                       ref_pos=c.ref_pos, body_ref=c.body_ref, body_angle=c.body_angle)
    fixed = dict(walls=state.walls) if state.bodies.n == 0 else {}

    def restore(s):
        return s.replace(particles=s.particles.replace(**fixed_p), contacts=s.contacts.replace(**fixed_c), **fixed)

    return restore


def forget(state, keep):
    """The same state (its value is ``s``) whose derivative with respect to everything before this
    point is scaled by ``keep``: ``stop_gradient(s) + keep * (s - stop_gradient(s))``.

    Applied every few steps it gives derivatives a finite memory: the sensitivity of an
    outcome to a parameter then collects the parameter's effect over the last ~memory
    steps only, which bounds the exponential growth of tangents in a chaotic run (a
    truncated, bias-for-variance estimator; see :func:`rollout`'s ``gradient_memory``).
    ``keep=None`` returns the state as it is (exact derivatives).
    """
    if keep is None:
        return state

    def one(x):
        if not jnp.issubdtype(x.dtype, jnp.inexact):
            return x
        x0 = jax.lax.stop_gradient(x)
        return x0 + keep * (x - x0)

    return jax.tree_util.tree_map(one, state)


def _keep(steps: int, memory):
    """The factor by which derivatives decay over ``steps`` steps with an e-folding memory."""
    return None if memory is None else math.exp(-steps / float(memory))


def _scan_units(unit, state, n_units: int, checkpoint: bool, unit_steps: int):
    """Apply ``unit(s) -> (s, y)`` n_units times; stack the y. A unit is ``unit_steps`` steps.

    Reverse mode keeps the input state of every step (:func:`_steps`). With ``checkpoint``,
    the units are scanned in groups under ``jax.checkpoint``: the forward pass keeps only each
    group's input state, and the backward pass recomputes one group at a time, keeping its
    steps' states. With g units a group that is n_units / g + g * unit_steps states; g near
    sqrt(n_units / unit_steps) makes it ~2 sqrt(T) states: memory grows like sqrt(T), for
    one extra forward pass.
    """
    if not checkpoint:
        return jax.lax.scan(lambda s, _: unit(s), state, None, length=n_units)
    per_group = _divisor_near(n_units, math.sqrt(n_units / unit_steps))
    groups = n_units // per_group

    @jax.checkpoint
    def group(s):
        return jax.lax.scan(lambda c, _: unit(c), s, None, length=per_group)

    state, ys = jax.lax.scan(lambda s, _: group(s), state, None, length=groups)
    return state, jax.tree_util.tree_map(lambda a: a.reshape((n_units,) + a.shape[2:]), ys)


def rollout(
    state: SimState,
    params,
    config: SimConfig,
    n_steps: int,
    observe: Optional[Callable] = None,
    record_every: Optional[int] = None,
    checkpoint: bool = False,
    gradient_memory: Optional[float] = None,
):
    """Advance ``n_steps``. Pure and jittable.

    With rebuild="fixed" n_steps must be a multiple of ``config.rebuild_every``.

    Args:
      observe: ``observe(state, params) -> pytree`` recorded every ``record_every`` steps
        (which must divide n_steps and, with rebuild="fixed", divide or be a multiple of
        ``rebuild_every``). Default record_every: 1 (adaptive) or rebuild_every (fixed).
      checkpoint: ``jax.checkpoint`` over groups of steps so that reverse-mode memory grows
        like sqrt(T) (see :func:`_scan_units`), for one extra forward pass; forward results
        are identical. Without it reverse mode keeps every step's state (~0.13 MB a step
        at N = 1000, float64).
      gradient_memory: [steps] None (default): exact derivatives of the whole run. A number
        tau: derivatives (jvp, grad) forget the state's dependence on the parameters with an
        e-folding time of tau steps (see :func:`forget`), applied before every step
        (rebuild="adaptive") or every rebuild block (rebuild="fixed"), so that tangents
        cannot grow for long between two forgettings; forward values are unchanged. For
        chaotic runs, where exact tangents grow exponentially with the horizon; it is
        biased: check it against finite differences of an ensemble average
        (experiments/shear_gradient.py and experiments/tumbler_mixing.py do).
    Returns:
      (final state, records) with records stacked along a leading axis of
      n_steps // record_every (None without ``observe``).
    """
    obs = observe if observe is not None else (lambda s, p: None)
    if gradient_memory is not None and not float(gradient_memory) > 0:
        raise ValueError(f"gradient_memory={gradient_memory!r} must be a positive number of steps (or None: exact)")
    if config.rebuild == "adaptive":
        m = int(record_every or 1) if observe is not None else _divisor_near_sqrt(n_steps)
        if n_steps % m:
            raise ValueError(f"n_steps={n_steps} must be a multiple of record_every={m}")

        keep = _keep(1, gradient_memory)

        def unit(s):
            s = _steps(s, params, config, m, keep)
            return s, obs(s, params)

        return _scan_units(unit, state, n_steps // m, checkpoint, m)

    ns = config.rebuild_every
    if n_steps % ns:
        raise ValueError(f"n_steps={n_steps} must be a multiple of SimConfig.rebuild_every={ns}")
    m = int(record_every or ns) if observe is not None else ns
    if n_steps % m:
        raise ValueError(f"n_steps={n_steps} must be a multiple of record_every={m}")

    keep = _keep(ns, gradient_memory)

    def block(s):
        return _steps(rebuild_state(forget(s, keep), config), params, config, ns)

    if m % ns == 0:  # a record every few rebuild blocks
        def unit(s):
            s = jax.lax.scan(lambda c, _: (block(c), None), s, None, length=m // ns)[0]
            return s, obs(s, params)

        return _scan_units(unit, state, n_steps // m, checkpoint, m)
    if ns % m == 0:  # several records inside each rebuild block
        def unit(s):
            s = rebuild_state(forget(s, keep), config)

            def sub(c, _):
                c = _steps(c, params, config, m)
                return c, obs(c, params)

            return jax.lax.scan(sub, s, None, length=ns // m)

        state, rec = _scan_units(unit, state, n_steps // ns, checkpoint, ns)
        return state, jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:]), rec)
    raise ValueError(f"record_every={m} must divide or be a multiple of SimConfig.rebuild_every={ns}")


def _divisor_near(n: int, target: float) -> int:
    """The divisor of n closest to ``target`` (in ratio); at least 1."""
    divisors = [d for d in range(1, n + 1) if n % d == 0]
    return min(divisors, key=lambda d: abs(math.log(d / max(target, 1.0))))


def _divisor_near_sqrt(n: int) -> int:
    """The divisor of n closest to sqrt(n) from below (record segments of ~sqrt(T) steps)."""
    best = 1
    for d in range(1, int(math.isqrt(n)) + 1):
        if n % d == 0:
            best = d
    return best


@functools.lru_cache(maxsize=64)
def _compiled_chunk(config: SimConfig, n_steps: int, observe, record_every):
    def chunk(state, params):
        return rollout(state, params, config, n_steps, observe, record_every)

    return jit_forward(chunk)


@functools.lru_cache(maxsize=64)
def _compiled_rebuild(config: SimConfig):
    return jax.jit(lambda p, w, c, b: rebuild(p, w, c, config, b))


def resize(state: SimState, config: SimConfig) -> SimState:
    """Re-allocate the contact slots of ``state`` to the capacities of ``config``.

    A rebuild into slot arrays of the new sizes; the tangential history of every persisting
    pair is matched by partner id (history matching works across widths). If the new
    capacities are too small, the returned state carries the overflow flags.
    """
    contacts, diag = _compiled_rebuild(config)(state.particles, state.walls, state.contacts, state.bodies)
    return state.replace(contacts=contacts, diag=state.diag.merge(diag).replace(flags=diag.flags))


def _shapes_match(state: SimState, config: SimConfig) -> bool:
    c = state.contacts
    return (c.nbr_idx.shape[1] == config.max_neighbors and c.wall_xi.shape[0] == config.max_wall_contacts
            and c.pair_i.shape[0] == config.pair_capacity(c.nbr_idx.shape[0]))


@dataclasses.dataclass
class RunResult:
    """What ``run`` returns.

    state: the final SimState. records: the observables (numpy, leading axis = records).
    config: the config the run ended with (larger capacities if it grew).
    times: (R,) [s] time of each record. wall_time: [s] host wall-clock of the run.
    """

    state: SimState
    records: object
    config: SimConfig
    times: np.ndarray
    wall_time: float


def run(
    particles_or_state,
    params,
    config: SimConfig,
    n_steps: int,
    walls: Optional[Walls] = None,
    bodies: Optional[Bodies] = None,
    observe: Optional[Callable] = None,
    record_every: Optional[int] = None,
    chunk_steps: Optional[int] = None,
    grow: bool = False,
    progress: bool = False,
    allow_large_dt: bool = False,
    max_overlap: float = 0.05,
    callback: Optional[Callable] = None,
) -> RunResult:
    """Run a simulation from Particles (+ Walls) or from a SimState, on the host.

    Args:
      particles_or_state: Particles (then ``walls`` and ``bodies`` may be given) or a SimState
        to continue.
      n_steps: steps to run; a multiple of record_every (and, with rebuild="fixed", of rebuild_every).
      observe, record_every: see :func:`rollout`. Pass a module-level function, not a fresh
        lambda, so that repeated calls reuse the compiled program.
      chunk_steps: steps per jitted chunk between host checks (default: about 20 chunks,
        rounded to whole records and rebuilds).
      grow: on a capacity overflow, enlarge the capacity and replay the chunk instead of
        raising. The returned ``config`` has the capacities used.
      progress: show a tqdm progress bar.
      callback: ``callback(state)`` on the host after every chunk (and once before the first),
        for example a :class:`dem_jax.io.trajectory.TrajectoryWriter`'s ``append``; set
        ``chunk_steps`` to its interval.
    Raises:
      ValueError for bad inputs (naming the field), SimulationError for an in-run failure.
    """
    t0 = time.perf_counter()
    if isinstance(particles_or_state, SimState):
        state = particles_or_state
        validate_all(state.particles, state.walls, params, config, allow_large_dt, max_overlap=float("inf"))
        if not _shapes_match(state, config):  # e.g. a state from a run that grew
            state = resize(state, config)
            state, config = _check_init(state, config, grow)
    else:
        state, config = start_state(particles_or_state, params, config, walls, bodies, grow, allow_large_dt, max_overlap)

    unit = math.lcm(config.step_unit, int(record_every or config.step_unit))
    if n_steps % unit:
        raise ValueError(f"n_steps={n_steps} must be a multiple of {unit} (rebuild_every and record_every)")
    if int(state.step) % config.step_unit:
        raise ValueError(f"the state is at step {int(state.step)}, not a multiple of rebuild_every={config.rebuild_every}")
    if chunk_steps is None:
        chunk_steps = unit * max(1, (n_steps // unit) // 20)
    chunk_steps = max(unit, (min(chunk_steps, n_steps) // unit) * unit)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_steps, unit="step", desc="simulate", leave=False)
    records, done = [], 0
    if callback is not None:
        callback(state)
    try:
        while done < n_steps:
            n = min(chunk_steps, n_steps - done)
            start_step = int(state.step)
            new_state, rec = _compiled_chunk(config, n, observe, record_every)(state, params)
            flags = merged_flags(new_state.diag.flags)
            if flags:
                # A capacity overflow drops contacts, which can set other flags as a
                # consequence (skin, NaN): grow and replay; a flag that persists then raises.
                if grow and flags & CAPACITY_BITS:
                    config = adapted_config(config, new_state.diag)
                    state = resize(state, config)
                    continue
                raise_failed(new_state.diag, config, escaped_bodies(new_state, config), (start_step, start_step + n), state)
            state = new_state
            if callback is not None:
                callback(state)
            if rec is not None:
                records.append(jax.tree_util.tree_map(np.asarray, rec))
            done += n
            if bar is not None:
                bar.update(n)
    finally:
        if bar is not None:
            bar.close()
    out, times = None, np.zeros(0)
    if records:
        out = jax.tree_util.tree_map(lambda *a: np.concatenate(a, axis=0), *records)
        n_rec = jax.tree_util.tree_leaves(out)[0].shape[0]
        m = int(record_every or config.step_unit)
        times = config.dt * (int(state.step) - m * np.arange(n_rec)[::-1])
    return RunResult(state=state, records=out, config=config, times=times, wall_time=time.perf_counter() - t0)


def start_state(particles: Particles, params, config: SimConfig, walls: Optional[Walls] = None,
                bodies: Optional[Bodies] = None, grow: bool = False, allow_large_dt: bool = False,
                max_overlap: float = 0.05) -> tuple[SimState, SimConfig]:
    """The checked initial state of a run (the door checks of :func:`run`, then the first
    neighbour build, capacities grown to fit when ``grow``): (state, config)."""
    from .state import no_walls
    from .walls.planes import no_planes

    if walls is None:
        walls = (no_planes if is_3d(particles) else no_walls)(particles.pos.dtype)
    bodies = no_bodies(particles.pos.dtype, particles.pos.shape[1]) if bodies is None else bodies
    validate_all(particles, walls, params, config, allow_large_dt, max_overlap, bodies)
    state = init_state(particles, walls, params, config, bodies)
    return _check_init(state, config, grow)


def escaped_bodies(state: SimState, config: SimConfig) -> str:
    """Names the free bodies whose centre of mass is outside the domain ('' when none)."""
    b = state.bodies
    if b.n == 0:
        return ""
    ref = np.asarray(b.ref, np.float64)
    out = np.any(np.asarray(b.free) > 0, axis=1) & np.any((ref < config.domain_lo) | (ref > config.domain_hi), axis=1)
    return "; ".join(f"free body {i} at {ref[i].round(4).tolist()} left the domain" for i in np.flatnonzero(out))


def _check_init(state, config, grow):
    """Capacity flags from the very first build: grow or raise before any step."""
    while merged_flags(state.diag.flags):
        if not grow:
            raise_failed(state.diag, config, step_range=(0, 0))
        config = adapted_config(config, state.diag)
        state = resize(state, config)
    return state, config
