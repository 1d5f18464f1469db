"""Energy and momentum conservation with eps = 1, mu = 0, no gravity."""

import jax
import numpy as np
import pytest

import dem_jax as dj
from dem_jax import measure


def gas(n=500, walls=True, seed=0):
    key = jax.random.PRNGKey(seed)
    side = 0.05
    parts = dj.generate.lattice_discs(key, n, (0.0, 0.0), side, 0.75e-3, 1.5e-3)
    v = np.asarray(jax.random.normal(jax.random.PRNGKey(seed + 1), (n, 2))) * 0.05
    w = np.asarray(jax.random.normal(jax.random.PRNGKey(seed + 2), (n,))) * 20.0
    parts = parts.replace(vel=parts.vel + v, omega=parts.omega + w)
    height = float(np.max(parts.pos[:, 1])) + 1e-3
    params = dj.make_params(kn=1e5, mu=0.0, eps=1.0, gravity=(0.0, 0.0))
    dt = dj.stable_timestep(parts, params, steps_per_collision=40)
    lo, hi = (-1e-3, -1e-3), (side + 1e-3, height + 1e-3)
    cfg = dj.make_config(parts, dt, lo, hi, rebuild_every=10, max_neighbors=8)
    wall = dj.box_walls((0.0, 0.0), (side, height)) if walls else dj.no_walls()
    if not walls:  # no walls: a big domain the gas cannot leave in the test's time
        cfg = dj.make_config(parts, dt, (-0.05, -0.05), (side + 0.05, height + 0.05), rebuild_every=10)
    return parts, wall, params, cfg


def energies(state, params, config):
    return {
        "kin": measure.kinetic_energy(state),
        "el": measure.elastic_energy(state, params, config),
        "p": measure.momentum(state),
        "contacts": measure.coordination(state, config),
    }


@pytest.fixture(scope="module")
def boxed_run():
    parts, walls, params, cfg = gas(walls=True)
    obs = jax.tree_util.Partial(energies, config=cfg)
    res = dj.run(parts, params, cfg, 10_000, walls=walls, observe=obs, record_every=100)
    return res


def test_energy_drift_below_0_1_percent(boxed_run):
    rec = boxed_run.records
    total = rec["kin"] + rec["el"]
    assert np.max(rec["contacts"]) > 0  # collisions happened
    drift = np.max(np.abs(total - total[0])) / total[0]
    assert drift < 1e-3


def test_momentum_conserved_without_walls():
    parts, walls, params, cfg = gas(walls=False, n=300)
    obs = jax.tree_util.Partial(energies, config=cfg)
    res = dj.run(parts, params, cfg, 2_000, walls=walls, observe=obs, record_every=100)
    p = res.records["p"]
    scale = float(np.sum(np.asarray(parts.mass) * np.linalg.norm(np.asarray(parts.vel), axis=1)))
    assert np.max(np.abs(p - p[0])) / scale < 1e-13
    assert np.sum(res.records["contacts"]) > 0
