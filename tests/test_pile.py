"""A settled pile: the walls carry the whole weight."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj


def wall_load(state, params):
    return {"f": jnp.sum(state.wall_force, axis=0), "ke": dj.measure.kinetic_energy(state)}


@pytest.mark.slow
def test_settled_pile_wall_forces_equal_weight():
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(2), 150, (0.0, 0.0), 0.02, 0.75e-3, 1.5e-3)
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.3)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (0.021, 0.031), rebuild_every=10, skin=0.4e-3)
    walls = dj.box_walls((0.0, 0.0), (0.02, 0.03))
    res = dj.run(parts, params, cfg, 30_000, walls=walls, observe=wall_load, record_every=100)
    weight = float(np.sum(parts.mass)) * 9.81
    last = slice(-50, None)  # the last 5000 steps
    assert np.mean(res.records["ke"][last]) < 1e-6 * weight * 0.01  # settled: KE < 1e-6 of lifting the bed by 1 cm
    fy = np.mean(res.records["f"][last, 1])
    assert -fy == pytest.approx(weight, rel=0.005)
    assert abs(np.mean(res.records["f"][last, 0])) < 0.005 * weight  # side walls balance
