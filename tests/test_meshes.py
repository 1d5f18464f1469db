"""Triangle walls (meshes) in 3-D: the closest point against brute force, one contact where a
sphere meets a shared edge or vertex (a flat mesh, a ridge, a valley and a box behave as the
planes they stand for, to round-off), STL files read back with their topology, gradients
against central differences, and the door checks."""

import jax
import jax.numpy as jnp
import meshio
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.walls.planes import box_triangles, closest_point, mesh_topology

R = 0.005  # [m]
RHO = 2500.0
MASS = RHO * 4 / 3 * np.pi * R**3
KN = 2e3  # [N/m]
DT = float(np.pi * np.sqrt(MASS / KN)) / 30
BOX = ((-0.1, -0.1, -0.05), (0.1, 0.1, 0.15))


def grid_mesh(n=4, size=0.1, z=0.0, fan_centre=False):
    """A flat square mesh of side ``size`` at height z: n x n squares of two triangles each
    (diagonals alternating, so vertices have 4 and 8 triangles), or with ``fan_centre`` eight
    triangles round the centre vertex only."""
    if fan_centre:
        ring = size / 2 * np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]])
        verts = np.vstack([[0, 0, z], np.column_stack([ring, np.full(8, z)])])
        faces = [[0, 1 + k, 1 + (k + 1) % 8] for k in range(8)]
        return verts, np.array(faces)
    xs = np.linspace(-size / 2, size / 2, n + 1)
    verts = np.array([[x, y, z] for y in xs for x in xs])
    faces = []
    for j in range(n):
        for i in range(n):
            a, b, c, d = j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i, (j + 1) * (n + 1) + i + 1
            faces += [[a, b, d], [a, d, c]] if (i + j) % 2 == 0 else [[a, b, c], [b, d, c]]
    return verts, np.array(faces)


def linear(mu=0.4, eps=0.6, gravity=(0.0, 0.0, -9.81)):
    return dj.make_params("linear", kn=KN, mu=mu, eps=eps, gravity=gravity)


def run(spheres, walls, steps, params=None, record=None):
    params = linear() if params is None else params
    cfg = dj.make_config(spheres, DT, *BOX, walls=walls, skin=0.2 * R)
    res = dj.run(spheres, params, cfg, steps, walls=walls, observe=record, record_every=10 if record else None)
    return res


def positions(res):
    return np.asarray(res.state.particles.pos), np.asarray(res.state.particles.omega)


# --- the closest point ------------------------------------------------------------------------


def test_closest_point_matches_brute_force_over_random_triangles():
    rng = np.random.default_rng(0)
    m = 200
    tri = rng.normal(size=(m, 3, 3))
    x = rng.normal(size=(m, 3)) * 1.5
    edges = tri[:, 1:] - tri[:, :1]
    normal = np.cross(edges[:, 0], edges[:, 1])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    q, feature, dist = closest_point(x, tri[:, 0], normal, np.ones(m, bool), edges, xp=np)
    # brute force: a dense barycentric grid of each triangle, refined round its best point
    k = 250
    s, t = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    keep = s + t <= 1
    s, t = s[keep], t[keep]
    pts = tri[:, :1] + s[None, :, None] * edges[:, :1] + t[None, :, None] * edges[:, 1:2]
    brute = np.linalg.norm(pts - x[:, None], axis=2).min(axis=1)
    size = np.linalg.norm(edges, axis=2).max(axis=1)
    assert np.all(dist <= brute + 1e-12)  # no grid point is closer than the exact answer
    np.testing.assert_allclose(dist, brute, atol=4e-3 * size.max())  # the grid's spacing
    np.testing.assert_allclose(np.linalg.norm(x - q, axis=1), dist, rtol=1e-12)
    # the feature names where q lies: barycentric coordinates zero on edges, one at vertices
    basis = np.stack([edges[:, 0], edges[:, 1]], axis=2)  # (m, 3, 2)
    for i in range(m):
        bs, bt = np.linalg.lstsq(basis[i], q[i] - tri[i, 0], rcond=None)[0]
        bary = np.array([1 - bs - bt, bs, bt])
        zero = np.abs(bary) < 1e-9
        if feature[i] == 0:
            assert not zero.any()
        elif feature[i] <= 3:  # edge k joins vertices k and k + 1: the third coordinate is zero
            assert zero[(feature[i] - 1 + 2) % 3] and zero.sum() == 1
        else:
            assert np.isclose(bary[feature[i] - 4], 1.0)
    assert set(np.unique(feature)) == set(range(7))  # every region was visited
    # the traced version gives the same
    qj, fj, dj_ = closest_point(jnp.asarray(x), jnp.asarray(tri[:, 0]), jnp.asarray(normal), jnp.ones(m, bool),
                                jnp.asarray(edges))
    np.testing.assert_allclose(np.asarray(dj_), dist, rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(fj), feature)


def test_mesh_topology_of_a_closed_box():
    box = box_triangles((0, 0, 0), (1, 2, 3))
    verts = dj.walls.planes.triangle_vertices(box).reshape(-1, 3)
    _, first, inverse = np.unique(np.round(verts, 9), axis=0, return_index=True, return_inverse=True)
    faces = inverse.reshape(12, 3)
    across, fan = mesh_topology(faces)
    np.testing.assert_array_equal(fan, np.asarray(box.fan))
    assert len(first) == 8 and np.all(across >= 0)  # a closed mesh: every edge is shared
    for i in range(12):
        for k in range(3):
            j = across[i, k]
            assert i in across[j]  # the sharing is mutual
    valence = (fan >= 0).sum(axis=2) + 1
    assert valence.min() >= 4 and valence.max() <= 6  # each corner meets three faces, two triangles each at most
    normals = np.asarray(box.normal)
    centroid = np.asarray(box.point) + np.asarray(box.edges).sum(axis=1) / 3
    assert np.all(np.sum((np.array([0.5, 1.0, 1.5]) - centroid) * normals, axis=1) > 0)  # inwards


# --- one contact per shared feature ------------------------------------------------------------


@pytest.mark.parametrize("layout", ["grid", pytest.param("fan", marks=pytest.mark.slow)])
def test_a_sphere_rolling_over_a_flat_mesh_feels_the_plane(layout):
    """A sphere sliding, spinning and rolling across the edges and vertices of a flat mesh
    (vertices of 4 and 8 triangles) moves as on the infinite plane, to round-off."""
    verts, faces = grid_mesh(fan_centre=layout == "fan")
    mesh = dj.make_triangles(verts, faces)
    plane = dj.make_planes([[0, 0, 0]], [[0, 0, 1]])
    # starts over the centre vertex (and the diagonal) and slides across the mesh
    sp = dj.make_spheres([[0.0, 0.0, 0.999 * R]], R, density=RHO, vel=[[0.3, 0.12, 0.0]], omega=[[0, 0, 5.0]])
    on_mesh, on_plane = run(sp, mesh, 1500), run(sp, plane, 1500)
    x_m, w_m = positions(on_mesh)
    x_p, w_p = positions(on_plane)
    assert x_p[0, 0] > 0.026  # from the centre vertex across diagonals and the grid line at x = 0.025
    np.testing.assert_allclose(x_m, x_p, atol=1e-12)
    np.testing.assert_allclose(w_m, w_p, atol=1e-9)


@pytest.mark.slow
def test_a_sphere_dropped_on_a_ridge_meets_one_edge():
    """A roof of two triangles (a convex edge along y): a sphere dropped onto the ridge line
    rebounds as from a horizontal plane at the ridge's height (one edge contact, not two)."""
    h, w = 0.02, 0.05
    verts = np.array([[-w, -w, 0], [-w, w, 0], [0, -w, h], [0, w, h], [w, -w, 0], [w, w, 0]], float)
    roof = dj.make_triangles(verts, [[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]])
    plane = dj.make_planes([[0, 0, h]], [[0, 0, 1]])
    sp = dj.make_spheres([[0.0, 0.01, h + 2 * R]], R, density=RHO)
    params = linear(mu=0.0)
    a, b = run(sp, roof, 1200, params), run(sp, plane, 1200, params)
    np.testing.assert_allclose(positions(a)[0], positions(b)[0], atol=1e-12)
    assert np.asarray(b.state.particles.pos)[0, 2] > h + R  # it bounced off and is in the air


@pytest.mark.slow
def test_a_sphere_in_a_valley_touches_both_faces():
    """A V of two triangles (a concave edge): the sphere rests on both faces as on the two
    planes they lie in."""
    h, w = 0.02, 0.05
    verts = np.array([[-w, -w, h], [-w, w, h], [0, -w, 0], [0, w, 0], [w, -w, h], [w, w, h]], float)
    valley = dj.make_triangles(verts, [[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]])
    normals = np.asarray(valley.normal)[[0, 2]]
    normals *= np.sign(normals[:, 2:3])  # the planes' normals point up, into the V
    planes = dj.make_planes([[0, 0, 0], [0, 0, 0]], normals)
    sp = dj.make_spheres([[0.0, 0.002, 0.03]], R, density=RHO)  # above the valley line: both faces at once
    params = linear()
    def touching(state, params):
        return jnp.sum(dj.measure.wall_overlaps(state) > 0)

    a, b = run(sp, valley, 6000, params, touching), run(sp, planes, 6000, params, touching)
    np.testing.assert_allclose(positions(a)[0], positions(b)[0], atol=1e-12)
    np.testing.assert_array_equal(a.records, b.records)
    assert a.records[-1] == 2  # it came to rest on both faces


@pytest.mark.slow
def test_a_box_of_triangles_holds_a_bed_as_its_planes_do():
    """A bed settling in a corner of a closed box of 12 triangles, pushed into the corner by a
    tilted gravity, ends where the same bed ends in the box's six planes; its floor load is
    its weight."""
    lo, hi = (0.0, 0.0, 0.0), (0.06, 0.06, 0.06)
    rng = np.random.default_rng(1)
    centres = np.array([[x, y, z] for x in (0.008, 0.02, 0.032) for y in (0.008, 0.02) for z in (0.008, 0.02)])
    centres += rng.uniform(-5e-4, 5e-4, centres.shape)
    sp = dj.make_spheres(centres, R, density=RHO)
    g = np.array([-3.0, -2.0, -9.0])
    params = linear(gravity=tuple(g))
    tri, planes = box_triangles(lo, hi), dj.box_planes(lo, hi)
    cfg = dj.make_config(sp, DT, lo, hi, walls=tri, skin=0.2 * R)
    a = dj.run(sp, params, cfg, 4000, walls=tri)
    b = dj.run(sp, params, dj.make_config(sp, DT, lo, hi, walls=planes, skin=0.2 * R), 4000, walls=planes)
    np.testing.assert_allclose(positions(a)[0], positions(b)[0], atol=1e-9)
    load = np.asarray(a.state.wall_force).sum(axis=0)  # the force the bed puts on the box
    np.testing.assert_allclose(load, MASS * len(centres) * g, rtol=2e-2)


# --- files, gradients, doors ---------------------------------------------------------------------


def test_an_stl_file_reads_back_as_the_mesh(tmp_path):
    box = box_triangles((0, 0, 0), (0.1, 0.2, 0.3))
    verts = dj.walls.planes.triangle_vertices(box)
    # an STL repeats each vertex in every face: write it so, in mm
    path = tmp_path / "box.stl"
    meshio.write_points_cells(path, verts.reshape(-1, 3) * 1e3, [("triangle", np.arange(36).reshape(12, 3))], binary=True)
    read = dj.read_mesh(path, scale=1e-3)
    assert read.n == 12
    np.testing.assert_allclose(dj.walls.planes.triangle_vertices(read), verts, atol=1e-9)
    assert np.all((np.asarray(read.fan) >= 0).sum(axis=2) >= 3)  # merged vertices: each corner is shared again
    np.testing.assert_allclose(np.asarray(read.normal), np.asarray(box.normal), atol=1e-12)
    lines = tmp_path / "lines.vtu"
    meshio.write_points_cells(lines, verts[0], [("line", np.array([[0, 1], [1, 2]]))])
    with pytest.raises(ValueError, match="no triangles .*line"):
        dj.read_mesh(lines)


@pytest.mark.slow
def test_gradient_of_a_slide_down_a_mesh_matches_central_differences():
    """d(final position)/d(mu, eps) of a sphere bouncing and sliding down a tilted mesh of 32
    triangles (crossing edges and vertices), reverse mode against central differences."""
    verts, faces = grid_mesh(n=4, size=0.16)
    tilt = np.radians(25.0)
    rot = np.array([[np.cos(tilt), 0, -np.sin(tilt)], [0, 1, 0], [np.sin(tilt), 0, np.cos(tilt)]])
    mesh = dj.make_triangles(verts @ rot.T, faces)
    start = rot @ [0.043, 0.013, 0.0] + rot @ [0.0, 0.0, 1.2 * R]  # just above the grid line at 0.04, in the air
    sp = dj.make_spheres([start], R, density=RHO)
    params = linear()
    cfg = dj.make_config(sp, DT, *BOX, walls=mesh, skin=0.5 * R, rebuild="fixed", rebuild_every=10)
    state, cfg = dj.simulate.start_state(sp, params, cfg, mesh)

    def outcome(theta):
        p = params.replace(mu_wall=jnp.full_like(params.mu_wall, theta[0]), eps_wall=jnp.full_like(params.eps_wall, theta[1]))
        final, _ = dj.rollout(state, p, cfg, 800)
        x = final.particles.pos[0]
        return x[0] + 0.5 * x[1] + final.particles.omega[0, 1] * 1e-3

    theta = jnp.array([0.3, 0.6])
    grad = np.asarray(jax.jit(jax.grad(outcome))(theta))
    f = jax.jit(outcome)
    for k in range(2):
        h = 1e-6
        fd = (float(f(theta.at[k].add(h))) - float(f(theta.at[k].add(-h)))) / (2 * h)
        assert abs(fd) > 1e-6
        assert grad[k] == pytest.approx(fd, rel=1e-4), (k, grad[k], fd)
    final, _ = dj.rollout(state, params, cfg, 800)
    assert float((rot.T @ np.asarray(final.particles.pos[0]))[0]) < 0.036  # down across the grid line at 0.04


def test_bad_meshes_are_refused_at_the_door():
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], float)
    with pytest.raises(ValueError, match="face 1 .*no area"):
        dj.make_triangles(verts, [[0, 1, 2], [0, 1, 3]])  # collinear
    with pytest.raises(ValueError, match="face 0 .*repeats a vertex"):
        dj.make_triangles(verts, [[0, 0, 2]])
    with pytest.raises(ValueError, match="outside the 4 vertices"):
        dj.make_triangles(verts, [[0, 1, 7]])
    with pytest.raises(ValueError, match="integer vertex indices"):
        dj.make_triangles(verts, [[0.0, 1.0, 2.0]])
    mesh = dj.make_triangles(verts, [[0, 1, 2]])
    sp = dj.make_spheres([[0.2, 0.2, 0.5 * R]], R)
    cfg = dj.make_config(sp, DT, (-1, -1, -1), (2, 2, 2), walls=mesh)
    with pytest.raises(ValueError, match="overlaps triangle 0"):
        dj.run(sp, linear(), cfg, 10, walls=mesh)


def test_topology_of_a_fan_and_joined_meshes():
    _, faces = grid_mesh(fan_centre=True)
    across, fan = mesh_topology(faces)
    assert fan.shape == (8, 3, 7)  # the centre vertex is shared by all eight
    assert np.all(np.sort(across, axis=1)[:, 0] == -1)  # the rim edges are open
    joined = dj.join_planes(dj.make_planes([[0, 0, 0]], [[0, 0, 1]]), dj.make_triangles(*grid_mesh(fan_centre=True)))
    assert joined.fan.shape == (9, 3, 7)
    f = np.asarray(joined.fan)[1:]
    np.testing.assert_array_equal(f, np.where(fan >= 0, fan + 1, -1))  # indices shifted past the plane


@pytest.mark.slow
def test_a_run_in_a_mesh_box_writes_and_exports_its_triangles(tmp_path):
    from dem_jax import cli
    from dem_jax.io.trajectory import TrajectoryWriter, read_trajectory

    lo, hi = (0.0, 0.0, 0.0), (0.04, 0.04, 0.04)
    box = box_triangles(lo, hi, open_top=True)
    sp = dj.make_spheres([[0.01, 0.02, 0.01], [0.03, 0.02, 0.02]], R, density=RHO)
    cfg = dj.make_config(sp, DT, lo, hi, walls=box, skin=0.2 * R)
    path = tmp_path / "run.h5"
    with TrajectoryWriter(path, sp, cfg, walls=box) as w:
        dj.run(sp, linear(), cfg, 200, walls=box, callback=w.append, chunk_steps=100)
    tr = read_trajectory(path)
    assert tr["planes/bounded"].all() and tr["planes/edges"].shape == (10, 2, 3)
    pvd = tmp_path / "run.pvd"
    assert cli.main(["export", str(path), "--format", "vtk", "--out", str(pvd)]) == 0
    walls = meshio.read(tmp_path / "run_frames" / "planes_00000.vtu")
    corners = walls.points[walls.cells[0].data]  # (10, 3, 3): each triangle as itself
    np.testing.assert_allclose(corners, dj.walls.planes.triangle_vertices(box), atol=1e-12)


def test_drum_of_triangles_with_lifters():
    """drum_triangles: the mantle's panels face the axis, each lifter's face stands
    lifter_height inside the circle and its three faces look away from the bar's core, the
    caps come and go with ``caps``; a lifter lower than the panels' sag is refused."""
    from dem_jax.walls.planes import drum_triangles, triangle_vertices

    radius, length, sides, h, w = 0.1, 0.04, 24, 0.012, 0.008
    drum = drum_triangles((0.0, 0.0, 0.0), radius, length, sides=sides, lifters=3, lifter_height=h, lifter_width=w,
                          first_lifter=0.3)
    assert drum.n == 4 * sides + 3 * 6
    v = triangle_vertices(drum)
    centroid, normal = v.mean(axis=1), np.asarray(drum.normal, np.float64)
    mantle = slice(0, 2 * sides)
    assert np.all(np.sum(normal[mantle] * -centroid[mantle] * [1, 0, 1], axis=1) > 0)
    assert np.allclose(normal[2 * sides:4 * sides, 1] * np.sign(centroid[2 * sides:4 * sides, 1]), -1)  # caps face in
    for k in range(3):
        angle = 0.3 + 2 * np.pi * k / 3
        e_r = np.array([np.cos(angle), 0.0, np.sin(angle)])
        bar = slice(4 * sides + 6 * k, 4 * sides + 6 * (k + 1))
        face = v[bar][2:4].reshape(-1, 3)  # the face's two triangles
        np.testing.assert_allclose(face @ e_r, radius - h, atol=1e-6)
        core = (radius - h / 2) * e_r
        assert np.all(np.sum(normal[bar] * (centroid[bar] - core) * [1, 0, 1], axis=1) > 0)
    assert drum_triangles((0.0, 0.0, 0.0), radius, length, sides=sides, caps=False).n == 2 * sides
    sag = radius * (1 - np.cos(np.pi / sides))
    with pytest.raises(ValueError, match="the panels' sag"):
        drum_triangles((0.0, 0.0, 0.0), radius, length, sides=sides, lifters=2, lifter_height=0.5 * sag, lifter_width=w)
