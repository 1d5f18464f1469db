"""A disc on an incline: sticking, sliding at g (sin - mu cos), rolling at (2/3) g sin."""

import numpy as np
import pytest

import dem_jax as dj

G = 9.81
MU = 0.5


def incline_run(theta_deg, mu=MU, rolling=True, n_steps=4000):
    """A disc resting on a floor with gravity tilted by theta (equivalent to an incline)."""
    th = np.deg2rad(theta_deg)
    g = (G * np.sin(th), -G * np.cos(th))
    r, kn = 1e-3, 1e5
    probe = dj.make_discs([[0.0, r]], r)
    m = float(probe.mass[0])
    y0 = r - m * G * np.cos(th) / kn  # resting overlap
    parts = dj.make_discs([[0.0, y0]], r)
    if not rolling:
        parts = parts.replace(inertia=parts.inertia * 1e12)
    params = dj.make_params(kn=kn, mu=mu, eps=0.5, gravity=g)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-0.1, -0.01), (0.5, 0.01), rebuild_every=5)
    walls = dj.make_walls([[-0.1, 0.0]], [[0.5, 0.0]])
    res = dj.run(parts, params, cfg, n_steps, walls=walls, observe=_obs, record_every=10)
    return res, dt, m, params


def _obs(state, params):
    p = state.particles
    return {"x": p.pos[0, 0], "v": p.vel[0, 0], "w": p.omega[0], "xi": state.contacts.wall_xi[0]}


def acceleration(res):
    t, v = res.times, res.records["v"]
    half = len(t) // 2
    return np.polyfit(t[half:], v[half:], 1)[0]


def test_sticks_below_the_friction_angle():
    th = 20.0  # tan 20 = 0.36 < mu
    res, dt, m, params = incline_run(th, rolling=False)
    x = res.records["x"]
    # the spring takes up the load: x creeps by at most the elastic limit mu F_n / k_t
    limit = MU * m * G * np.cos(np.deg2rad(th)) / float(params.kt)
    assert np.max(np.abs(x - x[0])) < 2 * limit
    assert abs(res.records["v"][-1]) < 1e-3


def test_slides_above_the_friction_angle():
    th = 35.0  # tan 35 = 0.70 > mu
    res, *_ = incline_run(th, rolling=False)
    expected = G * (np.sin(np.deg2rad(th)) - MU * np.cos(np.deg2rad(th)))
    assert acceleration(res) == pytest.approx(expected, rel=0.01)


def test_rolls_without_slipping():
    th = 20.0  # tan 20 < 3 mu: rolling without slip
    res, *_ = incline_run(th, rolling=True)
    assert acceleration(res) == pytest.approx(2.0 / 3.0 * G * np.sin(np.deg2rad(th)), rel=0.01)
    v, w = res.records["v"], res.records["w"]
    r = 1e-3
    np.testing.assert_allclose(-w[-50:] * r, v[-50:], rtol=1e-3)  # clockwise spin for +x rolling


def test_rolls_and_slips_on_a_slippery_incline():
    th = 40.0  # tan 40 = 0.84 > 3 * 0.2: slips while rolling, a = g (sin - mu cos)
    res, *_ = incline_run(th, mu=0.2, rolling=True)
    expected = G * (np.sin(np.deg2rad(th)) - 0.2 * np.cos(np.deg2rad(th)))
    assert acceleration(res) == pytest.approx(expected, rel=0.01)
