"""State pytrees and the static configuration.

Units are SI. In 2-D, discs of radius r and density rho carry mass ``rho * pi * r**2 * depth``
(kg; with the default depth of 1 m this is kg per metre of depth) and moment of inertia
``m r**2 / 2``; forces are N (per metre of depth), stiffnesses N/m. In 3-D the particles are
spheres (:mod:`dem_jax.particles.spheres`) and the walls planes (:mod:`dem_jax.walls.planes`); the same
state and config hold them, with 3-vectors.

Shapes: N particles, K neighbour slots per particle, S wall segments, Mw particle-wall
pair slots in total. Padding rows (``active == False``) are masked everywhere and never interact.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

import jax.numpy as jnp
import numpy as np

from .errors import Diagnostics
from .particles import Particles
from .space import near_pairs
from .struct import pytree_dataclass
from .walls import segments
from .walls.bodies import Bodies
from .walls.planes import Planes


@pytree_dataclass
class Walls:
    """Wall segments from a to b: straight lines and circular arcs (dem_jax.walls.segments).

    A segment with ``body >= 0`` moves rigidly with that body (dem_jax.walls.bodies): every step its
    geometry is placed from ``a0, b0`` (the end points at t = 0) by the body's pose, and its
    velocity field becomes the body's. A segment with ``body == -1`` is fixed; its ``vel`` and
    ``omega`` are then the *surface* velocity the contact law sees (a conveyor belt, a floor
    sliding along itself, a spinning drum shell).

    a, b: (S, 2) [m] end points in the world frame, now.
    a0, b0: (S, 2) [m] end points at t = 0.
    body: (S,) int32 body index, -1 for a fixed segment.
    vel: (S, 2) [m/s] translational surface velocity of the segment.
    omega: (S,) [rad/s] angular surface velocity of the segment about ``center``.
    center: (S, 2) [m] centre of rotation; the wall velocity at a point q is
      ``vel + omega x (q - center)``.
    material: (S,) int32 wall-material index into ContactParams.mu_wall / eps_wall.
    bulge: (S,) tan(included angle / 4) of an arc swept counter-clockwise from a to b
      (negative: clockwise; 0: a straight line). Invariant under the body's rigid motion.
    joint: (S, 2) int32 segment sharing end a (column 0) / end b (column 1), -1 for a free
      end; joint_end: (S, 2) int32 which end of that segment it is (1: a, 2: b). Set by
      :func:`make_walls` / :func:`join_walls` from coinciding end points of one body.
    """

    a: jnp.ndarray
    b: jnp.ndarray
    vel: jnp.ndarray
    omega: jnp.ndarray
    center: jnp.ndarray
    material: jnp.ndarray
    a0: jnp.ndarray
    b0: jnp.ndarray
    body: jnp.ndarray
    bulge: jnp.ndarray
    joint: jnp.ndarray
    joint_end: jnp.ndarray

    @property
    def n(self) -> int:
        return self.a.shape[0]


def make_walls(a, b, material=None, vel=None, omega=None, center=None, body=None, bulge=None, dtype=None) -> Walls:
    """Build :class:`Walls` from end points a, b: (S, 2) [m] at t = 0.

    ``body`` (S,) int attaches segments to moving bodies (default -1: fixed); ``bulge`` (S,)
    makes arcs (default 0: straight). ``center`` defaults to the midpoint of a line and the
    centre of an arc (so a surface ``omega`` spins an arc about its own centre). Segments of
    one body whose end points coincide are joined (see dem_jax.walls.segments.joint_shadowed).
    """
    dtype = dtype or jnp.zeros(()).dtype
    a = np.asarray(a, np.float64).reshape(-1, 2)
    b = np.asarray(b, np.float64).reshape(-1, 2)
    s = a.shape[0]
    body = np.broadcast_to(-1 if body is None else np.asarray(body), (s,)).astype(np.int32)
    bulge = np.broadcast_to(0.0 if bulge is None else np.asarray(bulge, np.float64), (s,))
    joint, joint_end, a, b = segments.find_joints(a, b, body)
    if center is None:
        center = 0.5 * (a + b)
        arc = bulge != 0
        if np.any(arc):
            cx, cy, _ = segments.arc_center_radius(a[arc, 0], a[arc, 1], b[arc, 0], b[arc, 1], bulge[arc])
            center[arc] = np.stack([np.asarray(cx), np.asarray(cy)], axis=1)
    return Walls(
        a=jnp.asarray(a, dtype),
        b=jnp.asarray(b, dtype),
        vel=jnp.asarray(np.zeros((s, 2)) if vel is None else vel, dtype),
        omega=jnp.asarray(np.zeros(s) if omega is None else omega, dtype),
        center=jnp.asarray(center, dtype),
        material=jnp.asarray(np.broadcast_to(0 if material is None else material, (s,)), jnp.int32),
        a0=jnp.asarray(a, dtype),
        b0=jnp.asarray(b, dtype),
        body=jnp.asarray(body, jnp.int32),
        bulge=jnp.asarray(bulge, dtype),
        joint=jnp.asarray(joint, jnp.int32),
        joint_end=jnp.asarray(joint_end, jnp.int32),
    )


def join_walls(*groups: Walls) -> Walls:
    """Concatenate wall groups (at t = 0, before a run) into one Walls; the joints are found
    again over all of them, so a polyline split over groups is joined too."""
    cat = Walls(*[jnp.concatenate([getattr(g, f.name) for g in groups]) for f in dataclasses.fields(Walls)])
    if cat.n == 0:
        return cat
    joint, joint_end, a, b = segments.find_joints(cat.a0, cat.b0, np.asarray(cat.body))
    dtype = cat.a.dtype
    a, b = jnp.asarray(a, dtype), jnp.asarray(b, dtype)
    return cat.replace(a=a, b=b, a0=a, b0=b, joint=jnp.asarray(joint, jnp.int32), joint_end=jnp.asarray(joint_end, jnp.int32))


def box_walls(lo, hi, material=0, open_top=False, body=-1, dtype=None) -> Walls:
    """Four (or three, with ``open_top``) segments bounding the rectangle lo..hi [m]."""
    (x0, y0), (x1, y1) = lo, hi
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    a = [corners[i] for i in range(4)]
    b = [corners[(i + 1) % 4] for i in range(4)]
    if open_top:
        del a[2], b[2]
    return make_walls(a, b, material=np.full(len(a), material), body=body, dtype=dtype)


def no_walls(dtype=None) -> Walls:
    return make_walls(np.zeros((0, 2)), np.zeros((0, 2)), dtype=dtype)


@pytree_dataclass
class Contacts:
    """Fixed-capacity contact slots with tangential spring history.

    nbr_idx: (N, K) int32 partner index, N for an empty slot.
    nbr_xi: (N, K, *H) the contact model's history of each slot (H = its ``history_shape``;
      for "linear" (N, K) [m], the tangential spring elongation along the contact tangent
      t = (-n_y, n_x), n pointing from the row particle to its partner; the same value sits in
      both rows of a pair).
    wall_pid: (Mw,) int32 particle of each particle-wall pair slot, N for an empty slot.
    wall_sid: (Mw,) int32 segment of each pair slot, S for an empty slot.
    wall_xi: (Mw, *H) the history of each pair slot.
    pair_i, pair_j: (P,) int32, 3-D only (P = 0 in 2-D): the particle pairs i < j of the slots,
      each pair once, in ascending order of i; N for an empty entry. The 3-D force path works
      on this list, so that each pair is computed once rather than from both rows.
    pair_xi: (P, *H) the history of each pair, seen from pair_i (3-D: ``nbr_xi`` is (N, 0, *H)).
    ref_pos: (N, 2) [m] positions at the last rebuild (for the skin check).
    body_ref: (B, D) [m] and body_angle: (B,) [rad] body poses at the last rebuild (moving
      walls count toward the skin check too).
    """

    nbr_idx: jnp.ndarray
    nbr_xi: jnp.ndarray
    wall_pid: jnp.ndarray
    wall_sid: jnp.ndarray
    wall_xi: jnp.ndarray
    pair_i: jnp.ndarray
    pair_j: jnp.ndarray
    pair_xi: jnp.ndarray
    ref_pos: jnp.ndarray
    body_ref: jnp.ndarray
    body_angle: jnp.ndarray


@pytree_dataclass
class SimState:
    """Everything that evolves during a run.

    force: (N, 2) [N] and torque: (N,) [N m] of the last force evaluation (velocity Verlet
      needs them at the start of the next step).
    wall_force: (S, 2) [N] total force the particles exert on each segment, last step.
    wall_moment: (S,) [N m] moment of that force about each segment's ``center``.
    step: () int32 number of steps taken. time = step * dt.
    diag: running :class:`Diagnostics`.
    bodies: the moving boundary objects (dem_jax.walls.bodies.Bodies; B may be 0).
    """

    particles: Particles
    contacts: Contacts
    walls: Walls
    bodies: "Bodies"
    force: jnp.ndarray
    torque: jnp.ndarray
    wall_force: jnp.ndarray
    wall_moment: jnp.ndarray
    step: jnp.ndarray
    diag: Diagnostics


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Static configuration: everything that decides shapes or the compiled program.

    Changing a field recompiles (on purpose); changing parameter values never does.

    dt: [s] timestep.
    domain_lo, domain_hi: (x, y) [m] (3-D: (x, y, z)) the box the cell grid covers; an
      active particle outside it sets ESCAPED.
    cell_size: [m] grid spacing, >= 2 * max radius + skin.
    skin: [m] neighbour-list margin; a particle may move skin/2 between rebuilds.
    rebuild: "adaptive" (default): before each step, rebuild when some particle has moved so
      far since the last build that the next step could take it past skin/2 (a ``lax.cond``:
      rebuilds only as often as motion needs). "fixed": rebuild every ``rebuild_every`` steps
      (a nested scan with no cond: use it under ``vmap``, where a cond would turn into a
      rebuild every step). Either way a particle past skin/2 sets SKIN_EXCEEDED.
    rebuild_every: steps between neighbour rebuilds with rebuild="fixed".
    max_neighbors: K, neighbour slots per particle.
    max_wall_contacts: Mw, particle-wall pairs (within r + skin) over all particles.
    max_pairs: P, 3-D only: particle pairs (within r_i + r_j + skin) over all particles, each
      pair counted once; None: N K / 2, which never overflows (make_config sizes it to the bed).
    periodic_x, periodic_y, periodic_z: the domain is periodic along that axis (period
      domain_hi - domain_lo there; periodic_z only in 3-D, periodic_y not with outflow_y). A
      periodic axis needs at least 3 cells across; its cells are widened so that a whole
      number of them spans the period.
    outflow_y: [m] or None. An open bottom: an active particle whose centre drops below this
      height leaves the run (it turns inactive, at rest, parked two cells below the domain, so
      its contacts end at once); the mass turned inactive is what left (the hopper's discharge). Without it a falling
      particle sets ESCAPED at the domain's floor. 2-D only.
    outflow_z: [m] or None. The same open bottom in 3-D (a height along z; not with periodic_z).
    contact_model: the name of the contact law (dem_jax.contact; default "linear", the seed's
      eqs. 2-3); the run's params must be that model's parameter pytree.
    force_velocities: "predicted" (default: the dashpots and spring increments see the
      predicted full-step velocities, second order in the damping) or "half-step" (the
      half-step velocities, as LAMMPS' fix nve/sphere: for runs compared with LAMMPS step by step).
    """

    dt: float
    domain_lo: tuple
    domain_hi: tuple
    cell_size: float
    skin: float
    rebuild_every: int = 20
    rebuild: str = "adaptive"
    max_neighbors: int = 8
    max_wall_contacts: int = 256
    max_pairs: Optional[int] = None
    periodic_x: bool = False
    periodic_y: bool = False
    periodic_z: bool = False
    outflow_y: Optional[float] = None
    outflow_z: Optional[float] = None
    contact_model: str = "linear"
    force_velocities: str = "predicted"

    @property
    def dim(self) -> int:
        """2 or 3: the domain's dimension (the length of domain_lo)."""
        return len(self.domain_lo)

    @property
    def outflow(self) -> Optional[tuple]:
        """(axis, height) of the open bottom (y in 2-D, z in 3-D), or None."""
        height = self.outflow_y if self.dim == 2 else self.outflow_z
        return None if height is None else (self.dim - 1, height)

    @property
    def periodic(self) -> tuple:
        """One bool per axis (x first): is the domain periodic along it."""
        return (self.periodic_x, self.periodic_y, self.periodic_z)[: self.dim]

    def period(self, axis: int) -> float:
        """[m] the domain's length along ``axis`` (its period where it is periodic)."""
        return self.domain_hi[axis] - self.domain_lo[axis]

    @property
    def grid_shape(self) -> tuple:
        """Cells along each axis (x first): a periodic axis holds a whole number of cells of at
        least ``cell_size`` (at least 3 of them); another axis is covered by cells of ``cell_size``,
        the edge cells holding whatever lies beyond."""
        shape = []
        for axis, periodic in enumerate(self.periodic):
            length = self.period(axis)
            if not periodic:  # the grid's edge cells take what lies beyond (x: floor, the rest: ceil)
                rounding = math.floor if axis == 0 else math.ceil
                shape.append(max(1, int(rounding(length / self.cell_size))))
                continue
            cells = int(math.floor(length / self.cell_size * (1 + 1e-12)))
            if cells < 3:
                name = "xyz"[axis]
                raise ValueError(
                    f"periodic_{name} needs at least 3 cells across: domain length along {name} "
                    f"{length} m < 3 * cell_size = {3 * self.cell_size} m"
                )
            shape.append(cells)
        return tuple(shape)

    @property
    def cell_widths(self) -> tuple:
        """[m] the cells' width along each axis: the period / cells on a periodic axis, else
        ``cell_size``."""
        return tuple(self.period(a) / n if p else self.cell_size
                     for a, (p, n) in enumerate(zip(self.periodic, self.grid_shape)))

    @property
    def step_unit(self) -> int:
        """Run lengths must be multiples of this (the fixed rebuild block, or 1)."""
        return self.rebuild_every if self.rebuild == "fixed" else 1

    def pair_capacity(self, n: int) -> int:
        """P, the length of the 3-D pair list for ``n`` particles (0 in 2-D)."""
        if self.dim == 2:
            return 0
        return max(1, n * self.max_neighbors // 2) if self.max_pairs is None else int(self.max_pairs)

    def replace(self, **kw) -> "SimConfig":
        return dataclasses.replace(self, **kw)


def make_config(
    particles: Particles,
    dt: float,
    domain_lo,
    domain_hi,
    skin: Optional[float] = None,
    walls: Optional["Walls"] = None,
    **kwargs,
) -> SimConfig:
    """A SimConfig with the grid sized for ``particles``.

    skin defaults to 0.2 * the smallest active diameter; cell_size to 2 * max radius + skin
    (a periodic axis widens its cells so that a whole number spans the period:
    :attr:`SimConfig.cell_widths`).
    With ``walls`` given, max_wall_contacts defaults to twice the particle-wall pairs of the
    initial state plus 64 (room for the bed to spread; overflow is flagged, never dropped).
    The same for 3-D: Spheres, Planes and a 3-D domain; there max_pairs defaults to 1.25 x
    the pairs within reach at the start or 5 per sphere (10 partners each), whichever is
    more, plus 64, and at most N K / 2.
    """
    r = np.asarray(particles.radius)[np.asarray(particles.active)]
    skin = float(0.4 * r.min()) if skin is None else float(skin)
    if walls is not None and walls.n and "max_wall_contacts" not in kwargs:
        kwargs["max_wall_contacts"] = 2 * count_wall_pairs(particles, walls, skin) + 64
    if len(domain_lo) == 3 and "max_pairs" not in kwargs:
        kwargs["max_pairs"] = default_max_pairs(particles, skin, kwargs.get("max_neighbors", SimConfig.max_neighbors))
    cell = float(2 * r.max() + skin)
    return SimConfig(
        dt=float(dt),
        domain_lo=tuple(float(v) for v in domain_lo),
        domain_hi=tuple(float(v) for v in domain_hi),
        cell_size=cell,
        skin=skin,
        **kwargs,
    )


def default_max_pairs(particles, skin: float, max_neighbors: int) -> int:
    """make_config's pair capacity for spheres (see there; host, numpy)."""
    act = np.asarray(particles.active)
    n = particles.n
    found = near_pairs(np.asarray(particles.pos)[act], np.asarray(particles.radius)[act] + 0.5 * skin)[0].size
    return max(1, min(n * max_neighbors // 2, max(int(np.ceil(1.25 * found)), 5 * n) + 64))


def count_wall_pairs(particles: Particles, walls: Walls, skin: float) -> int:
    """Number of (particle, wall) pairs closer than r + skin (host, numpy); the walls are
    segments, or planes for spheres."""
    r = np.asarray(particles.radius, np.float64)[:, None]
    if isinstance(walls, Planes):  # a centre behind a plane counts
        from .particles.spheres import plane_heights

        return int(np.sum((plane_heights(particles, walls) < r + skin) & np.asarray(particles.active)[:, None]))
    p = np.asarray(particles.pos, np.float64)
    a, b, bulge = (np.asarray(x, np.float64) for x in (walls.a, walls.b, walls.bulge))
    px, py = p[:, None, 0], p[:, None, 1]
    qx, qy, _ = segments.closest_point(px, py, a[None, :, 0], a[None, :, 1], b[None, :, 0], b[None, :, 1], bulge[None],
                                          xp=np)
    d = np.hypot(np.asarray(qx) - px, np.asarray(qy) - py)
    return int(np.sum((d < r + skin) & np.asarray(particles.active)[:, None]))


def empty_contacts(n: int, k: int, mw: int, n_walls: int, pos, n_bodies: int = 0, history_shape: tuple = (),
                   n_pairs: int = 0) -> Contacts:
    """Empty slots: N neighbour slots of width K, Mw wall slots, histories of trailing shape
    ``history_shape`` (the contact model's) at zero; with ``n_pairs`` = P > 0 (3-D) the
    histories live in a pair list of P entries instead of the (N, K) slots."""
    dtype = pos.dtype
    h = tuple(history_shape)
    return Contacts(
        nbr_idx=jnp.full((n, k), n, jnp.int32),
        nbr_xi=jnp.zeros((n, 0 if n_pairs else k) + h, dtype),
        wall_pid=jnp.full((mw,), n, jnp.int32),
        wall_sid=jnp.full((mw,), n_walls, jnp.int32),
        wall_xi=jnp.zeros((mw,) + h, dtype),
        pair_i=jnp.full((n_pairs,), n, jnp.int32),
        pair_j=jnp.full((n_pairs,), n, jnp.int32),
        pair_xi=jnp.zeros((n_pairs,) + h, dtype),
        ref_pos=pos,
        body_ref=jnp.zeros((n_bodies, pos.shape[1]), dtype),
        body_angle=jnp.zeros((n_bodies,), dtype),
    )
