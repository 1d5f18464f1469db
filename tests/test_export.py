"""Exported trajectories open in independent readers: VTK in meshio, the LAMMPS dump in
MDAnalysis, with every frame's positions, velocities and per-particle fields."""

import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

import dem_jax as dj
from dem_jax import cli
from dem_jax.io.trajectory import TrajectoryWriter, read_trajectory


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory):
    """Super-ellipses and a disc falling in a box with an arc, one inactive row, 4 frames."""
    path = tmp_path_factory.mktemp("export") / "run.h5"
    rng = np.random.default_rng(0)
    pos = np.stack([np.linspace(0.004, 0.016, 6), rng.uniform(0.01, 0.02, 6)], axis=1)
    parts = dj.make_superellipses(pos, 1e-3, [1.0, 0.5, 0.7, 1.0, 0.6, 0.8], [2.0, 4.0, 2.0, 2.0, 6.0, 3.0],
                                  angle=rng.uniform(0, np.pi, 6), material=[0, 1, 0, 1, 0, 1],
                                  active=[True, True, True, False, True, True])
    walls = dj.join_walls(dj.box_walls((0.0, 0.0), (0.02, 0.03)), dj.walls.shapes.circle((0.01, 0.006), 0.002, n=4))
    params = dj.make_params(kn=1e3, mu=0.3, eps=0.5, n_materials=2)
    cfg = dj.make_config(parts, 2e-5, (-1e-3, -1e-3), (0.021, 0.031), walls=walls)
    with TrajectoryWriter(path, parts, cfg, walls=walls) as w:
        dj.run(parts, params, cfg, 600, walls=walls, callback=w.append, chunk_steps=200)
    return path, read_trajectory(path)


def test_vtk_series_opens_in_meshio(trajectory, tmp_path, capsys):
    path, tr = trajectory
    pvd = tmp_path / "run.pvd"
    assert cli.main(["export", str(path), "--format", "vtk", "--out", str(pvd)]) == 0
    sets = ET.parse(pvd).getroot().find("Collection")
    entries = [(float(d.get("timestep")), d.get("part"), d.get("file")) for d in sets]
    frames = tr["position"].shape[0]
    assert frames == 4 and len(entries) == 2 * frames
    act = np.asarray(tr["active"], bool)
    for k in range(frames):
        t, part, name = entries[2 * k]
        assert t == pytest.approx(tr["time"][k]) and part == "0"
        m = meshio.read(tmp_path / name)
        np.testing.assert_array_equal(m.points[:, :2], tr["position"][k][act])
        assert np.all(m.points[:, 2] == 0) and m.cells[0].type == "vertex"
        np.testing.assert_array_equal(m.point_data["id"], np.flatnonzero(act))
        np.testing.assert_array_equal(m.point_data["velocity"][:, :2], tr["velocity"][k][act])
        np.testing.assert_array_equal(m.point_data["orientation"], tr["orientation"][k][act])
        np.testing.assert_array_equal(m.point_data["semi_axes"][:, :2], tr["semi_axes"][act])
        np.testing.assert_array_equal(m.point_data["species"], tr["species"][act])
        walls = meshio.read(tmp_path / entries[2 * k + 1][2])
        assert [c.type for c in walls.cells] == ["line"] and entries[2 * k + 1][1] == "1"
        segment = walls.cell_data["segment"][0]
        assert sorted(set(segment.tolist())) == list(range(len(tr["walls/bulge"])))
        ends = walls.points[walls.cells[0].data][:, :, :2]  # (pieces, 2, 2)
        straight = np.flatnonzero(tr["walls/bulge"] == 0)
        for s in straight:  # a straight segment is one piece, from a to b as the frame has them
            (piece,) = np.flatnonzero(segment == s)
            np.testing.assert_array_equal(ends[piece], [tr["walls/a"][k][s], tr["walls/b"][k][s]])
        np.testing.assert_array_equal(walls.cell_data["material"][0], tr["walls/material"][segment])

def test_lammps_dump_opens_in_mdanalysis(trajectory, tmp_path):
    import MDAnalysis as mda

    path, tr = trajectory
    dump = tmp_path / "run.lammpstrj"
    assert cli.main(["export", str(path), "--format", "lammps-dump", "--out", str(dump)]) == 0
    dt = float(tr["time"][1] - tr["time"][0]) / float(tr["step"][1] - tr["step"][0])
    u = mda.Universe(str(dump), format="LAMMPSDUMP", lammps_coordinate_convention="unscaled", dt=dt)
    act = np.asarray(tr["active"], bool)
    assert len(u.trajectory) == tr["position"].shape[0] and len(u.atoms) == int(act.sum())
    np.testing.assert_array_equal(u.atoms.ids, np.flatnonzero(act) + 1)
    np.testing.assert_array_equal(u.atoms.types.astype(int), tr["species"][act] + 1)
    for k, ts in enumerate(u.trajectory):
        assert ts.data["step"] == tr["step"][k]
        origin = np.asarray(tr["config"]["domain_lo"])  # MDAnalysis puts the box's lower corner at 0
        np.testing.assert_allclose(ts.positions[:, :2], tr["position"][k][act] - origin, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(ts.velocities[:, :2], tr["velocity"][k][act], rtol=1e-5, atol=1e-9)


def test_export_refuses_what_it_cannot_write(trajectory, tmp_path, capsys):
    path, _ = trajectory
    assert cli.main(["export", str(path), "--format", "vtk", "--out", str(tmp_path / "x.vtu")]) == 2
    assert ".pvd" in capsys.readouterr().err
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    assert cli.main(["export", str(junk), "--format", "lammps-dump"]) == 2
    assert "junk.h5" in capsys.readouterr().err


@pytest.fixture(scope="module")
def trajectory_3d(tmp_path_factory):
    """Spheres falling in a box under a force-controlled lid (a moving plane), 4 frames."""
    path = tmp_path_factory.mktemp("export3d") / "run.h5"
    rng = np.random.default_rng(1)
    pos = np.stack([rng.uniform(0.003, 0.017, 8), rng.uniform(0.003, 0.017, 8), np.linspace(0.003, 0.02, 8)], axis=1)
    parts = dj.make_spheres(pos, 1e-3, material=[0, 1] * 4, active=[True] * 7 + [False])
    lid = dj.make_planes([[0, 0, 0.024]], [[0, 0, -1]], body=0)
    planes = dj.join_planes(dj.box_planes((0.0, 0.0, 0.0), (0.02, 0.02, 0.03), open_top=True), lid)
    bodies = dj.make_bodies([[0.01, 0.01, 0.024]], axis=[[0, 0, -1.0]], mass=[1e-3], load_values=[[1e-3]], servo_c=[0.05])
    params = dj.make_params(kn=1e3, mu=0.3, eps=0.5, n_materials=2, gravity=(0, 0, -9.81))
    cfg = dj.make_config(parts, 1e-5, (-1e-3,) * 3, (0.021, 0.021, 0.031), walls=planes)
    with TrajectoryWriter(path, parts, cfg, walls=planes, bodies=bodies) as w:
        res = dj.run(parts, params, cfg, 1200, walls=planes, bodies=bodies, callback=w.append, chunk_steps=400)
    return path, read_trajectory(path), res.state


def test_3d_trajectory_reads_back_and_exports(trajectory_3d, tmp_path, capsys):
    import MDAnalysis as mda

    path, tr, final = trajectory_3d
    assert tr["shape"] == "sphere" and tr["position"].shape == (4, 8, 3) and "orientation" not in tr
    np.testing.assert_array_equal(tr["position"][-1], np.asarray(final.particles.pos))
    np.testing.assert_array_equal(tr["planes/point"][-1], np.asarray(final.walls.point))
    np.testing.assert_array_equal(tr["bodies/force"][-1], np.asarray(final.bodies.force))
    lid_drop = tr["planes/point"][0, -1, 2] - tr["planes/point"][-1, -1, 2]
    assert lid_drop > 0  # the lid moved down
    pvd = tmp_path / "run.pvd"
    assert cli.main(["export", str(path), "--format", "vtk", "--out", str(pvd)]) == 0
    entries = [(d.get("part"), d.get("file")) for d in ET.parse(pvd).getroot().find("Collection")]
    assert len(entries) == 8
    act = np.asarray(tr["active"], bool)
    lo, hi = np.asarray(tr["config"]["domain_lo"]), np.asarray(tr["config"]["domain_hi"])
    for k in range(4):
        m = meshio.read(tmp_path / entries[2 * k][1])
        np.testing.assert_array_equal(m.points, tr["position"][k][act])
        np.testing.assert_array_equal(m.point_data["velocity"], tr["velocity"][k][act])
        pl = meshio.read(tmp_path / entries[2 * k + 1][1])
        which = pl.cell_data["plane"][0]
        assert sorted(which.tolist()) == list(range(6)) and [c.type for c in pl.cells] == ["polygon"]
        for cell, s in zip(pl.cells[0].data, which):  # each polygon lies in its plane, within the box
            corners = pl.points[cell]
            np.testing.assert_allclose((corners - tr["planes/point"][k][s]) @ tr["planes/normal"][s], 0.0, atol=1e-12)
            assert np.all(corners >= lo - 1e-12) and np.all(corners <= hi + 1e-12)
            assert len(corners) == 4
    dump = tmp_path / "run.lammpstrj"
    assert cli.main(["export", str(path), "--format", "lammps-dump", "--out", str(dump)]) == 0
    u = mda.Universe(str(dump), format="LAMMPSDUMP", lammps_coordinate_convention="unscaled", dt=tr["time"][1] / tr["step"][1])
    assert len(u.trajectory) == 4 and len(u.atoms) == 7
    for k, ts in enumerate(u.trajectory):
        np.testing.assert_allclose(ts.positions, tr["position"][k][act] - lo, rtol=1e-6, atol=1e-9)
    assert cli.main(["plot", str(path)]) == 2
    assert "export it" in capsys.readouterr().err


def test_turning_triangles_are_written_and_exported_per_frame(tmp_path):
    """A turntable of two triangles (a body turning at 5 rad/s about z): the trajectory holds
    each frame's turned edges and normals, and the VTK export draws each frame's triangles
    where they are."""
    h, spin = 0.02, 5.0
    table = dj.make_triangles([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]], [[0, 1, 2], [0, 2, 3]], body=0)
    bodies = dj.make_bodies([[0.0, 0.0, 0.0]], omega=[spin])
    parts = dj.make_spheres([[0.005, 0.0, 1.2e-3]], 1e-3)
    params = dj.make_params(kn=1e2, mu=0.5, eps=0.5, gravity=(0, 0, -9.81))
    cfg = dj.make_config(parts, 2e-5, (-h, -h, -0.005), (h, h, 0.01), walls=table)
    path = tmp_path / "table.h5"
    with TrajectoryWriter(path, parts, cfg, walls=table, bodies=bodies) as w:
        res = dj.run(parts, params, cfg, 1500, walls=table, bodies=bodies, callback=w.append, chunk_steps=500)
    tr = read_trajectory(path)
    assert tr["planes/edges"].shape == (4, 2, 2, 3) and tr["planes/normal"].shape == (4, 2, 3)  # the start and 3 chunks
    np.testing.assert_array_equal(tr["planes/edges"][-1], np.asarray(res.state.walls.edges))
    turn = spin * tr["time"][-1]
    c, s = np.cos(turn), np.sin(turn)
    turned = np.asarray(table.edges0) @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(tr["planes/edges"][-1], turned, atol=1e-12)
    pvd = tmp_path / "table.pvd"
    assert cli.main(["export", str(path), "--format", "vtk", "--out", str(pvd)]) == 0
    last = [d.get("file") for d in ET.parse(pvd).getroot().find("Collection")][-1]
    pl = meshio.read(tmp_path / last)
    corners = np.concatenate([tr["planes/point"][-1][:, None], tr["planes/point"][-1][:, None] + tr["planes/edges"][-1]],
                             axis=1)
    np.testing.assert_allclose(pl.points[pl.cells[0].data], corners, atol=1e-12)
