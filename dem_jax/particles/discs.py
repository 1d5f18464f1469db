"""Discs: the particle representation and its pair geometry.

The pair geometry is the seam between a particle shape and the force path
(:mod:`dem_jax.forces`): for a batch of candidate pairs it gives the unit normal, the overlap,
the lever arms, the effective radius and the contact point. Nothing else derives an overlap.

Masses are per unit depth (see :mod:`dem_jax.state`): a disc of radius r and density rho has
``m = rho pi r^2 depth`` and ``I = m r^2 / 2``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..geometry import closest_point, wall_pair_points
from ..space import minimum_image_dx, safe_unit
from ..struct import pytree_dataclass


@pytree_dataclass
class Particles:
    """Per-particle arrays.

    pos: (N, 2) [m] centre positions.
    vel: (N, 2) [m/s] velocities.
    angle: (N,) [rad] orientation.
    omega: (N,) [rad/s] spin (counter-clockwise positive).
    radius: (N,) [m] the disc radius (also the bounding radius the neighbour search uses).
    mass: (N,) [kg] (per unit depth unless a depth was given at creation).
    inertia: (N,) [kg m^2] moment of inertia about the centre.
    material: (N,) int32 index into the material tables of ContactParams.
    active: (N,) bool; False marks a padding row.
    """

    pos: jnp.ndarray
    vel: jnp.ndarray
    angle: jnp.ndarray
    omega: jnp.ndarray
    radius: jnp.ndarray
    mass: jnp.ndarray
    inertia: jnp.ndarray
    material: jnp.ndarray
    active: jnp.ndarray

    @property
    def n(self) -> int:
        return self.pos.shape[0]


def make_discs(
    pos,
    radius,
    density: float = 2500.0,
    vel=None,
    omega=None,
    material=None,
    active=None,
    depth: float = 1.0,
    dtype=None,
) -> Particles:
    """Build a :class:`Particles` of uniform-density discs.

    Args:
      pos: (N, 2) [m]. radius: (N,) or scalar [m]. density: scalar or (N,) [kg/m^3].
      vel: (N, 2) [m/s], default zero. omega: (N,) [rad/s], default zero.
      material: (N,) int, default 0. active: (N,) bool, default all True.
      depth: [m] out-of-plane thickness used for the mass (default 1 m: per unit depth).
      dtype: float dtype; default float64 if x64 is enabled else float32.
    """
    dtype = dtype or jnp.zeros(()).dtype
    pos = np.asarray(pos, dtype=np.float64)
    n = pos.shape[0]
    radius = np.broadcast_to(np.asarray(radius, np.float64), (n,))
    density = np.broadcast_to(np.asarray(density, np.float64), (n,))
    mass = density * np.pi * radius**2 * depth
    return Particles(
        pos=jnp.asarray(pos, dtype),
        vel=jnp.asarray(np.zeros((n, 2)) if vel is None else vel, dtype),
        angle=jnp.zeros((n,), dtype),
        omega=jnp.asarray(np.zeros(n) if omega is None else omega, dtype),
        radius=jnp.asarray(radius, dtype),
        mass=jnp.asarray(mass, dtype),
        inertia=jnp.asarray(0.5 * mass * radius**2, dtype),
        material=jnp.asarray(np.zeros(n) if material is None else material, jnp.int32),
        active=jnp.asarray(np.ones(n, bool) if active is None else active, bool),
    )


@pytree_dataclass
class PairGeometry:
    """Contact geometry of a batch of pairs (every field has the batch's shape: (N, K) for the
    particle slots, (Mw,) for the particle-wall slots). Seen from particle i:

    nx, ny: unit normal from i towards its partner.
    overlap: [m] r_i + r_j - |x_j - x_i| (a wall: r_i - distance), > 0 in contact.
    touching: bool, a real (live) slot with overlap > 0.
    arm_i, arm_j: [m] lever arms of the tangential force about each centre; the spin's part
      of the tangential surface velocity is omega_i arm_i + omega_j arm_j (a wall: arm_j = 0).
      For the (N, K) slots of discs arm_i is (N, 1): one arm per row, which the reduction
      factors out of the row's sum.
    r_eff: [m] effective radius r_i r_j / (r_i + r_j) (a wall: r_i).
    cx, cy: [m] contact point (the point of the wall for a wall pair).
    """

    nx: jnp.ndarray
    ny: jnp.ndarray
    overlap: jnp.ndarray
    touching: jnp.ndarray
    arm_i: jnp.ndarray
    arm_j: jnp.ndarray
    r_eff: jnp.ndarray
    cx: jnp.ndarray
    cy: jnp.ndarray


def pair_geometry(pos, particles: Particles, j, mask, config) -> PairGeometry:
    """Geometry of the (N, K) neighbour slots: particle i (the row) against partner ``j``.

    Args:
      pos: (N, 2) [m] positions to use (a step's predicted positions).
      particles: the shape arrays (radius). j: (N, K) int32 clamped partner index.
      mask: (N, K) bool, a real slot. config: SimConfig (periodic x).
    """
    x, y = pos[:, 0], pos[:, 1]
    dx = minimum_image_dx(x[j] - x[:, None], config)
    dy = y[j] - y[:, None]
    nx, ny, d = safe_unit(dx, dy, mask)
    r = particles.radius
    ri, rj = r[:, None], r[j]
    overlap = ri + rj - d
    share = ri / (ri + rj)  # the contact point divides the centres so
    return PairGeometry(
        nx=nx, ny=ny, overlap=overlap, touching=mask & (overlap > 0),
        arm_i=ri, arm_j=rj, r_eff=ri * rj / (ri + rj),
        cx=x[:, None] + share * dx, cy=y[:, None] + share * dy,
    )


def wall_geometry(pos, particles: Particles, walls, pid, sid, shadowed: bool = False):
    """Geometry of the (Mw,) particle-wall slots (pid, sid).

    Returns (p, seg, live, PairGeometry): clamped particle and segment indices, ``live`` = a
    real slot whose contact is not handed to a joined segment. The geometry of the other slots
    is a placeholder (overlap = r), unless ``shadowed``: then every real slot, live or
    shadowed, has its true overlap, and ``overlap > 0`` tells whether the disc reaches the
    segment at all.
    """
    p, seg, px, py, qx, qy, live = wall_pair_points(pos, walls, pid, sid)  # a joint counts once
    nx, ny, d = safe_unit(qx - px, qy - py, (sid < walls.n) if shadowed else live)
    r = particles.radius[p]
    overlap = r - d
    zero = jnp.zeros_like(r)
    g = PairGeometry(nx=nx, ny=ny, overlap=overlap, touching=live & (overlap > 0),
                     arm_i=r, arm_j=zero, r_eff=r, cx=qx, cy=qy)
    return p, seg, live, g


def max_initial_overlap(particles: Particles) -> float:
    """Largest pair overlap / smaller radius over the active discs (host, numpy; O(N) through
    a cell grid). The door check of an initial packing."""
    act = np.asarray(particles.active)
    pos, r = np.asarray(particles.pos, np.float64)[act], np.asarray(particles.radius, np.float64)[act]
    if len(r) < 2:
        return 0.0
    cell = 2 * r.max()
    keys = np.floor((pos - pos.min(0)) / cell).astype(np.int64)
    buckets: dict = {}
    for i, k in enumerate(map(tuple, keys)):
        buckets.setdefault(k, []).append(i)
    worst = 0.0
    for (cx, cy), members in buckets.items():
        a = np.array(members)
        near = [buckets.get((cx + dx, cy + dy), []) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
        b = np.array([j for group in near for j in group])
        d = np.linalg.norm(pos[a, None] - pos[None, b], axis=2)
        ov = (r[a, None] + r[None, b] - d) / np.minimum(r[a, None], r[None, b])
        ov[a[:, None] == b[None, :]] = 0
        worst = max(worst, float(ov.max()))
    return worst


def max_initial_wall_overlap(particles: Particles, walls, block: int = 4096) -> tuple[float, int, int]:
    """(largest disc-wall overlap / radius, its particle, its segment) over the active discs and
    every segment at its given position (host; blocks of ``block`` particles). (0, -1, -1)
    without walls or overlaps. The door check of an initial packing against the walls."""
    act = np.flatnonzero(np.asarray(particles.active))
    if walls.n == 0 or act.size == 0:
        return 0.0, -1, -1
    pos, r = np.asarray(particles.pos, np.float64), np.asarray(particles.radius, np.float64)
    a, b, bulge = (np.asarray(x, np.float64) for x in (walls.a, walls.b, walls.bulge))
    worst = (0.0, -1, -1)
    for start in range(0, act.size, block):
        i = act[start:start + block]
        px, py = pos[i, None, 0], pos[i, None, 1]
        qx, qy, _ = closest_point(px, py, a[None, :, 0], a[None, :, 1], b[None, :, 0], b[None, :, 1], bulge[None])
        frac = (r[i, None] - np.hypot(np.asarray(qx) - px, np.asarray(qy) - py)) / r[i, None]
        k = np.unravel_index(np.argmax(frac), frac.shape)
        if frac[k] > worst[0]:
            worst = (float(frac[k]), int(i[k[0]]), int(k[1]))
    return worst
