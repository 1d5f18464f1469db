"""Plane walls of the 3-D engine: infinite planes and triangles (meshes).

A plane is a point and a unit normal pointing into the side where particles live; a sphere
touches it when its centre is closer than its radius (a centre behind it counts too: it is
pushed back). A triangle is a bounded face: the point is its first vertex and ``edges`` lead to
the other two; a sphere touches it when the closest point of the triangle (on its face, an
edge or a vertex) is closer than the radius, from either side. Triangles that share edges and
vertices form a mesh (:func:`make_triangles`, :func:`read_mesh` for STL and the other formats
meshio reads); the mesh's topology (``fan``: the triangles at each vertex) lets the contact
geometry keep one contact where a sphere meets a shared edge or vertex (dem_jax.particles.spheres.wall_geometry).

Any wall may carry a surface velocity (a belt, a floor sliding along itself) that the contact
law sees, and may belong to a body (:mod:`dem_jax.walls.bodies`) that moves it: planes translate
with their body, triangles also turn with it about its axis (a drum, a turntable); the contact
law sees the body's rigid velocity at the contact point plus the surface velocity.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..struct import pytree_dataclass, static


@pytree_dataclass
class Planes:
    """S infinite planes.

    point0: (S, 3) [m] a point on each plane at t = 0.
    normal: (S, 3) unit normal, pointing into the particles' side.
    surface: (S, 3) [m/s] surface velocity of each plane along itself.
    material: (S,) int32 wall-material index into the contact model's wall tables.
    body: (S,) int32, the body that moves the plane, or -1 (fixed).
    point: (S, 3) [m] the point at the current step (point0 moved with the body).
    vel: (S, 3) [m/s] the velocity of the wall's material at ``center`` (the body's reference
      point) the contact law sees: the body's translation velocity plus ``surface`` (turned
      with the body); at a contact point c the material moves at vel + spin x (c - center).
    bounded: (S,) bool, a triangle (True) or an infinite plane.
    edges: (S, 2, 3) [m] a triangle's second and third vertices relative to ``point`` (zero
      for a plane); its normal is edges[0] x edges[1], normalised (current: turned with the body).
    fan: (S, 3, V) int32 the other triangles at each vertex, -1 padded (V >= 1).
    normal0, edges0: (S, 3), (S, 2, 3) the normal and edges at t = 0.
    spin: (S, 3) [rad/s] the angular velocity of the wall's body (zero for fixed walls).
    center: (S, 3) [m] the point the wall turns about (its body's reference point).
    kind: static, "planes" (no triangle: the contact path skips the mesh's closest features,
      shadowing and spring hand-over) or "mesh" (some or all walls are triangles).
    """

    point0: jnp.ndarray
    normal: jnp.ndarray
    surface: jnp.ndarray
    material: jnp.ndarray
    body: jnp.ndarray
    point: jnp.ndarray
    vel: jnp.ndarray
    bounded: jnp.ndarray
    edges: jnp.ndarray
    fan: jnp.ndarray
    normal0: jnp.ndarray
    edges0: jnp.ndarray
    spin: jnp.ndarray
    center: jnp.ndarray
    kind: str = static(default="planes")

    @property
    def n(self) -> int:
        return self.point.shape[0]


def make_planes(point, normal, material=None, vel=None, body=None, dtype=None) -> Planes:
    """Build :class:`Planes` from points (S, 3) [m] and normals (S, 3) (normalised here; a zero
    normal is refused). ``vel`` (S, 3) [m/s]: surface velocities, default zero; its normal
    component is removed. ``body`` (S,): the body moving each plane (default -1: fixed)."""
    dtype = dtype or jnp.zeros(()).dtype
    point = np.asarray(point, np.float64).reshape(-1, 3)
    normal = np.asarray(normal, np.float64).reshape(-1, 3)
    if point.shape != normal.shape:
        raise ValueError(f"make_planes: {point.shape[0]} points but {normal.shape[0]} normals")
    length = np.linalg.norm(normal, axis=1)
    if np.any(~(length > 0)):
        raise ValueError(f"make_planes: plane {int(np.argmax(~(length > 0)))} has a zero (or non-finite) normal")
    normal = normal / length[:, None]
    s = point.shape[0]
    vel = np.zeros((s, 3)) if vel is None else np.broadcast_to(np.asarray(vel, np.float64), (s, 3))
    vel = vel - np.sum(vel * normal, axis=1, keepdims=True) * normal
    return _planes(point, normal, vel, material, body, np.zeros(s, bool), np.zeros((s, 2, 3)),
                   np.full((s, 3, 1), -1), dtype)


def _planes(point, normal, surface, material, body, bounded, edges, fan, dtype) -> Planes:
    s = point.shape[0]
    return Planes(
        point0=jnp.asarray(point, dtype),
        normal=jnp.asarray(normal, dtype),
        surface=jnp.asarray(surface, dtype),
        material=jnp.asarray(np.broadcast_to(0 if material is None else material, (s,)), jnp.int32),
        body=jnp.asarray(np.broadcast_to(-1 if body is None else body, (s,)), jnp.int32),
        point=jnp.asarray(point, dtype),
        vel=jnp.asarray(surface, dtype),
        bounded=jnp.asarray(bounded, bool),
        edges=jnp.asarray(edges, dtype),
        fan=jnp.asarray(fan, jnp.int32),
        normal0=jnp.asarray(normal, dtype),
        edges0=jnp.asarray(edges, dtype),
        spin=jnp.zeros((s, 3), dtype),
        center=jnp.asarray(point, dtype),
        kind="mesh" if np.any(bounded) else "planes",
    )


def make_triangles(vertices, faces, material=None, vel=None, body=None, dtype=None) -> Planes:
    """Triangle walls from a mesh: ``vertices`` (V, 3) [m] and ``faces`` (F, 3) int, vertex
    indices of each triangle. Triangles that share two vertex indices share an edge, one a
    vertex (the topology that keeps one contact at a shared feature); each triangle's normal
    follows its vertex order (edges[0] x edges[1]), though a sphere touches it from either side.
    ``material``, ``body`` (F,) or scalars; ``vel`` (F, 3) or (3,) [m/s] surface velocities
    (the normal component removed). A degenerate face (zero area, an index out of range, or a
    vertex repeated) is refused, naming it."""
    dtype = dtype or jnp.zeros(()).dtype
    vertices = np.asarray(vertices, np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
        raise ValueError(f"make_triangles: vertices must be finite with shape (V, 3); got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"make_triangles: faces must be integer vertex indices with shape (F, 3); got {faces.shape} "
                         f"{faces.dtype}")
    bad = np.flatnonzero(np.any((faces < 0) | (faces >= len(vertices)), axis=1)
                         | (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0]))
    if bad.size:
        raise ValueError(f"make_triangles: face {int(bad[0])} = {faces[bad[0]].tolist()} repeats a vertex or indexes "
                         f"outside the {len(vertices)} vertices")
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    scale = np.maximum(np.linalg.norm(b - a, axis=1), np.linalg.norm(c - a, axis=1)) ** 2
    flat = np.flatnonzero(~(area2 > 1e-12 * scale))
    if flat.size:
        k = int(flat[0])
        raise ValueError(f"make_triangles: face {k} ({a[k].tolist()}, {b[k].tolist()}, {c[k].tolist()}) has no area; "
                         "remove degenerate faces from the mesh")
    normal = cross / area2[:, None]
    f = len(faces)
    vel = np.zeros((f, 3)) if vel is None else np.broadcast_to(np.asarray(vel, np.float64), (f, 3))
    vel = vel - np.sum(vel * normal, axis=1, keepdims=True) * normal
    _, fan = mesh_topology(faces)
    return _planes(a, normal, vel, material, body, np.ones(f, bool), np.stack([b - a, c - a], axis=1), fan, dtype)


def mesh_topology(faces) -> tuple[np.ndarray, np.ndarray]:
    """(across (F, 3), fan (F, 3, V)) of a triangle mesh: the face across each edge (vertex
    k to k + 1) and the other faces at each vertex, -1 where there are none (host, numpy). An
    edge shared by more than two faces (a non-manifold mesh) lists the first other face."""
    faces = np.asarray(faces)
    f = len(faces)
    edge_faces: dict = {}
    vertex_faces: dict = {}
    for i, tri in enumerate(faces.tolist()):
        for k in range(3):
            edge_faces.setdefault(frozenset((tri[k], tri[(k + 1) % 3])), []).append(i)
            vertex_faces.setdefault(tri[k], []).append(i)
    across = np.full((f, 3), -1, np.int64)
    for i, tri in enumerate(faces.tolist()):
        for k in range(3):
            others = [o for o in edge_faces[frozenset((tri[k], tri[(k + 1) % 3]))] if o != i]
            across[i, k] = others[0] if others else -1
    width = max(1, max((len(v) - 1 for v in vertex_faces.values()), default=1))
    fan = np.full((f, 3, width), -1, np.int64)
    for i, tri in enumerate(faces.tolist()):
        for k in range(3):
            others = [o for o in vertex_faces[tri[k]] if o != i]
            fan[i, k, : len(others)] = others
    return across, fan


def read_mesh(path, scale: float = 1.0, material=0, vel=None, body=-1, merge: float = 1e-9, dtype=None) -> Planes:
    """Triangle walls from a mesh file (STL, OBJ, PLY, VTK, ... : whatever meshio reads),
    coordinates times ``scale`` (e.g. 1e-3 for a file in mm). Vertices closer than ``merge``
    times the mesh's size are merged first (an STL file repeats each vertex in every face that
    uses it), so that shared edges are found. The arguments after ``scale``: :func:`make_triangles`."""
    import meshio

    mesh = meshio.read(path)
    tris = [c.data for c in mesh.cells if c.type == "triangle"]
    if not tris:
        kinds = sorted({c.type for c in mesh.cells})
        raise ValueError(f"read_mesh: {path} has no triangles (cells: {kinds}); triangulate it first")
    points = np.asarray(mesh.points, np.float64)[:, :3] * scale
    faces = np.concatenate(tris).astype(np.int64)
    size = float(np.ptp(points, axis=0).max()) or 1.0
    key = np.round(points / (merge * size)).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return make_triangles(points[first], inverse.reshape(-1)[faces], material, vel, body, dtype)


def join_planes(*groups: Planes) -> Planes:
    """The planes and triangles of several :class:`Planes` in one (in the order given; the
    meshes' topology indices are shifted to match)."""
    width = max(g.fan.shape[2] for g in groups)
    kind = "mesh" if any(g.kind == "mesh" for g in groups) else "planes"
    shifted, start = [], 0
    for g in groups:
        fan = jnp.pad(g.fan, ((0, 0), (0, 0), (0, width - g.fan.shape[2])), constant_values=-1)
        shifted.append(g.replace(fan=jnp.where(fan >= 0, fan + start, -1), kind=kind))
        start += g.n
    return jax.tree_util.tree_map(lambda *a: jnp.concatenate(a, axis=0), *shifted)


# --- closest points -------------------------------------------------------------------------


def closest_point(x, point, normal, bounded, edges, xp=jnp):
    """The closest point q (..., 3) of each wall to x (..., 3), its feature (int: 0 the face
    or the plane, 1-3 the edges from vertex 0-1, 1-2, 2-0, 4-6 the vertices 0, 1, 2) and the
    distance [m]: signed (the height along the normal) for a plane, |x - q| for a triangle.
    The wall arrays broadcast against x (point, normal (..., 3), bounded (...), edges (..., 2, 3)).
    Ericson's regions (Real-Time Collision Detection, 5.1.5); ``xp`` = numpy for host checks."""
    ab, ac = edges[..., 0, :], edges[..., 1, :]
    dot = lambda u, v: xp.sum(u * v, axis=-1)  # noqa: E731
    ap = x - point
    height = dot(ap, normal)
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = ap - ab
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = ap - ac
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    ratio = lambda num, den: num / xp.where(den != 0, den, 1.0)  # noqa: E731
    t_ab, t_ac = ratio(d1, d1 - d3), ratio(d2, d2 - d6)
    t_bc = ratio(d4 - d3, (d4 - d3) + (d5 - d6))
    total = va + vb + vc
    v, w = ratio(vb, total), ratio(vc, total)
    # the regions in Ericson's order of tests; the first that holds wins
    regions = [
        (4, (d1 <= 0) & (d2 <= 0), 0.0, 0.0),
        (5, (d3 >= 0) & (d4 <= d3), 1.0, 0.0),
        (1, (vc <= 0) & (d1 >= 0) & (d3 <= 0), t_ab, 0.0),
        (6, (d6 >= 0) & (d5 <= d6), 0.0, 1.0),
        (3, (vb <= 0) & (d2 >= 0) & (d6 <= 0), 0.0, t_ac),
        (2, (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), 1.0 - t_bc, t_bc),
    ]
    feature, s, t = xp.zeros_like(d1, dtype=xp.int32), v, w
    for code, cond, s_k, t_k in reversed(regions):
        feature = xp.where(cond, code, feature)
        s, t = xp.where(cond, s_k, s), xp.where(cond, t_k, t)
    q_tri = point + s[..., None] * ab + t[..., None] * ac
    q = xp.where(bounded[..., None], q_tri, x - height[..., None] * normal)
    feature = xp.where(bounded, feature, 0)
    gap = x - q_tri
    d2 = dot(gap, gap)
    dist = xp.where(bounded, xp.sqrt(xp.where(d2 > 0, d2, 1.0)) * (d2 > 0), height)  # finite derivative at 0
    return q, feature, dist


def box_planes(lo, hi, material=0, open_top: bool = False, body=-1, dtype=None) -> Planes:
    """The six planes (five with ``open_top``: no lid at z = hi[2]) bounding the box lo..hi [m],
    normals pointing inwards, in the order x = lo, x = hi, y = lo, y = hi, z = lo[, z = hi]."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    points, normals = [], []
    for axis in range(3):
        for side, (p, sign) in enumerate(((lo, 1.0), (hi, -1.0))):
            if open_top and axis == 2 and side == 1:
                continue
            n = np.zeros(3)
            n[axis] = sign
            points.append(p)
            normals.append(n)
    return make_planes(points, normals, material=np.full(len(points), material), body=body, dtype=dtype)


def box_triangles(lo, hi, material=0, open_top: bool = False, body=-1, dtype=None) -> Planes:
    """The box lo..hi [m] as a closed mesh of 12 triangles (10 with ``open_top``), two per
    face, each face's normal pointing inwards (the faces in :func:`box_planes`' order)."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    corners = np.array([[(hi if (c >> axis) & 1 else lo)[axis] for axis in range(3)] for c in range(8)])
    faces = []
    for axis in range(3):
        u, v = [k for k in range(3) if k != axis]
        for side in (0, 1):
            if open_top and axis == 2 and side == 1:
                continue
            quad = [c for c in range(8) if (c >> axis) & 1 == side]  # bits (u, v): 00, 01, 10, 11 in c order
            c00, c10, c01, c11 = sorted(quad, key=lambda c: ((c >> v) & 1, (c >> u) & 1))
            tris = [[c00, c10, c11], [c00, c11, c01]]
            inward = np.zeros(3)
            inward[axis] = 1.0 if side == 0 else -1.0
            for t in tris:
                a, b, c = corners[t]
                faces.append(t if np.cross(b - a, c - a) @ inward > 0 else t[::-1])
    return make_triangles(corners, np.array(faces), material=material, body=body, dtype=dtype)


def drum_triangles(centre, radius: float, length: float, sides: int = 48, material=0, body=-1, caps: bool = True,
                   lifters: int = 0, lifter_height: float = 0.0, lifter_width: float = 0.0, first_lifter: float = 0.0,
                   dtype=None) -> Planes:
    """A drum: a cylinder of ``radius`` [m] about the y axis through ``centre`` (3,) [m],
    ``length`` [m] long (centre in the middle), as a mesh of ``sides`` flat panels (two
    triangles each) inscribed in the circle, closed by two end caps (fans of ``sides`` triangles
    about the axis) unless ``caps`` is False (a slice of a long drum in a domain periodic along
    y: make it longer than the period), normals pointing inwards. Turn it with a body about y
    (``turn_axis`` (0, 1, 0)) for a rotating drum; its panels stand for the cylinder to within
    radius (1 - cos(pi / sides)).

    ``lifters`` bars run the drum's length at angles ``first_lifter`` + 2 pi k / lifters [rad]
    (from +x towards +z), each ``lifter_width`` [m] wide with its face ``lifter_height`` [m]
    inside the circle: two sides and a face (two triangles each); the sides reach through the
    mantle, so the bars meet it without a gap."""
    sag = radius * (1 - np.cos(np.pi / sides)) if sides >= 3 else 0.0
    if sides < 3 or not radius > 0 or not length > 0:
        raise ValueError(f"drum_triangles: need sides >= 3, radius > 0 and length > 0; got {sides}, {radius}, {length}")
    if lifters < 0 or (lifters and not (radius > lifter_height > sag and 0 < lifter_width < radius)):
        raise ValueError(f"drum_triangles: {lifters} lifters need {sag:.3g} m (the panels' sag) < lifter_height < radius "
                         f"and 0 < lifter_width < radius; got lifter_height={lifter_height}, lifter_width={lifter_width}")
    c = np.asarray(centre, np.float64)
    half = np.array([0.0, 0.5 * length, 0.0])
    phi = 2 * np.pi * np.arange(sides) / sides
    ring = np.stack([radius * np.cos(phi), np.zeros(sides), radius * np.sin(phi)], axis=1)
    vertices = [c + ring - half, c + ring + half]
    k, nxt = np.arange(sides), (np.arange(sides) + 1) % sides
    faces = [np.stack([k, nxt, nxt + sides], axis=1), np.stack([k, nxt + sides, k + sides], axis=1)]  # the mantle
    toward = [np.zeros((2 * sides, 3))]  # a point each face's normal should face (set below for the mantle)
    if caps:
        front, back = 2 * sides, 2 * sides + 1
        vertices.append(np.stack([c - half, c + half]))
        faces += [np.stack([np.full(sides, front), nxt, k], axis=1), np.stack([np.full(sides, back), k + sides, nxt + sides], axis=1)]
        toward.append(np.tile(c, (2 * sides, 1)))
    for j in range(lifters):
        a = first_lifter + 2 * np.pi * j / lifters
        e_r, e_t = np.array([np.cos(a), 0.0, np.sin(a)]), np.array([-np.sin(a), 0.0, np.cos(a)])
        w = 0.5 * lifter_width * e_t
        line = [c + radius * e_r - w, c + (radius - lifter_height) * e_r - w,  # base and face corners, left to right
                c + (radius - lifter_height) * e_r + w, c + radius * e_r + w]
        base = sum(len(v) for v in vertices)
        vertices.append(np.concatenate([np.stack(line) - half, np.stack(line) + half]))
        for q in range(3):  # the left side, the face, the right side
            faces.append(base + np.array([[q, q + 1, q + 5], [q, q + 5, q + 4]]))
        toward.append(np.tile(c + (radius - 0.5 * lifter_height) * e_r, (6, 1)))
    vertices, faces, toward = np.concatenate(vertices), np.concatenate(faces), np.concatenate(toward)
    a, b, cc = (vertices[faces[:, j]] for j in range(3))
    centroid = (a + b + cc) / 3
    inward = toward - centroid
    inward[: 2 * sides] = c - centroid[: 2 * sides]
    inward[: 2 * sides, 1] = 0.0  # the mantle faces the axis
    inward[len(inward) - 6 * lifters:] *= -1  # a lifter's faces look away from the bar's core
    flip = np.sum(np.cross(b - a, cc - a) * inward, axis=1) < 0
    faces[flip] = faces[flip][:, ::-1]
    return make_triangles(vertices, faces, material=material, body=body, dtype=dtype)


def extruded_triangles(polyline, y_lo: float, y_hi: float, material=0, body=-1, dtype=None) -> Planes:
    """A profile in the x-z plane extruded along y: ``polyline`` (M, 2) [m] of (x, z) points,
    each of its M - 1 segments a strip from ``y_lo`` to ``y_hi`` [m] of two triangles,
    neighbouring strips sharing their edge (one contact where a sphere meets the fold). Walls
    of a slot hopper or a chute's profile; in a domain periodic along y make the strips reach
    past the period at both ends."""
    pts = np.asarray(polyline, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise ValueError(f"extruded_triangles: polyline must be (M >= 2, 2) (x, z) points; got shape {pts.shape}")
    if not y_hi > y_lo:
        raise ValueError(f"extruded_triangles: need y_lo < y_hi; got {y_lo}, {y_hi}")
    m = len(pts)
    ends = [np.stack([pts[:, 0], np.full(m, y), pts[:, 1]], axis=1) for y in (y_lo, y_hi)]
    k = np.arange(m - 1)
    faces = np.concatenate([np.stack([k, k + 1, k + 1 + m], axis=1), np.stack([k, k + 1 + m, k + m], axis=1)])
    return make_triangles(np.concatenate(ends), faces, material=material, body=body, dtype=dtype)


def triangle_vertices(planes: Planes) -> np.ndarray:
    """(S, 3, 3) [m] the current vertices of each triangle (host; meaningless for planes)."""
    point, edges = np.asarray(planes.point, np.float64), np.asarray(planes.edges, np.float64)
    return np.concatenate([point[:, None], point[:, None] + edges], axis=1)


def no_planes(dtype=None) -> Planes:
    return make_planes(np.zeros((0, 3)), np.zeros((0, 3)), dtype=dtype)
