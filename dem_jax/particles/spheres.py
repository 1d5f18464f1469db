"""Spheres in 3-D: the particle representation and its pair geometry.

Like :mod:`dem_jax.particles.discs` this is the seam between the shape and the 3-D force path
(:mod:`dem_jax.forces3d`): for a batch of candidate pairs it gives the unit normal, the
overlap, the lever arms, the effective radius and the contact point; nothing else derives an
overlap. A sphere of radius r and density rho has ``m = 4/3 pi r^3 rho`` and ``I = 2/5 m r^2``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..space import minimum_image_dx, near_pairs
from ..struct import pytree_dataclass, static


@pytree_dataclass
class Spheres:
    """Per-particle arrays of N spheres.

    pos: (N, 3) [m] centres. vel: (N, 3) [m/s]. omega: (N, 3) [rad/s] angular velocity.
    radius: (N,) [m]. mass: (N,) [kg]. inertia: (N,) [kg m^2] about any axis through the centre.
    material: (N,) int32 index into the contact model's material tables.
    active: (N,) bool; False marks a padding row.
    shape: static, "sphere" (the representation the force path dispatches on).
    """

    pos: jnp.ndarray
    vel: jnp.ndarray
    omega: jnp.ndarray
    radius: jnp.ndarray
    mass: jnp.ndarray
    inertia: jnp.ndarray
    material: jnp.ndarray
    active: jnp.ndarray
    shape: str = static(default="sphere")

    @property
    def n(self) -> int:
        return self.pos.shape[0]


def make_spheres(pos, radius, density: float = 2500.0, vel=None, omega=None, material=None, active=None,
                 dtype=None) -> Spheres:
    """Build :class:`Spheres` of uniform density.

    Args:
      pos: (N, 3) [m]. radius: (N,) or scalar [m]. density: scalar or (N,) [kg/m^3].
      vel: (N, 3) [m/s], default zero. omega: (N, 3) [rad/s], default zero.
      material: (N,) int, default 0. active: (N,) bool, default all True.
      dtype: float dtype; default float64 if x64 is enabled else float32.
    """
    dtype = dtype or jnp.zeros(()).dtype
    pos = np.asarray(pos, np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"make_spheres: pos must have shape (N, 3); got {pos.shape}")
    n = pos.shape[0]
    radius = np.broadcast_to(np.asarray(radius, np.float64), (n,))
    density = np.broadcast_to(np.asarray(density, np.float64), (n,))
    mass = density * 4.0 / 3.0 * np.pi * radius**3
    zeros = np.zeros((n, 3))
    return Spheres(
        pos=jnp.asarray(pos, dtype),
        vel=jnp.asarray(zeros if vel is None else vel, dtype),
        omega=jnp.asarray(zeros if omega is None else omega, dtype),
        radius=jnp.asarray(radius, dtype),
        mass=jnp.asarray(mass, dtype),
        inertia=jnp.asarray(0.4 * mass * radius**2, dtype),
        material=jnp.asarray(np.zeros(n) if material is None else material, jnp.int32),
        active=jnp.asarray(np.ones(n, bool) if active is None else active, bool),
    )


@pytree_dataclass
class SphereGeometry:
    """Contact geometry of a batch of pairs ((N, K) particle slots or (Mw,) wall slots), seen
    from particle i.

    n: (..., 3) unit normal from i towards its partner.
    overlap: [m] r_i + r_j - |x_j - x_i| (a wall: r_i - distance), > 0 in contact.
    touching: bool, a real slot with overlap > 0.
    arm_i, arm_j: [m] distances from each centre to the contact point along n (r_i, r_j; a
      wall: arm_j = 0). For the (N, K) slots arm_i is (N, 1): one arm per row. The surface velocity of i there is v_i + omega_i x (arm_i n).
    r_eff: [m] r_i r_j / (r_i + r_j) (a wall: r_i).
    c: (..., 3) [m] contact point.
    """

    n: jnp.ndarray
    overlap: jnp.ndarray
    touching: jnp.ndarray
    arm_i: jnp.ndarray
    arm_j: jnp.ndarray
    r_eff: jnp.ndarray
    c: jnp.ndarray


def safe_unit3(d, mask):
    """(u, |d|): unit vectors along d (..., 3) where ``mask`` and |d| > 0; elsewhere (1, 0, 0)
    and 0. The double ``where`` keeps derivatives finite at d = 0."""
    d2 = jnp.sum(d * d, axis=-1)
    ok = mask & (d2 > 0)
    length = jnp.sqrt(jnp.where(ok, d2, 1.0))
    e0 = jnp.asarray([1.0, 0.0, 0.0], d.dtype)
    return jnp.where(ok[..., None], d / length[..., None], e0), jnp.where(ok, length, 0.0)


def displacement(pos_i, pos_j, config):
    """pos_j - pos_i (..., 3) [m], x folded to the minimum image in a periodic domain."""
    d = pos_j - pos_i
    if not config.periodic_x:
        return d
    return d.at[..., 0].set(minimum_image_dx(d[..., 0], config))


def pair_geometry(pos, particles: Spheres, j, mask, config) -> SphereGeometry:
    """Geometry of the (N, K) neighbour slots: sphere i (the row) against partner ``j``.

    pos: (N, 3) [m] positions to use; j: (N, K) int32 clamped partner index; mask: (N, K)
    bool, a real slot; config: SimConfig (periodic x).
    """
    d = displacement(pos[:, None, :], pos[j], config)
    n, dist = safe_unit3(d, mask)
    r = particles.radius
    ri, rj = r[:, None], r[j]
    overlap = ri + rj - dist
    share = (ri / (ri + rj))[..., None]
    return SphereGeometry(n=n, overlap=overlap, touching=mask & (overlap > 0), arm_i=ri, arm_j=rj,
                          r_eff=ri * rj / (ri + rj), c=pos[:, None, :] + share * d)


def wall_geometry(pos, particles: Spheres, planes, pid, sid, shadowed: bool = False):
    """Geometry of the (Mw,) sphere-plane slots (pid, sid): (p, s, live, SphereGeometry) with
    clamped particle and plane indices and ``live`` = a real slot (planes have no joints:
    ``shadowed`` changes nothing). The normal points from the
    sphere into the plane (minus the plane's normal); the contact point is the sphere's
    centre projected onto the plane."""
    n_p, n_s = particles.n, planes.n
    live = (pid < n_p) & (sid < n_s)
    p, s = jnp.minimum(pid, n_p - 1), jnp.minimum(sid, n_s - 1)
    x = pos[p]
    normal = planes.normal[s]
    height = jnp.sum((x - planes.point[s]) * normal, axis=-1)  # signed distance of the centre
    r = particles.radius[p]
    overlap = r - height
    g = SphereGeometry(n=-normal, overlap=overlap, touching=live & (overlap > 0), arm_i=r, arm_j=jnp.zeros_like(r),
                       r_eff=r, c=x - height[:, None] * normal)
    return p, s, live, g


def max_initial_overlap(particles: Spheres) -> float:
    """Largest pair overlap / smaller radius over the active spheres (host, numpy)."""
    act = np.flatnonzero(np.asarray(particles.active))
    pos, r = np.asarray(particles.pos, np.float64)[act], np.asarray(particles.radius, np.float64)[act]
    i, j = near_pairs(pos, r)
    if i.size == 0:
        return 0.0
    d = np.linalg.norm(pos[i] - pos[j], axis=1)
    return float(np.max((r[i] + r[j] - d) / np.minimum(r[i], r[j])))


def plane_heights(particles: Spheres, planes) -> np.ndarray:
    """(N, S) [m] signed distance of each sphere's centre from each plane (host, numpy)."""
    pos = np.asarray(particles.pos, np.float64)
    point, normal = np.asarray(planes.point, np.float64), np.asarray(planes.normal, np.float64)
    return np.einsum("nsd,sd->ns", pos[:, None, :] - point[None], normal)


def max_initial_wall_overlap(particles: Spheres, planes) -> tuple[float, int, int]:
    """(largest sphere-plane overlap / radius, its sphere, its plane) over the active spheres
    (host); (0, -1, -1) without planes or overlaps. A centre behind a plane counts as an
    overlap of more than the radius."""
    act = np.asarray(particles.active)
    if planes.n == 0 or not act.any():
        return 0.0, -1, -1
    r = np.asarray(particles.radius, np.float64)
    frac = np.where(act[:, None], (r[:, None] - plane_heights(particles, planes)) / r[:, None], -np.inf)
    i, s = np.unravel_index(int(np.argmax(frac)), frac.shape)
    worst = float(frac[i, s])
    return (worst, int(i), int(s)) if worst > 0 else (0.0, -1, -1)
