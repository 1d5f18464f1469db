"""Ensembles as one program: many particle sets run by one ``vmap``, sharded over devices.

An ensemble is a SimState whose every leaf has a leading member axis (M, ...). Members may
have different particle counts: :func:`pad` adds inactive rows (masked everywhere) so that
all share one N, and :func:`stack` gives them one set of contact capacities. The run is
``jit(vmap(rollout))`` with ``rebuild="fixed"`` (a batch-wide rebuild schedule; an adaptive
``lax.cond`` would turn into a rebuild every step under vmap). With several devices the member
axis is sharded across them (``jax.sharding``: a 1-D Mesh and NamedSharding(P("members"))):
the same program, M / D members per device. On a CPU, :func:`use_cpu_cores` (called first
thing) makes each core a device: XLA:CPU spreads one program over cores poorly, and members
on separate devices run side by side. Multi-host: call ``jax.distributed.initialize()``
first; ``jax.devices()`` then spans every host.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from typing import Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np

from .compile_options import jit_forward
from .errors import adapted_config, raise_failed, worst
from .particles import Particles
from .simulate import resize, rollout
from .state import SimConfig, SimState


def pad(particles: Particles, n: int, park=(0.0, 0.0)) -> Particles:
    """``particles`` with inactive rows appended up to ``n`` (parked at ``park`` [m], the shape,
    radius and mass copied from the first row so that nothing divides by zero)."""
    extra = n - particles.n
    if extra < 0:
        raise ValueError(f"pad: the particles already have {particles.n} > n={n} rows")
    if extra == 0:
        return particles

    def grow(name, value):
        v = jnp.asarray(value)
        if name == "active":
            fill = jnp.zeros((extra,), bool)
        elif name == "pos":
            fill = jnp.broadcast_to(jnp.asarray(park, v.dtype), (extra, 2))
        elif name in ("radius", "mass", "inertia", "material", "semi_axes", "sharpness"):
            fill = jnp.broadcast_to(v[:1], (extra,) + v.shape[1:])
        else:
            fill = jnp.zeros((extra,) + v.shape[1:], v.dtype)
        return jnp.concatenate([v, fill])

    fields = [f.name for f in dataclasses.fields(particles) if not f.metadata.get("static")]
    return particles.replace(**{k: grow(k, getattr(particles, k)) for k in fields})


def stack_members(trees):
    """Stack pytrees of one structure (particle sets, states) along a new leading member axis."""
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *trees)


def stack(states, config: SimConfig):
    """Stack single SimStates (same N, walls and bodies shapes) into one ensemble state with
    the capacities of ``config`` (raised to what any member needs). Returns (state, config)."""
    states = list(states)
    if not states:
        raise ValueError("stack: give at least one state")
    ns = {s.particles.n for s in states}
    if len(ns) > 1:
        raise ValueError(f"stack: members have different particle counts {sorted(ns)}; pad them to one N first")
    if config.rebuild != "fixed":
        raise ValueError('stack: an ensemble runs with SimConfig.rebuild="fixed" (a batch-wide rebuild schedule)')
    resized = [resize(s, config) for s in states]
    grown = adapted_config(config, worst(stack_members([s.diag for s in resized])))
    if grown is not None:
        config = grown
        resized = [resize(s, config) for s in states]
    return stack_members(resized), config


def use_cpu_cores(n: Optional[int] = None) -> int:
    """Make each of ``n`` CPU cores (default: the cores this process may run on) a JAX CPU
    device, so that ensembles shard their members over them. Call it before JAX runs its first
    operation; afterwards, or where ``XLA_FLAGS`` already sets the host device count, it
    changes nothing. Returns the number of CPU devices in effect (or that will be)."""
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return len(jax.devices("cpu"))
    n = int(n or len(os.sched_getaffinity(0)))
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # the backends have started: too late to change
        return len(jax.devices("cpu"))
    return n


def dividing_devices(n_members: int, devices=None) -> list:
    """The first d of ``devices`` (default all) with d the largest count that divides
    ``n_members``: the devices an ensemble of that size can be sharded over evenly."""
    devices = list(jax.devices() if devices is None else devices)
    d = max(k for k in range(1, len(devices) + 1) if n_members % k == 0)
    return devices[:d]


def member_sharding(n_members: int, devices=None):
    """NamedSharding of a leading member axis over ``devices`` (default all), or None when
    there is one device or the members do not divide evenly (then it runs unsharded)."""
    devices = list(jax.devices() if devices is None else devices)
    if len(devices) < 2:
        return None
    if n_members % len(devices):
        raise ValueError(f"run_ensemble: {n_members} members do not divide over {len(devices)} devices; "
                         "pad the ensemble to a multiple or pass devices=")
    mesh = jax.sharding.Mesh(np.asarray(devices), ("members",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("members"))


@functools.lru_cache(maxsize=32)
def _compiled(config: SimConfig, n_steps: int, observe, record_every, batched_params: bool):
    """jit(vmap(rollout)), cached: a second call with the same settings does not recompile."""
    def one(state, p):
        return rollout(state, p, config, n_steps, observe=observe, record_every=record_every)

    return jit_forward(jax.vmap(one, in_axes=(0, 0 if batched_params else None)))


def run_ensemble(states: SimState, params, config: SimConfig, n_steps: int, observe: Optional[Callable] = None,
                 record_every: Optional[int] = None, batched_params: bool = False, devices=None, check: bool = True):
    """Run every member of an ensemble state ``n_steps`` in one vmapped, jitted program.

    Args:
      states: an ensemble from :func:`stack` (leading member axis M).
      params: shared ContactParams, or with ``batched_params`` one per member (leading axis M).
      devices: shard the member axis over these (default: all devices; one device: no sharding).
      check: raise SimulationError naming the failed members (by index) if any member set an
        error flag; with check=False the per-member flags are returned for the caller.
    Returns (final states, records with leading axes (M, R, ...), flags (M,) int).
    """
    if config.rebuild != "fixed":
        raise ValueError('run_ensemble: use SimConfig.rebuild="fixed" (a batch-wide rebuild schedule)')
    m = jax.tree_util.tree_leaves(states)[0].shape[0]
    sharding = member_sharding(m, devices)
    if sharding is not None:
        states = jax.device_put(states, sharding)
        if batched_params:
            params = jax.device_put(params, sharding)

    final, records = _compiled(config, n_steps, observe, record_every, batched_params)(states, params)
    if check:
        raise_failed(final.diag, config)
    return final, records, np.asarray(final.diag.flags)
