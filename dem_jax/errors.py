"""Error flags raised inside a run and the host-side exception that decodes them.

Inside ``jit`` nothing raises: every step ORs bits into ``Diagnostics.flags`` and keeps the
largest value it needed for each fixed capacity. The host driver checks once per chunk and
raises :class:`SimulationError`, whose message names the capacity (or the setting) to change
and the value that would have sufficed.
"""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp
import numpy as np

from .struct import pytree_dataclass


class ErrorCode(enum.IntFlag):
    NEIGHBOR_OVERFLOW = 1  # a particle had more neighbours than max_neighbors
    WALL_OVERFLOW = 4  # more particle-wall pairs were near than max_wall_contacts
    SKIN_EXCEEDED = 8  # a particle moved more than skin/2 between two rebuilds
    NAN = 16  # a position, velocity or spin became NaN or inf
    ESCAPED = 32  # an active particle left the domain box
    NARROW_PHASE = 64  # a super-ellipse contact's normal search missed its tolerance
    BODY_ESCAPED = 128  # a free body's reference point (its centre of mass) left the domain box
    PAIR_OVERFLOW = 256  # more particle pairs were near than max_pairs (3-D)


CAPACITY_FIELDS = {
    ErrorCode.NEIGHBOR_OVERFLOW: "max_neighbors",
    ErrorCode.WALL_OVERFLOW: "max_wall_contacts",
    ErrorCode.PAIR_OVERFLOW: "max_pairs",
}


@pytree_dataclass
class Diagnostics:
    """Running error state carried through a run (all scalars, int32 unless noted).

    flags: OR of :class:`ErrorCode` bits.
    max_neighbors: the largest neighbour count any particle needed at any rebuild.
    max_wall_contacts: the largest number of particle-wall pairs within reach.
    max_pairs: the largest number of particle pairs within reach (3-D; 0 in 2-D).
    max_displacement: float [m], the largest distance a particle (or moving wall) travelled
      between two rebuilds, over the run so far.
    n_rebuilds: neighbour rebuilds done.
    """

    flags: jnp.ndarray
    max_neighbors: jnp.ndarray
    max_wall_contacts: jnp.ndarray
    max_displacement: jnp.ndarray
    n_rebuilds: jnp.ndarray
    max_pairs: jnp.ndarray

    @staticmethod
    def zeros(dtype=jnp.float32) -> "Diagnostics":
        z = jnp.zeros((), jnp.int32)
        return Diagnostics(z, z, z, jnp.zeros((), dtype), z, z)

    def merge(self, other: "Diagnostics") -> "Diagnostics":
        return Diagnostics(
            self.flags | other.flags,
            jnp.maximum(self.max_neighbors, other.max_neighbors),
            jnp.maximum(self.max_wall_contacts, other.max_wall_contacts),
            jnp.maximum(self.max_displacement, other.max_displacement),
            self.n_rebuilds + other.n_rebuilds,
            jnp.maximum(self.max_pairs, other.max_pairs),
        )


class SimulationError(RuntimeError):
    """Raised by the host driver when a chunk set an error flag.

    Attributes:
      code: the :class:`ErrorCode` bits that were set.
      needed: for capacity errors, a dict {config field: value that would have sufficed}.
      member: the ensemble member index, where the run was batched.
      state: the last good state (the start of the chunk that failed) where the driver kept
        one, else None: a run can be inspected, stepped or resumed from it.
    """

    def __init__(self, message, code, needed=None, member=None, state=None):
        super().__init__(message)
        self.code = ErrorCode(int(code))
        self.needed = needed or {}
        self.member = member
        self.state = state


def describe(diag, config, step_range=None) -> tuple[str, dict]:
    """Turn a (host, unbatched) Diagnostics into a message and the capacities needed."""
    flags = ErrorCode(int(np.asarray(diag.flags)))
    where = f" in steps {step_range[0]}..{step_range[1]}" if step_range else ""
    lines, needed = [], {}
    values = {
        ErrorCode.NEIGHBOR_OVERFLOW: int(diag.max_neighbors),
        ErrorCode.WALL_OVERFLOW: int(diag.max_wall_contacts),
        ErrorCode.PAIR_OVERFLOW: int(diag.max_pairs),
    }
    for bit, field in CAPACITY_FIELDS.items():
        if flags & bit:
            value = values[bit]
            needed[field] = value
            lines.append(
                f"{bit.name}: {field}={getattr(config, field)} but {value} were needed; "
                f"set SimConfig.{field} >= {value} (or run with grow=True)"
            )
    if flags & ErrorCode.SKIN_EXCEEDED:
        lines.append(
            f"SKIN_EXCEEDED: a particle moved {float(diag.max_displacement):.3g} m between "
            f"neighbour rebuilds, more than skin/2 = {config.skin / 2:.3g} m; contacts could be "
            "missed. Lower rebuild_every, raise skin, or lower dt."
        )
    if flags & ErrorCode.NAN:
        lines.append(
            "NAN: a position, velocity or spin became NaN or inf; the timestep is probably too "
            "large for the stiffness (see dem_jax.timestep.stable_timestep) or an input is bad."
        )
    if flags & ErrorCode.ESCAPED:
        lines.append(
            f"ESCAPED: an active particle left the domain box lo={config.domain_lo}, "
            f"hi={config.domain_hi}; enlarge the domain or close the geometry."
        )
    if flags & ErrorCode.NARROW_PHASE:
        lines.append(
            "NARROW_PHASE: the contact normal of a touching super-ellipse pair did not converge in "
            "dem_jax.particles.superellipse.NEWTON_STEPS steps (a contact force would be off); "
            "raise NEWTON_STEPS or START_DIRECTIONS, or lower dt (deep overlaps)."
        )
    if flags & ErrorCode.BODY_ESCAPED:
        lines.append(
            f"BODY_ESCAPED: a free body's centre of mass left the domain box lo={config.domain_lo}, "
            f"hi={config.domain_hi}: it was launched, buried or dropped; check its cables (rigging, "
            "stiffness, winch schedule), its mass and inertia, or enlarge the domain."
        )
    return "simulation error" + where + ":\n  " + "\n  ".join(lines), needed


# --- the host drivers' one policy for failed runs ------------------------------------------

CAPACITY_BITS = ErrorCode(sum(CAPACITY_FIELDS))


def merged_flags(flags) -> ErrorCode:
    """The OR of error flags of any shape (one run, or every member of an ensemble)."""
    return ErrorCode(int(np.bitwise_or.reduce(np.asarray(flags, np.int64).ravel(), initial=0)))


def worst(diag) -> Diagnostics:
    """One host Diagnostics from a batched one (leading member axes): each value the largest
    over the members, the flags OR-ed."""
    out = jax.tree_util.tree_map(lambda v: np.max(np.asarray(v)), diag)
    return out.replace(flags=np.int32(merged_flags(diag.flags)))


def grown_config(config, needed: dict):
    """``config`` with each capacity in ``needed`` ({field: value needed}) raised to 1.25 x the need."""
    changes = {}
    for field, value in needed.items():
        current = getattr(config, field) or 0
        changes[field] = max(int(np.ceil(value * 1.25)), current + 1)
    return config.replace(**changes)


def adapted_config(config, diag, skin: bool = False):
    """The config with which a run that ended with ``diag`` (one run's, or :func:`worst` of an
    ensemble's) can succeed, or None when nothing can be adapted.

    A capacity that overflowed grows to 1.25 x the need (an overflow drops contacts, which can
    set other flags as a consequence, so it is adapted first). With ``skin``, a skin breach
    halves ``rebuild_every`` (while it stays even and > 2). NaN and escapes are not adapted.
    """
    flags = merged_flags(diag.flags)
    if flags & CAPACITY_BITS:
        needed = describe(diag, config)[1]
        return grown_config(config, {k: v for k, v in needed.items() if k in CAPACITY_FIELDS.values()})
    if skin and flags & ErrorCode.SKIN_EXCEEDED and config.rebuild_every % 2 == 0 and config.rebuild_every > 2:
        return config.replace(rebuild_every=config.rebuild_every // 2)
    return None


def raise_failed(diag, config, context: str = "", step_range=None, last_state=None) -> None:
    """Raise :class:`SimulationError` for a run (or an ensemble: the failed members are named)
    whose ``diag`` set a flag; return quietly otherwise. ``last_state`` (the state before the
    failing steps) travels with the error as its ``state``."""
    flags = np.asarray(diag.flags)
    if not merged_flags(flags):
        return
    prefix = f"{context}: " if context else ""
    member = None
    if flags.ndim:
        bad = np.flatnonzero(flags.ravel())
        member = int(bad[0])
        one = jax.tree_util.tree_map(lambda v: np.asarray(v).ravel()[member], diag)
        message, needed = describe(one, config, step_range)
        prefix += f"ensemble members {bad.tolist()} failed; member {member}: "
    else:
        message, needed = describe(diag, config, step_range)
    raise SimulationError(prefix + message, merged_flags(flags), needed, member, last_state)
