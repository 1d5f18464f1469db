"""Checkpoint and resume: a run stopped, saved, loaded and continued equals the run that
never stopped, bit for bit (for each contact model: their parameters and histories differ; in
2-D, and in 3-D with planes, triangles, a periodic axis and a moving lid)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.io.checkpoint import load_checkpoint, save_checkpoint


def scene(model="linear"):
    """A bed with friction (tangential history) in a box with a moving, force-controlled lid."""
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(5), 60, (0.0, 0.0), 0.01, 0.8e-3, 1.2e-3, gap=0.02)
    lid = dj.make_walls([[0.0, 0.012]], [[0.01, 0.012]], body=0)
    walls = dj.join_walls(dj.box_walls((0.0, 0.0), (0.01, 0.02), open_top=True), lid)
    bodies = dj.make_bodies([[0.005, 0.012]], axis=[[0.0, -1.0]], mass=[0.01], load_values=[[0.5]], servo_c=[1.0],
                            vel=[[0.01, 0.0]])
    extra = {"mu_r": 0.1} if model == "linear-rolling" else {}
    params = dj.make_params(model, kn=1e4, mu=0.5, eps=0.4, **extra)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (0.011, 0.021), walls=walls,
                         contact_model=model)
    return parts, walls, bodies, params, cfg


@pytest.mark.parametrize("dim, model", [(2, "linear"), (2, "linear-rolling"), (3, "linear-rolling"),
                                        pytest.param(3, "hertz", marks=pytest.mark.slow)])
def test_resume_from_checkpoint_is_bit_identical(tmp_path, dim, model):
    parts, walls, bodies, params, cfg = scene(model) if dim == 2 else scene_3d(model)
    n = 4000 if dim == 2 else 2000
    whole = dj.run(parts, params, cfg, n, walls=walls, bodies=bodies, chunk_steps=n // 4)
    half = dj.run(parts, params, cfg, n // 2, walls=walls, bodies=bodies, chunk_steps=n // 4)
    path = tmp_path / "run.h5"
    save_checkpoint(path, half.state, half.config, params)
    state, config, p = load_checkpoint(path)
    assert config == half.config
    rest = dj.run(state, p, config, n // 2, chunk_steps=n // 4)
    a, b = whole.state, rest.state
    springs = a.contacts.nbr_xi if dim == 2 else a.contacts.wall_xi  # the bed's, the floor's
    assert int(b.step) == n and float(jnp.max(jnp.abs(springs))) > 0  # springs carry history
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_checkpoint_write_is_atomic_and_bad_files_are_refused(tmp_path, monkeypatch):
    parts, walls, bodies, params, cfg = scene()
    state = dj.init_state(parts, walls, params, cfg, bodies)
    path = tmp_path / "run.h5"
    save_checkpoint(path, state, cfg)
    before = path.read_bytes()
    # a write that dies half way leaves the old checkpoint as it was, and no stray file
    import dem_jax.io.checkpoint as ck

    def boom(group, obj):
        group.create_dataset("partial", data=np.zeros(3))
        raise KeyboardInterrupt

    monkeypatch.setattr(ck, "_write", boom)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, state, cfg)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]
    monkeypatch.undo()
    assert load_checkpoint(path)[2] is None
    bad = tmp_path / "bad.h5"
    bad.write_text("not hdf5")
    with pytest.raises(ValueError, match="not a readable HDF5"):
        load_checkpoint(bad)
    import h5py

    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.attrs["format"] = "something else"
    with pytest.raises(ValueError, match="not a dem-jax checkpoint"):
        load_checkpoint(tmp_path / "other.h5")


def scene_3d(model):
    """Spheres with friction in a box of planes whose floor is a mesh of triangles, periodic in
    y, under a moving, force-controlled lid."""
    parts = dj.generate.lattice_spheres(jax.random.PRNGKey(6), 40, (0.0, 0.0, 0.0), 0.01, 0.8e-3, 1.2e-3)
    floor = dj.walls.planes.box_triangles((0.0, 0.0, 0.0), (0.01, 0.01, 0.02), open_top=True)
    lid = dj.make_planes([[0.0, 0.0, 0.012]], [[0.0, 0.0, -1.0]], body=0)
    walls = dj.join_planes(floor, lid)
    bodies = dj.make_bodies([[0.005, 0.005, 0.012]], axis=[[0.0, 0.0, -1.0]], mass=[0.01], load_values=[[0.05]],
                            servo_c=[1.0], vel=[[0.01, 0.0, 0.0]])
    extra = {"mu_r": 0.1} if model == "linear-rolling" else {}
    stiff = {"youngs": 1e6} if model == "hertz" else {"kn": 1e2}
    params = dj.make_params(model, mu=0.5, eps=0.4, gravity=(0.0, 0.0, -9.81), **stiff, **extra)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params, 25, impact_speed=1.0), (-1e-3, 0.0, -1e-3),
                         (0.011, 0.01, 0.021), walls=walls, contact_model=model, periodic_y=True, max_neighbors=16)
    return parts, walls, bodies, params, cfg


@pytest.mark.slow  # compile-heavy (two 3-D runs and their resumes)
def test_a_3d_checkpoint_of_version_4_loads_with_its_springs(tmp_path):
    """Version 4 kept 3-D springs in the (N, K) slots, each pair in both rows (row j holding
    minus row i's spring); loaded, its pairs and springs are the pair list's, and the run goes
    on as from a current file."""
    import h5py

    parts = dj.generate.lattice_spheres(jax.random.PRNGKey(7), 60, (0.0, 0.0, 0.0), 0.004, 0.8e-3, 1.2e-3)
    spin = np.random.default_rng(1).normal(0.0, 50.0, (60, 3))
    parts = parts.replace(omega=jnp.asarray(spin), pos=parts.pos + 6e-4)
    walls = dj.box_planes((0.0, 0.0, 0.0), (0.0052, 0.0052, 0.02), open_top=True)
    params = dj.make_params(kn=1e2, mu=0.5, eps=0.4, gravity=(0.0, 0.0, -9.81))
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params, 25), (-1e-3,) * 3, (0.007, 0.007, 0.021), walls=walls,
                         max_neighbors=16)
    half = dj.run(parts, params, cfg, 4000, walls=walls)
    c = half.state.contacts
    n, k = c.nbr_idx.shape
    idx, pi, pj, xi = (np.asarray(v) for v in (c.nbr_idx, c.pair_i, c.pair_j, c.pair_xi))
    real = pi < n
    assert real.sum() > 10 and np.abs(xi[real]).max() > 0
    slots = np.zeros((n, k, 3))
    for i, j, x in zip(pi[real], pj[real], xi[real]):
        slots[i, list(idx[i]).index(j)] = x
        slots[j, list(idx[j]).index(i)] = -x
    new, old = tmp_path / "new.h5", tmp_path / "old.h5"
    save_checkpoint(new, half.state, half.config, params)
    save_checkpoint(old, half.state, half.config, params)
    with h5py.File(old, "r+") as f:
        f.attrs["version"] = 4
        g = f["state/contacts"]
        for name in ("pair_i", "pair_j", "pair_xi", "nbr_xi"):
            del g[name]
        g["nbr_xi"] = slots
        del f["state/diag/max_pairs"]
    state, config, p = load_checkpoint(old)
    m = int(real.sum())
    np.testing.assert_array_equal(np.asarray(state.contacts.pair_i), pi[:m])
    np.testing.assert_array_equal(np.asarray(state.contacts.pair_j), pj[:m])
    np.testing.assert_array_equal(np.asarray(state.contacts.pair_xi), xi[:m])
    a = dj.run(state, p, config, 1000).state
    b = dj.run(*load_checkpoint(new)[:1], params, config, 1000).state
    np.testing.assert_allclose(np.asarray(a.particles.pos), np.asarray(b.particles.pos), rtol=0, atol=1e-12)
