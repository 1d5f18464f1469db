"""The shear tester scenario: force bookkeeping, the frictionless limit, monotonic friction,
the averaging windows, the finite gradient memory and the samples on several devices."""

import dataclasses
import pathlib
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dem_jax.scenarios import shear_tester as st
from dem_jax.simulate import rollout

SMALL = st.ShearTester(n_particles=100, width=0.02, stage_shear=0.4e-3, prep_time=0.015, loads=(200.0, 100.0))


@pytest.fixture(scope="module")
def prepared():
    states, config = st.prepare_ensemble(SMALL, [jax.random.key(3), jax.random.key(4)])
    return states, config


def _runs(prepared, **mus):
    states, config = prepared
    params = st.tester_params(SMALL, **mus, dtype=states.particles.pos.dtype)
    fin, rec = jax.jit(jax.vmap(lambda s: st.shear_run(SMALL, s, params, config)))(states)
    assert int(np.max(np.asarray(fin.diag.flags))) == 0
    return fin, {k: np.asarray(v) for k, v in rec.items()}


def _stage_means(x):
    per = SMALL.steps_per_stage // SMALL.record_every
    x = x.reshape(x.shape[:-1] + (len(SMALL.loads), per))
    return x[..., per // 2:].mean(-1)


def test_frictionless_sample_needs_no_shear_force_and_carries_the_load(prepared):
    _, rec = _runs(prepared, mu=0.0, mu_wall=0.0)
    nu = np.asarray(st.effective_friction(SMALL, jnp.asarray(rec["shear"]), jnp.asarray(rec["normal"])))
    assert np.all(np.abs(nu) < 0.02), nu
    # no friction on the side walls: the plate carries what the lid pushes plus the weight,
    # and the lid passes on the applied load less its damping and inertia (it still descends
    # while the frictionless sample compacts): m s'' = load - c s' - F along its axis (down)
    states, _ = prepared
    weight = 9.81 * np.asarray(states.particles.mass).sum(1)
    plate_n = -_stage_means(rec["plate"][..., 1])
    lid_n = _stage_means(rec["normal"])
    np.testing.assert_allclose(plate_n, lid_n + weight[:, None], rtol=0.01)
    dt_rec = SMALL.record_every * SMALL.dt
    v = np.gradient(-rec["lid_y"], dt_rec, axis=-1)
    a = np.gradient(v, dt_rec, axis=-1)
    servo_c = float(st._geometry(SMALL)[1].servo_c[1])
    balance = np.asarray(SMALL.loads) - servo_c * _stage_means(v) - SMALL.lid_mass * _stage_means(a)
    np.testing.assert_allclose(lid_n, balance, rtol=0.01)
    np.testing.assert_allclose(lid_n, np.broadcast_to(SMALL.loads, lid_n.shape), rtol=0.25)


def test_shear_force_is_balanced_by_plate_friction(prepared):
    _, rec = _runs(prepared, mu=0.7)
    shear = _stage_means(rec["shear"])
    plate_t = _stage_means(rec["plate"][..., 0])
    # non-trivial: the consolidated first state always carries shear (after the unload step a
    # 100-disc sample may dilate and carry little in its short window; that depends on the
    # particle set down to round-off)
    assert np.all(shear[:, 0] > 0.05 * SMALL.loads[0])
    # the sample's momentum barely changes: drive force = plate friction on average
    np.testing.assert_allclose(shear, plate_t, atol=0.03 * max(SMALL.loads))


@pytest.mark.slow  # long; the default suite keeps the module's other checks
def test_effective_friction_grows_with_friction(prepared):
    def nu(mu):
        rec = _runs(prepared, mu=mu)[1]
        return np.asarray(st.effective_friction(SMALL, jnp.asarray(rec["shear"]), jnp.asarray(rec["normal"]))).mean(0)

    lo, hi = nu(0.3), nu(1.0)
    assert hi[0] > lo[0] + 0.05, (lo, hi)
    assert np.all(hi < 1.0 + 0.3) and np.all(lo > 0)


def test_smooth_window_converges_to_the_plain_one():
    rng = np.random.default_rng(0)
    per = SMALL.steps_per_stage // SMALL.record_every
    shear = jnp.asarray(100 + 20 * rng.standard_normal(per * len(SMALL.loads)))
    normal = jnp.asarray(200 + 5 * rng.standard_normal(per * len(SMALL.loads)))
    plain = np.asarray(st.effective_friction(SMALL, shear, normal))
    gaps = [np.max(np.abs(np.asarray(st.effective_friction(SMALL, shear, normal, smooth=s)) - plain))
            for s in (0.1, 0.02, 1e-4)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 1e-6
    w = np.asarray(st.stage_weights(SMALL, 0.05))
    np.testing.assert_allclose(w.sum(1), 1.0, rtol=1e-6)


@pytest.mark.slow
def test_gradient_memory_keeps_the_forward_run_and_bounds_the_tangent(prepared):
    states, config = prepared
    state = jax.tree_util.tree_map(lambda a: a[0], states)

    def shear_after(mu, memory):
        params = st.tester_params(SMALL, mu=mu, dtype=state.particles.pos.dtype)
        _, rec = rollout(state, params, config, 400, observe=st.shear_observe, record_every=SMALL.record_every,
                         gradient_memory=memory)
        return rec["shear"]

    mu = jnp.asarray(0.6, state.particles.pos.dtype)
    exact = jax.jit(lambda m: jax.jvp(lambda x: shear_after(x, None), (m,), (jnp.ones_like(m),)))(mu)
    long = jax.jit(lambda m: jax.jvp(lambda x: shear_after(x, 1e12), (m,), (jnp.ones_like(m),)))(mu)
    short = jax.jit(lambda m: jax.jvp(lambda x: shear_after(x, 20.0), (m,), (jnp.ones_like(m),)))(mu)
    # the same forward run (to round-off: a different compiled program may fuse differently)
    np.testing.assert_allclose(np.asarray(short[0]), np.asarray(exact[0]), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(long[1]), np.asarray(exact[1]), rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(exact[1]))))
    assert np.all(np.isfinite(np.asarray(short[1])))
    assert not np.allclose(np.asarray(short[1]), np.asarray(exact[1]))


@pytest.mark.parametrize("field, value", [("width", -1.0), ("loads", (100.0, -5.0)), ("settle_fraction", 0.0),
                                          ("gap", 1e-3), ("eps", 1.5)])
def test_bad_tester_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(SMALL, **{field: value})


def test_unsettled_preparation_is_an_error():
    with pytest.raises(ValueError, match="increase prep_time"):
        st.prepare(dataclasses.replace(SMALL, prep_time=5e-4), jax.random.key(0))


@pytest.mark.slow
def test_members_sharded_over_two_devices_give_one_devices_numbers():
    # Two CPU devices: the model shards its members; nu agrees with one device's, and the
    # retry after an overflow regroups the samples unchanged.
    code = textwrap.dedent(f"""
        import sys
        from dem_jax.ensemble import use_cpu_cores
        assert use_cpu_cores(2) == 2
        import jax
        jax.config.update("jax_enable_x64", True)
        import numpy as np
        sys.path.insert(0, {str(pathlib.Path(__file__).parent)!r})
        from test_shear_tester import SMALL
        from calibration.shear import ShearModel
        from calibration.transforms import ParameterSpace
        keys = [jax.random.key(i) for i in range(2)]
        space = ParameterSpace.of(("mu",))
        model = ShearModel(SMALL, keys, space)
        assert len(model.states.particles.pos.sharding.device_set) == 2
        u = space.to_unconstrained({{"mu": 0.5}})
        sharded = model.predict(u).outcomes
        one = jax.device_put(model.states, jax.devices()[0])
        plain = np.asarray(model._predict(one, jax.numpy.asarray(u))[0])
        np.testing.assert_allclose(sharded, plain, rtol=1e-9)
        from calibration.shear import _resize_all
        grown = _resize_all(model.states, model.config.replace(max_neighbors=model.config.max_neighbors + 4))
        assert np.array_equal(np.asarray(grown.particles.pos), np.asarray(one.particles.pos))
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-3000:]
