"""Ensembles as one vmap (issue 8): member by member equal to separate runs, failures named
by member, the same numbers sharded over 4 (host) devices; the statistics against scipy."""

import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest
import scipy.stats as ss

import dem_jax as dj
from dem_jax import ensemble
from dem_jax.measure import stats

HERE = os.path.dirname(__file__)


def members(m=4, n_max=40):
    """m small beds of different sizes in one box, padded to one N, and their config."""
    walls = dj.box_walls((0.0, 0.0), (0.01, 0.02))
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5)
    beds = [dj.generate.lattice_discs(jax.random.PRNGKey(k), n_max - 3 * k, (0.0, 0.0), 0.01, 0.8e-3, 1.2e-3, gap=0.05)
            for k in range(m)]
    beds = [ensemble.pad(b, n_max, park=(0.005, 0.019)) for b in beds]
    cfg = dj.make_config(beds[0], dj.stable_timestep(beds[0], params), (-1e-3, -1e-3), (0.011, 0.021), walls=walls,
                         rebuild="fixed", rebuild_every=10)
    singles = [dj.init_state(b, walls, params, cfg) for b in beds]
    state, cfg = ensemble.stack(singles, cfg)
    return state, cfg, params, singles


def obs(state, params):
    return dj.measure.kinetic_energy(state)


@pytest.mark.slow
def test_vmapped_ensemble_equals_separate_runs():
    state, cfg, params, singles = members()
    final, rec, flags = ensemble.run_ensemble(state, params, cfg, 400, observe=obs, record_every=100)
    assert rec.shape == (4, 4) and np.all(flags == 0)
    for k, s in enumerate(singles):
        s = dj.resize(s, cfg)
        one, one_rec = jax.jit(lambda x: dj.rollout(x, params, cfg, 400, observe=obs, record_every=100))(s)
        np.testing.assert_allclose(np.asarray(final.particles.pos[k]), np.asarray(one.particles.pos), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(np.asarray(rec[k]), np.asarray(one_rec), rtol=1e-10)
    # padding rows never move
    assert np.all(np.asarray(final.particles.pos[3, -9:]) == np.array([0.005, 0.019]))


@pytest.mark.slow
def test_failed_members_are_named_by_index():
    state, cfg, params, _ = members()
    vel = state.particles.vel.at[2, 0].set(np.array([0.0, 50.0]))  # member 2 shoots a disc out of the box
    state = state.replace(particles=state.particles.replace(vel=vel))
    with pytest.raises(dj.SimulationError, match=r"members \[2\]"):
        ensemble.run_ensemble(state, params, cfg, 200)
    _, _, flags = ensemble.run_ensemble(state, params, cfg, 200, check=False)
    assert flags[2] != 0 and np.all(flags[[0, 1, 3]] == 0)


@pytest.mark.slow
def test_sharded_over_four_devices_gives_the_same_numbers(tmp_path):
    code = textwrap.dedent(f"""
        import os, sys
        os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
        import jax
        jax.config.update("jax_enable_x64", True)
        import numpy as np
        sys.path.insert(0, {HERE!r})
        from test_ensemble import members, obs
        from dem_jax import ensemble
        assert len(jax.devices()) == 4
        state, cfg, params, _ = members()
        sharded, rs, _ = ensemble.run_ensemble(state, params, cfg, 400, observe=obs, record_every=100)
        assert len(sharded.particles.pos.sharding.device_set) == 4
        plain, rp, _ = ensemble.run_ensemble(state, params, cfg, 400, observe=obs, record_every=100, devices=jax.devices()[:1])
        np.testing.assert_allclose(np.asarray(sharded.particles.pos), np.asarray(plain.particles.pos), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(np.asarray(rs), np.asarray(rp), rtol=1e-10)
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-3000:]


def test_statistics_match_scipy():
    rng = np.random.default_rng(3)
    a = rng.normal(100.0, 8.0, 46)
    b = a - rng.normal(9.0, 4.0, 46)
    s = stats.summarize(a)
    lo, hi = ss.t.interval(0.95, len(a) - 1, loc=a.mean(), scale=ss.sem(a))
    assert s.lo == pytest.approx(lo, rel=1e-12) and s.hi == pytest.approx(hi, rel=1e-12)
    assert s.sem == pytest.approx(ss.sem(a), rel=1e-12)
    test = stats.paired_t_test(a, b)
    ref = ss.ttest_rel(a, b)
    assert test.t == pytest.approx(ref.statistic, rel=1e-12)
    assert test.p == pytest.approx(ref.pvalue, rel=1e-9)
    c = a[:5] + rng.normal(0, 1, 5)  # few members: the t tails matter
    assert stats.paired_t_test(a[:5], c).p == pytest.approx(ss.ttest_rel(a[:5], c).pvalue, rel=1e-9)
    assert stats.summarize(a[:3]).hi == pytest.approx(ss.t.interval(0.95, 2, loc=a[:3].mean(), scale=ss.sem(a[:3]))[1], rel=1e-12)
    with pytest.raises(ValueError, match="pair up"):
        stats.paired_t_test(a, b[:-1])
    with pytest.raises(ValueError, match=">= 2 finite"):
        stats.summarize([1.0])
