"""Derivative estimators of an ensemble mean: unbiased on a smooth problem with a known
derivative, the smoothed one's variance falling like 1 / (members x perturbations), the
windowed one converging to the exact response of a resting contact as its window grows,
and bad requests refused with the parameter's name."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from calibration import estimators as est
from calibration.transforms import ParameterSpace

SPACE = ParameterSpace.of(["mu", "eps"])
THETA = {"mu": 0.7, "eps": 0.4}


def outcome(v, member):
    """A smooth two-output 'run' whose member-to-member variation is (a, b, c)."""
    a, b, c = member[0], member[1], member[2]
    return jnp.stack([jnp.sin(a * v["mu"]) + b * v["eps"] ** 2, v["mu"] * v["eps"] + c])


def members(m, seed=0):
    return jnp.asarray(np.random.default_rng(seed).uniform([0.5, -1.0, -1.0], [2.0, 1.0, 1.0], (m, 3)))


def exact(mem):
    a, b = np.asarray(mem[:, 0]), np.asarray(mem[:, 1])
    mu, eps = THETA["mu"], THETA["eps"]
    return np.array([[np.mean(a * np.cos(a * mu)), np.mean(2 * b * eps)], [eps, mu]])


def test_each_estimator_is_unbiased_on_a_smooth_problem():
    mem = members(16)
    want = exact(mem)
    fd = est.finite_differences(outcome, SPACE, THETA, mem, rel_step=0.01)
    assert np.max(np.abs(fd.jacobian - want)) < 1e-4 and fd.runs == 5
    rev = est.tangent(outcome, SPACE, THETA, mem, mode="reverse")
    np.testing.assert_allclose(rev.jacobian, want, rtol=1e-12, atol=1e-14)
    fwd = est.tangent(outcome, SPACE, THETA, mem)
    np.testing.assert_allclose(fwd.jacobian, want, rtol=1e-12, atol=1e-14)
    win = est.windowed(outcome, SPACE, THETA, mem)
    np.testing.assert_allclose(win.jacobian, want, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(rev.mean, np.asarray(jnp.mean(jnp.stack([outcome(THETA, m) for m in mem]), 0)),
                               rtol=1e-12)
    spread = []
    for regression in (False, True):
        sm = est.smoothed(outcome, SPACE, THETA, mem, perturbations=64, rel_sigma=0.05, regression=regression)
        z = np.abs(sm.jacobian - want) / sm.stderr
        assert np.all(z < 4), (regression, z)
        spread.append(sm.stderr)
    assert np.all(spread[1] <= spread[0])  # the regression removes the perturbations' cross terms


def test_smoothed_variance_falls_like_one_over_members_times_perturbations():
    def spread(m, k):
        mem = members(m, seed=1)
        runs = [est.smoothed(outcome, SPACE, THETA, mem, perturbations=k, seed=s).jacobian for s in range(40)]
        return np.var(np.stack(runs), axis=0, ddof=1).mean()

    base = spread(8, 4)
    for m, k in ((8, 16), (32, 4)):
        ratio = base / spread(m, k)
        assert 2.5 < ratio < 6.5, (m, k, ratio)  # 4 expected


def resting_disc():
    parts = dj.make_discs([[0.0, 0.999e-3]], 1e-3, density=2500.0)
    walls = dj.make_walls([[-0.01, 0.0]], [[0.01, 0.0]])
    params = dj.make_params(kn=1e3, mu=0.5, eps=0.3)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-0.02, -0.01), (0.02, 0.01), walls=walls,
                         rebuild="fixed", rebuild_every=10)
    res = dj.run(parts, params, cfg, 3000, walls=walls)
    return res.state, params, res.config, float(parts.mass[0]) * 9.81


@pytest.mark.slow
def test_windowed_tangents_reach_the_static_response_as_the_window_grows():
    """A disc resting on a floor: its overlap is m g / kn, so d overlap / d kn = -m g / kn^2;
    a window shorter than the contact's relaxation sees its transient instead."""
    state, params, cfg, weight = resting_disc()
    space = ParameterSpace.of(["kn"])

    def window(steps):
        def run(v, start):
            p = params.replace(kn=v["kn"], kt=2.0 / 7.0 * v["kn"])
            def overlap(s, _):
                return 1e-3 - s.particles.pos[0, 1]
            return dj.rollout(start, p, cfg, steps, observe=overlap, record_every=10)[1][steps // 20:].mean()
        return run

    starts = dj.ensemble.stack([state] * 2, cfg)[0]
    want = -weight / 1e3**2
    long = est.windowed(window(2000), space, {"kn": 1e3}, starts).jacobian[0, 0]
    short = est.windowed(window(20), space, {"kn": 1e3}, starts).jacobian[0, 0]
    assert abs(long / want - 1) < 1e-6 and abs(short / want - 1) > 0.1  # a 20-step window sees the transient


@pytest.mark.parametrize("call, needle", [
    (lambda: est.finite_differences(outcome, SPACE, {"mu": 0.7, "eps": 0.98}, members(2)), "eps: the finite-difference"),
    (lambda: est.smoothed(outcome, SPACE, {"mu": 0.7, "eps": 0.9}, members(2)), "eps: the smoothing (rel_sigma=0.05, cut at 3.0 sigma) reaches 0.765 .. 1.035"),
    (lambda: est.smoothed(outcome, SPACE, {"mu": 0.7}, members(2)), "no value for parameter(s) ['eps']"),
    (lambda: est.tangent(lambda v, m: jnp.sin(v["mu"]) + m[0], SPACE, THETA, members(2)),
     "does not depend on ['eps']"),
    (lambda: est.finite_differences(lambda v, m: (v["mu"] * m[0], jnp.int32(16)), SPACE, THETA, members(2)),
     "runs failed with <ErrorCode.NAN: 16>"),
    (lambda: est.finite_differences(outcome, SPACE, {"mu": -0.1, "eps": 0.5}, members(2)), "mu: value -0.1"),
])
def test_bad_requests_are_refused_with_the_parameter(call, needle):
    with pytest.raises((ValueError, RuntimeError)) as e:
        call()
    assert needle in str(e.value)


def _gas():
    """30 discs, eps = 1, mu = 0, no gravity, in a box: a chaotic billiard."""
    rng = np.random.default_rng(0)
    pos = np.stack(np.meshgrid(np.linspace(0.003, 0.027, 6), np.linspace(0.003, 0.027, 5)), -1).reshape(-1, 2)
    parts = dj.make_discs(pos, 1e-3, vel=rng.normal(0, 0.2, (30, 2)))
    walls = dj.box_walls((0.0, 0.0), (0.03, 0.03))
    params = dj.make_params(kn=1e5, mu=0.0, eps=1.0, gravity=(0.0, 0.0))
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (0.031, 0.031), walls=walls,
                         rebuild="fixed", rebuild_every=10, skin=3e-3)
    return dj.run(parts, params, cfg, 2000, walls=walls).state, params, cfg


@pytest.mark.slow
def test_leading_lyapunov_exponent_matches_the_separation_of_two_nearby_runs():
    state, params, cfg = _gas()
    ly = est.lyapunov_exponents(state, params, cfg, directions=2, blocks=30, block_steps=100)
    lead = ly["per_step"].max()
    assert ly["unstable"] >= 1 and lead > 5 * ly["stderr_per_step"].max()
    advance = jax.jit(lambda s: dj.rollout(s, params, cfg, 100)[0])
    tau, length = 25 * float(cfg.dt), float(state.particles.radius.mean())
    z0 = est._dynamic(state, tau, length)
    slopes = []
    for seed in range(3):  # brute force: two runs 1e-10 apart, the log of their distance against time
        d = np.random.default_rng(seed).standard_normal(z0.shape[0])
        a, b = state, est._with_dynamic(state, z0 + 1e-10 * d / np.linalg.norm(d), tau, length)
        logs = []
        for _ in range(40):
            a, b = advance(a), advance(b)
            logs.append(np.log(float(jnp.linalg.norm(est._dynamic(a, tau, length) - est._dynamic(b, tau, length)))))
        logs = np.array(logs)
        grown = np.flatnonzero(logs < np.log(1e-5))
        grown = grown[grown >= 5]  # past the alignment, before saturation
        slopes.append(np.polyfit(100.0 * (grown + 1), logs[grown], 1)[0])
    assert abs(np.mean(slopes) / lead - 1) < 0.25, (slopes, lead)


@pytest.mark.slow  # long; the default suite keeps the module's other checks
def test_a_resting_disc_has_no_unstable_direction():
    state, params, cfg, _ = resting_disc()
    ly = est.lyapunov_exponents(state, params, cfg, directions=3, blocks=21, block_steps=100)
    assert ly["unstable"] == 0
