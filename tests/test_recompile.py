"""New parameter values never recompile; vmap over parameters equals a loop."""

import jax
import jax.numpy as jnp
import numpy as np

import dem_jax as dj

TRACES = {"n": 0}


def counting_observe(state, params):
    TRACES["n"] += 1  # runs once per trace, never per call
    return dj.measure.kinetic_energy(state)


def small_bed():
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(0), 60, (0.0, 0.0), 0.01, 0.8e-3, 1.2e-3)
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (0.011, 0.02), rebuild="fixed", rebuild_every=5, skin=0.3e-3)
    return parts, dj.box_walls((0.0, 0.0), (0.01, 0.02)), params, cfg


def test_changing_mu_and_eps_does_not_retrace():
    parts, walls, params, cfg = small_bed()
    TRACES["n"] = 0
    results = []
    for mu, eps in [(0.5, 0.5), (0.2, 0.9), (0.8, 0.3), (0.0, 1.0)]:
        p = dj.make_params(kn=1e4, mu=mu, eps=eps)
        results.append(dj.run(parts, p, cfg, 200, walls=walls, observe=counting_observe, record_every=50).records)
    assert TRACES["n"] == 1
    assert not np.allclose(results[0], results[1])  # the parameters did take effect


def test_vmap_over_parameters_equals_a_loop():
    parts, walls, params, cfg = small_bed()
    state0 = jax.jit(dj.init_state, static_argnums=3)(parts, walls, params, cfg)

    def final_ke(mu, eps):
        p = params.replace(mu=jnp.full((1, 1), mu), eps=jnp.full((1, 1), eps),
                           mu_wall=jnp.full((1, 1), mu), eps_wall=jnp.full((1, 1), eps))
        s, _ = dj.rollout(state0, p, cfg, 100)
        return dj.measure.kinetic_energy(s)

    mus = jnp.array([0.1, 0.3, 0.5, 0.7])
    epss = jnp.array([0.2, 0.4, 0.6, 0.9])
    batched = jax.jit(jax.vmap(final_ke))(mus, epss)
    looped = jnp.stack([jax.jit(final_ke)(m, e) for m, e in zip(mus, epss)])
    np.testing.assert_allclose(batched, looped, rtol=1e-10)
