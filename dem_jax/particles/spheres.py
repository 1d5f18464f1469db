"""Spheres in 3-D: the particle representation and its pair geometry.

Like :mod:`dem_jax.particles.discs` this is the seam between the shape and the 3-D force path
(:mod:`dem_jax.forces3d`): for a batch of candidate pairs it gives the unit normal, the
overlap, the lever arms, the effective radius and the contact point; nothing else derives an
overlap. A sphere of radius r and density rho has ``m = 4/3 pi r^3 rho`` and ``I = 2/5 m r^2``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..space import minimum_image, near_pairs
from ..struct import pytree_dataclass, static
from ..walls.planes import closest_point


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
    """Contact geometry of a batch of pairs ((P,) particle pairs or (Mw,) wall slots), seen
    from particle i.

    n: (..., 3) unit normal from i towards its partner.
    overlap: [m] r_i + r_j - |x_j - x_i| (a wall: r_i - distance), > 0 in contact.
    touching: bool, a real slot with overlap > 0.
    arm_i, arm_j: [m] distances from each centre to the contact point along n (r_i, r_j; a
      wall: arm_j = 0). The surface velocity of i there is v_i + omega_i x (arm_i n).
    r_eff: [m] r_i r_j / (r_i + r_j) (a wall: r_i).
    c: (..., 3) [m] contact point.
    carrier: (Mw,) int32, wall slots only: the triangle that carries a shadowed slot's contact
      (the slot takes its tangential spring, so that the spring passes on with the contact), -1
      for a slot that is not shadowed; None for particle slots.
    """

    n: jnp.ndarray
    overlap: jnp.ndarray
    touching: jnp.ndarray
    arm_i: jnp.ndarray
    arm_j: jnp.ndarray
    r_eff: jnp.ndarray
    c: jnp.ndarray
    carrier: jnp.ndarray = None


def safe_unit3(d, mask):
    """(u, |d|): unit vectors along d (..., 3) where ``mask`` and |d| > 0; elsewhere (1, 0, 0)
    and 0. The double ``where`` keeps derivatives finite at d = 0."""
    d2 = jnp.sum(d * d, axis=-1)
    ok = mask & (d2 > 0)
    length = jnp.sqrt(jnp.where(ok, d2, 1.0))
    e0 = jnp.asarray([1.0, 0.0, 0.0], d.dtype)
    return jnp.where(ok[..., None], d / length[..., None], e0), jnp.where(ok, length, 0.0)


def displacement(pos_i, pos_j, config):
    """pos_j - pos_i (..., 3) [m], folded to the minimum image along the periodic axes."""
    return minimum_image(pos_j - pos_i, config)


def pair_geometry(pos, particles: Spheres, i, j, mask, config) -> SphereGeometry:
    """Geometry of a batch of sphere pairs (the pair list): sphere ``i`` against ``j``.

    pos: (N, 3) [m] positions to use; i, j: (P,) int32 clamped indices; mask: (P,) bool, a real
    pair; config: SimConfig (its periodic axes).
    """
    d = displacement(pos[i], pos[j], config)
    n, dist = safe_unit3(d, mask)
    r = particles.radius
    ri, rj = r[i], r[j]
    overlap = ri + rj - dist
    share = (ri / (ri + rj))[:, None]
    return SphereGeometry(n=n, overlap=overlap, touching=mask & (overlap > 0), arm_i=ri, arm_j=rj,
                          r_eff=ri * rj / (ri + rj), c=pos[i] + share * d)


def wall_geometry(pos, particles: Spheres, planes, pid, sid, shadowed: bool = False):
    """Geometry of the (Mw,) sphere-wall slots (pid, sid): (p, s, live, SphereGeometry) with
    clamped particle and wall indices and ``live`` = a real slot whose contact is not shadowed.

    A plane: the normal points from the sphere into the plane (minus the plane's normal), the
    overlap is r minus the centre's signed height, the contact point the centre's projection.
    A triangle: the closest point q of the triangle (:func:`dem_jax.walls.planes.closest_point`)
    is the contact point, the normal points from the centre to q and the overlap is r - |x - q|.
    A contact at a triangle's edge or vertex is shadowed when a triangle that shares a vertex
    of that edge, or that vertex, is closer to the centre, or as close (within TIE_ULPS
    round-offs) and reached on a lower feature (a face before an edge, an edge before a vertex)
    or on the same feature with a lower index: so a sphere on a flat mesh feels one face, one
    on a ridge one edge, and one in a valley both faces. (A mesh folded so sharply that a sphere
    touches a face and, apart from it, an edge of a triangle that shares only a vertex with
    that face would lose the edge contact.) The shadowed slots' geometry is a
    placeholder unless ``shadowed``: then every real slot has its true overlap.
    """
    n_p, n_s = particles.n, planes.n
    real = (pid < n_p) & (sid < n_s)
    p, s = jnp.minimum(pid, n_p - 1), jnp.minimum(sid, n_s - 1)
    x = pos[p]
    r = particles.radius[p]
    if planes.kind == "planes":  # no triangle: the signed height, no shadowing
        normal = planes.normal[s]
        height = jnp.sum((x - planes.point[s]) * normal, axis=-1)
        overlap = r - height
        g = SphereGeometry(n=-normal, overlap=overlap, touching=real & (overlap > 0), arm_i=r, arm_j=jnp.zeros_like(r),
                           r_eff=r, c=x - height[:, None] * normal, carrier=jnp.full(s.shape, -1, jnp.int32))
        return p, s, real, g
    q, feature, dist = closest_point(x, planes.point[s], planes.normal[s], planes.bounded[s], planes.edges[s])
    carrier = jnp.where(real & planes.bounded[s], _carrier(x, r, s, q, feature, dist, planes), -1)
    live = real & (carrier < 0)
    n_tri, _ = safe_unit3(q - x, (real if shadowed else live) & planes.bounded[s])
    n = jnp.where(planes.bounded[s][:, None], n_tri, -planes.normal[s])
    overlap = r - dist
    g = SphereGeometry(n=n, overlap=overlap, touching=live & (overlap > 0), arm_i=r, arm_j=jnp.zeros_like(r),
                       r_eff=r, c=q, carrier=carrier)
    return p, s, live, g


def hand_over_history(pid, sid, carrier, history, n_walls: int, passes: int = 2):
    """The wall slots' springs (Mw, 3) with each shadowed slot given the spring of the slot of
    its carrier (the same particle and the triangle that carries the contact), so that a
    contact moving onto a neighbouring triangle keeps its spring. The slot list is in ascending
    order of pid * (S + 1) + sid (dem_jax.neighbors.build_wall_list); ``passes`` follows chains
    of carriers that far."""
    width = n_walls + 1
    key = pid * width + sid
    target = pid * width + jnp.maximum(carrier, 0)
    at = jnp.clip(jnp.searchsorted(key, target), 0, key.shape[0] - 1)
    found = (carrier >= 0) & (key[at] == target)
    for _ in range(passes):
        history = jnp.where(found[:, None], history[at], history)
    return history


TIE_ULPS = 32  # distances to two triangles within this many round-offs of |x| + r are a tie


def _rank(feature):
    """0 for a face, 1 for an edge, 2 for a vertex."""
    return jnp.where(feature == 0, 0, jnp.where(feature <= 3, 1, 2))


def _carrier(x, r, s, q, feature, dist, planes):
    """(Mw,) int32: the triangle that shares a vertex of ``feature`` of triangle ``s`` and
    represents the contact at its closest point ``q`` (of those that beat it, see
    :func:`wall_geometry`, the one whose own closest point is nearest q), or -1."""
    fan = planes.fan[s]  # (Mw, 3, V)
    pick = lambda k: jnp.take_along_axis(fan, k[:, None, None], axis=1)[:, 0]  # noqa: E731
    edge = jnp.clip(feature - 1, 0, 2)  # edge k joins vertices k and k + 1
    vertex = jnp.clip(feature - 4, 0, 2)
    on_edge = jnp.concatenate([pick(edge), pick((edge + 1) % 3)], axis=1)
    at_vertex = jnp.pad(pick(vertex), ((0, 0), (0, fan.shape[2])), constant_values=-1)
    others = jnp.where((feature >= 4)[:, None], at_vertex, jnp.where((feature >= 1)[:, None], on_edge, -1))
    o = jnp.maximum(others, 0)
    q_o, f_o, d_o = closest_point(x[:, None], planes.point[o], planes.normal[o], planes.bounded[o], planes.edges[o])
    scale = jnp.max(jnp.abs(x), axis=-1) + r
    tol = (TIE_ULPS * jnp.finfo(x.dtype).eps * scale)[:, None]
    d = dist[:, None]
    rank, rank_o = _rank(feature)[:, None], _rank(f_o)
    first = (rank_o < rank) | ((rank_o == rank) & (others < s[:, None]))
    beats = (others >= 0) & ((d_o < d - tol) | ((d_o <= d + tol) & first))
    best = jnp.argmin(jnp.where(beats, jnp.sum((q_o - q[:, None]) ** 2, axis=-1), jnp.inf), axis=1)
    return jnp.where(jnp.any(beats, axis=1), jnp.take_along_axis(others, best[:, None], axis=1)[:, 0], -1)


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
    """(N, S) [m] the distance of each sphere's centre from each wall (host, numpy): signed for
    a plane (negative behind it), to the closest point for a triangle."""
    pos = np.asarray(particles.pos, np.float64)
    wall = {k: np.asarray(getattr(planes, k), np.float64) for k in ("point", "normal", "edges")}
    return closest_point(pos[:, None, :], wall["point"][None], wall["normal"][None], np.asarray(planes.bounded)[None],
                         wall["edges"][None], xp=np)[2]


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
