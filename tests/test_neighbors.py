"""Cell-list neighbour search against brute force; overflow, growth, skin and history."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.neighbors import brute_force_pairs, build_neighbors


def random_polydisperse(seed, n, phi, r_min=0.5e-3, ratio=2.0, n_pad=5):
    rng = np.random.default_rng(seed)
    r = rng.uniform(r_min, ratio * r_min, n)
    side = np.sqrt(np.sum(np.pi * r**2) / phi)
    pos = rng.uniform(0, side, (n, 2))
    active = np.ones(n + n_pad, bool)
    active[n:] = False
    pos = np.concatenate([pos, rng.uniform(0, side, (n_pad, 2))])
    r = np.concatenate([r, np.full(n_pad, r_min)])
    return pos, r, active, side


def slots_to_set(idx, n):
    idx = np.asarray(idx)
    return {(i, int(j)) for i in range(idx.shape[0]) for j in idx[i] if j < n}


@pytest.mark.parametrize("periodic", ["", "x", "xy"])
@pytest.mark.parametrize("phi", [0.3, 0.55, 0.85])
def test_cell_list_equals_brute_force(phi, periodic):
    pos, r, active, side = random_polydisperse(int(phi * 100), 600, phi)
    skin = 0.2e-3
    cell = 2 * r.max() + skin
    # put some particles exactly on cell edges and on the domain edge
    pos[:20, 0] = np.floor(pos[:20, 0] / cell) * cell
    pos[20:30, 1] = np.floor(pos[20:30, 1] / cell) * cell
    pos[30, 0] = 0.0
    pos[31, 1] = 0.0
    parts = dj.make_discs(pos, r, active=active)
    axes = {f"periodic_{a}": True for a in periodic}
    cfg = dj.make_config(parts, 1e-6, (0.0, 0.0), (side, side), skin=skin, **axes)
    truth = brute_force_pairs(pos, r, active, skin, periods=[side if a in periodic else None for a in "xy"])
    need = int(truth.sum(1).max())
    cfg = cfg.replace(max_neighbors=need + 2)
    idx, max_k = jax.jit(build_neighbors, static_argnums=1)(parts, cfg)
    n = len(r)
    assert int(max_k) == need
    assert slots_to_set(idx, n) == {(i, j) for i, j in zip(*np.nonzero(truth))}
    assert np.all(np.asarray(idx)[~active] == n)  # padding rows have no neighbours


def test_crowded_cells_are_read_whole():
    # Size ratio 12: the grid cell (2 r_max + skin) holds dozens of small discs; every pair is found.
    rng = np.random.default_rng(11)
    small = rng.uniform(0.25e-3, 0.35e-3, 2500)
    r = np.concatenate([np.full(6, 3e-3), small])
    side = 0.05
    pos = rng.uniform(0, side, (len(r), 2))
    parts = dj.make_discs(pos, r)
    cfg = dj.make_config(parts, 1e-6, (0.0, 0.0), (side, side), skin=0.2e-3)
    truth = brute_force_pairs(pos, r, np.ones(len(r), bool), cfg.skin)
    cfg = cfg.replace(max_neighbors=int(truth.sum(1).max()))
    nx, ny = cfg.grid_shape
    cells = np.clip((pos / cfg.cell_size).astype(int), 0, [nx - 1, ny - 1])
    assert np.bincount(cells[:, 0] + nx * cells[:, 1]).max() > 30
    idx, max_k = jax.jit(build_neighbors, static_argnums=1)(parts, cfg)
    assert slots_to_set(idx, len(r)) == {(i, j) for i, j in zip(*np.nonzero(truth))}


def clustered(n=40):
    rng = np.random.default_rng(3)
    pos = 0.01 + rng.uniform(-1e-3, 1e-3, (n, 2))
    return dj.make_discs(pos, 0.25e-3, vel=rng.normal(0, 0.01, (n, 2)))


def cluster_run(parts, rebuild_every=10, **cfg_kw):
    params = dj.make_params(kn=1e4, mu=0.3, eps=0.5, gravity=(0.0, -9.81))
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (0.0, 0.0), (0.02, 0.02), rebuild_every=rebuild_every, **cfg_kw)
    walls = dj.box_walls((0.0, 0.0), (0.02, 0.02))
    return parts, params, cfg, walls


def test_neighbor_overflow_raises_with_the_value_needed():
    parts, params, cfg, walls = cluster_run(clustered(), max_neighbors=4)
    with pytest.raises(dj.SimulationError, match="max_neighbors=4 but") as err:
        dj.run(parts, params, cfg, 100, walls=walls, max_overlap=10.0)
    need = err.value.needed["max_neighbors"]
    assert need > 4 and err.value.code & dj.ErrorCode.NEIGHBOR_OVERFLOW


def settle_obs(state, params):
    return {"pos": state.particles.pos, "wall_force": state.wall_force}


@pytest.mark.slow
def test_growth_gives_the_same_result_as_ample_capacity():
    # A loose cluster that compacts under gravity: the neighbour count grows during the run.
    rng = np.random.default_rng(5)
    pos = np.stack([rng.uniform(2e-3, 18e-3, 150), rng.uniform(1e-3, 19e-3, 150)], 1)
    keep = np.ones(150, bool)
    for i in range(150):  # thin out initial overlaps
        d = np.linalg.norm(pos[:i] - pos[i], axis=1)
        keep[i] = np.all(d[keep[:i]] > 0.8e-3)
    parts = dj.make_discs(pos[keep], 0.4e-3)
    parts, params, cfg, walls = cluster_run(parts, rebuild_every=4, max_neighbors=2)
    grown = dj.run(parts, params, cfg, 3000, walls=walls, observe=settle_obs, record_every=100, grow=True, chunk_steps=400)
    assert grown.config.max_neighbors > 2
    # Equal to round-off only: slot arrays of another width sum the same forces in another
    # order (a few 1e-12 m after 3000 steps of this chaotic packing).
    ample = dj.run(parts, params, cfg.replace(max_neighbors=16), 3000, walls=walls, observe=settle_obs, record_every=100)
    np.testing.assert_allclose(grown.records["pos"], ample.records["pos"], rtol=0, atol=1e-9)


def test_too_fast_particle_is_caught():
    # A disc falling freely under strong gravity soon moves more than skin/2 per rebuild.
    parts = dj.make_discs([[0.01, 0.018]], 0.5e-3)
    params = dj.make_params(kn=1e4, gravity=(0.0, -500.0))
    cfg = dj.make_config(parts, 1e-4, (0.0, 0.0), (0.02, 0.02), rebuild="fixed", rebuild_every=50, skin=0.2e-3)
    walls = dj.box_walls((0.0, 0.0), (0.02, 0.02))
    with pytest.raises(dj.SimulationError, match="SKIN_EXCEEDED") as err:
        dj.run(parts, params, cfg, 1000, walls=walls, allow_large_dt=True, chunk_steps=100)
    # the error holds the state at the start of the failing chunk: a run from it fails in that chunk
    last = err.value.state
    step = int(last.step)
    assert step % 100 == 0 and f"steps {step}..{step + 100}" in str(err.value) and not int(last.diag.flags)
    with pytest.raises(dj.SimulationError, match=f"steps {step}..{step + 100}"):
        dj.run(last, params, cfg, 100, allow_large_dt=True, chunk_steps=100)


def test_rebuild_keeps_the_tangential_spring_of_sustained_contacts():
    # A sheared, compressed bed: many sticking contacts with nonzero springs.
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(1), 120, (0.0, 0.0), 0.01, 0.8e-3, 1.2e-3, gap=0.0)
    parts = parts.replace(vel=parts.vel.at[:, 0].set(0.02 * parts.pos[:, 1] / 0.01))
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5, gravity=(0.0, -9.81))
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (0.011, 0.03), rebuild_every=10, skin=0.3e-3)
    res = dj.run(parts, params, cfg, 2000, walls=dj.box_walls((0.0, 0.0), (0.01, 0.03)))
    state = res.state
    before = pair_springs(state)
    assert sum(abs(v) > 0 for v in before.values()) > 50
    # scramble the slot order, then rebuild: every pair must keep its spring
    perm = np.random.default_rng(0).permuted(np.arange(cfg.max_neighbors)[None].repeat(state.particles.n, 0), axis=1)
    c = state.contacts
    shuffled = state.replace(contacts=c.replace(
        nbr_idx=jnp.take_along_axis(c.nbr_idx, jnp.asarray(perm), 1),
        nbr_xi=jnp.take_along_axis(c.nbr_xi, jnp.asarray(perm), 1)))
    after = pair_springs(jax.jit(dj.rebuild_state, static_argnums=1)(shuffled, cfg))
    for pair, xi in before.items():
        if xi != 0:  # a pair in contact (pairs merely within the skin may leave the list)
            assert after[pair] == xi


def pair_springs(state):
    idx, xi = np.asarray(state.contacts.nbr_idx), np.asarray(state.contacts.nbr_xi)
    n = idx.shape[0]
    return {(i, int(j)): float(x) for i in range(n) for j, x in zip(idx[i], xi[i]) if j < n}


@pytest.mark.slow
def test_adaptive_rebuild_follows_the_motion():
    """A falling, compacting bed: the fixed schedule misses contacts (flagged), the adaptive
    policy rebuilds when needed, and equals a rebuild every step to round-off."""
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(4), 100, (0.0, 0.0), 0.01, 0.8e-3, 1.2e-3, gap=0.3)
    params = dj.make_params(kn=1e4, mu=0.4, eps=0.4)
    dt = dj.stable_timestep(parts, params)
    walls = dj.box_walls((0.0, 0.0), (0.01, 0.03))
    base = dict(skin=0.2e-3, walls=walls)
    fixed = dj.make_config(parts, dt, (-1e-3, -1e-3), (0.011, 0.031), rebuild="fixed", rebuild_every=40, **base)
    with pytest.raises(dj.SimulationError, match="SKIN_EXCEEDED"):
        dj.run(parts, params, fixed, 4000, walls=walls)
    adaptive = fixed.replace(rebuild="adaptive")
    every = fixed.replace(rebuild_every=1)
    a = dj.run(parts, params, adaptive, 4000, walls=walls, observe=settle_obs, record_every=100)
    b = dj.run(parts, params, every, 4000, walls=walls, observe=settle_obs, record_every=100)
    np.testing.assert_allclose(a.records["pos"], b.records["pos"], rtol=0, atol=1e-9)
    n_rebuilds = int(a.state.diag.n_rebuilds)
    assert 10 < n_rebuilds < 4000 / 4  # it rebuilt, but far less often than every step


@pytest.mark.slow
def test_continuing_a_grown_state_under_another_config():
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(6), 64, (0.0, 0.0), 0.01, 1.2e-3, 1.2e-3, gap=0.0)
    params = dj.make_params(kn=1e4, mu=0.3, eps=0.5)
    walls = dj.box_walls((0.0, 0.0), (0.01, 0.02))
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (0.011, 0.021), max_neighbors=2, walls=walls)
    grown = dj.run(parts, params, cfg, 100, walls=walls, grow=True)
    assert grown.config.max_neighbors > 2
    # continue with the original (too small) config: refused with the value needed ...
    with pytest.raises(dj.SimulationError, match="max_neighbors=2 but"):
        dj.run(grown.state, params, cfg, 100)
    # ... or re-allocated to a config that fits, springs kept
    wide = cfg.replace(max_neighbors=grown.config.max_neighbors + 4)
    res = dj.run(grown.state, params, wide, 100)
    assert res.state.contacts.nbr_idx.shape[1] == wide.max_neighbors
