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

from ..space import fold, near_pairs, safe_unit
from ..struct import pytree_dataclass, static
from ..walls.segments import closest_point, wall_pair_points


@pytree_dataclass
class Particles:
    """Per-particle arrays.

    pos: (N, 2) [m] centre positions.
    vel: (N, 2) [m/s] velocities.
    angle: (N,) [rad] orientation.
    omega: (N,) [rad/s] spin (counter-clockwise positive).
    radius: (N,) [m] the bounding radius the neighbour search uses (a disc's radius).
    mass: (N,) [kg] (per unit depth unless a depth was given at creation).
    inertia: (N,) [kg m^2] moment of inertia about the centre.
    material: (N,) int32 index into the material tables of ContactParams.
    active: (N,) bool; False marks a padding row.
    semi_axes: (N, 2) [m] semi-axes along the body x and y (a disc: (r, r)).
    sharpness: (N,) the super-ellipse exponent n (a disc or an ellipse: 2).
    shape: static, the representation whose pair geometry the force path uses: "disc"
      (every particle a disc) or "superellipse" (dem_jax.particles.superellipse; discs may
      be among them). Part of the treedef: choosing it recompiles.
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
    semi_axes: jnp.ndarray
    sharpness: jnp.ndarray
    shape: str = static(default="disc")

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
        semi_axes=jnp.asarray(np.stack([radius, radius], axis=1), dtype),
        sharpness=jnp.full((n,), 2.0, dtype),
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
    off_i, off_j: [m] tangential components (along t = (-n_y, n_x)) of the lever arms from
      each centre to its surface point; None where they vanish (discs). With them the normal
      force has a torque on i (off_i fn) and the spins add off_j omega_j - off_i omega_i to vn.
    converged: bool, the narrow phase met its tolerance (None where there is none: discs).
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
    off_i: jnp.ndarray = None
    off_j: jnp.ndarray = None
    converged: jnp.ndarray = None


def pair_geometry(pos, particles: Particles, j, mask, config) -> PairGeometry:
    """Geometry of the (N, K) neighbour slots: particle i (the row) against partner ``j``.

    Args:
      pos: (N, 2) [m] positions to use (a step's predicted positions).
      particles: the shape arrays (radius). j: (N, K) int32 clamped partner index.
      mask: (N, K) bool, a real slot. config: SimConfig (its periodic axes).
    """
    x, y = pos[:, 0], pos[:, 1]
    dx = fold(x[j] - x[:, None], 0, config)
    dy = fold(y[j] - y[:, None], 1, config)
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
    """Largest pair overlap / smaller radius over the active discs (host, numpy). The door
    check of an initial packing."""
    act = np.flatnonzero(np.asarray(particles.active))
    pos, r = np.asarray(particles.pos, np.float64)[act], np.asarray(particles.radius, np.float64)[act]
    i, j = near_pairs(pos, r)
    if i.size == 0:
        return 0.0
    d = np.linalg.norm(pos[i] - pos[j], axis=1)
    return float(np.max((r[i] + r[j] - d) / np.minimum(r[i], r[j])))


def wall_candidates(particles: Particles, walls, block: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """Host: (particle, segment) index arrays of the active particles whose bounding circle
    reaches a segment at its given position (blocks of ``block`` particles)."""
    act = np.flatnonzero(np.asarray(particles.active))
    if walls.n == 0 or act.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pos, r = np.asarray(particles.pos, np.float64), np.asarray(particles.radius, np.float64)
    a, b, bulge = (np.asarray(x, np.float64) for x in (walls.a, walls.b, walls.bulge))
    rows, cols = [], []
    for start in range(0, act.size, block):
        i = act[start:start + block]
        px, py = pos[i, None, 0], pos[i, None, 1]
        qx, qy, _ = closest_point(px, py, a[None, :, 0], a[None, :, 1], b[None, :, 0], b[None, :, 1], bulge[None], xp=np)
        ii, ss = np.nonzero(np.hypot(np.asarray(qx) - px, np.asarray(qy) - py) < r[i, None])
        rows.append(i[ii])
        cols.append(ss)
    return np.concatenate(rows), np.concatenate(cols)


def max_initial_wall_overlap(particles: Particles, walls) -> tuple[float, int, int]:
    """(largest disc-wall overlap / radius, its particle, its segment) over the active discs and
    every segment at its given position (host); (0, -1, -1) without walls or overlaps. The door
    check of an initial packing against the walls."""
    i, seg = wall_candidates(particles, walls)
    if i.size == 0:
        return 0.0, -1, -1
    pos, r = np.asarray(particles.pos, np.float64), np.asarray(particles.radius, np.float64)
    a, b, bulge = (np.asarray(x, np.float64)[seg] for x in (walls.a, walls.b, walls.bulge))
    qx, qy, _ = closest_point(pos[i, 0], pos[i, 1], a[:, 0], a[:, 1], b[:, 0], b[:, 1], bulge, xp=np)
    frac = (r[i] - np.hypot(np.asarray(qx) - pos[i, 0], np.asarray(qy) - pos[i, 1])) / r[i]
    k = int(np.argmax(frac))
    return float(frac[k]), int(i[k]), int(seg[k])
