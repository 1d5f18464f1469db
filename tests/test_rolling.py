"""Rolling resistance (contact model "linear-rolling") against its closed forms: a disc
rolling on a floor decelerates at (2/3) mu_r g, one on an incline rests while tan(theta) <=
mu_r and otherwise rolls down at (2/3) g (sin(theta) - mu_r cos(theta)); the rolling torques
between two discs are equal and opposite; mu_r = 0 is the linear model; the derivative with
respect to mu_r matches central differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj

L = 0.02
R = 1e-3
KN = 1e4
G = 9.81


def floor_run(mu_r, theta_deg=0.0, v0=0.0, n=1500, model="linear-rolling", record_every=10):
    """A disc on a periodic floor (gravity tilted by theta: an incline), rolling at v0 without
    slip. Returns (times [s], x velocities [m/s], spins [rad/s])."""
    th = np.deg2rad(theta_deg)
    g = (G * np.sin(th), -G * np.cos(th))
    probe = dj.make_discs([[0.5 * L, R]], R)
    y0 = R - float(probe.mass[0]) * G * np.cos(th) / KN  # resting overlap
    parts = dj.make_discs([[0.5 * L, y0]], R, vel=[[v0, 0.0]], omega=[-v0 / R])
    kw = dict(kn=KN, mu=0.8, eps=0.5, gravity=g)
    params = dj.make_params(model, mu_r=mu_r, **kw) if model == "linear-rolling" else dj.make_params(**kw)
    walls = dj.make_walls([[0.0, 0.0]], [[L, 0.0]])
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (0.0, -0.005), (L, 0.01), periodic_x=True,
                         walls=walls, contact_model=model)
    res = dj.run(parts, params, cfg, n, walls=walls, observe=_obs, record_every=record_every)
    return res.times, res.records["vx"], res.records["omega"], res


def _obs(state, params):
    return {"vx": state.particles.vel[0, 0], "omega": state.particles.omega[0], "x": state.particles.pos[0, 0]}


def _slope(t, v, window):
    keep = (t > window[0]) & (t < window[1])
    return np.polyfit(t[keep], v[keep], 1)[0]


@pytest.mark.slow  # long; the default suite keeps the module's other checks
def test_rolling_disc_decelerates_at_two_thirds_mu_r_g():
    t, v, w, _ = floor_run(0.05, v0=0.05)
    a = _slope(t, v, (0.01, 0.08))
    assert a == pytest.approx(-2 / 3 * 0.05 * G, rel=0.03)
    np.testing.assert_allclose(w[t < 0.08], -v[t < 0.08] / R, rtol=0.02)  # still rolling, not sliding
    # without rolling resistance the disc rolls on (the linear model alone)
    t0, v_lin, _, _ = floor_run(0.0, v0=0.05, model="linear")
    assert abs(_slope(t0, v_lin, (0.01, 0.08))) < 0.01 * 2 / 3 * 0.05 * G


def test_mu_r_zero_is_the_linear_model():
    _, v_roll, w_roll, r1 = floor_run(0.0, v0=0.05, n=600)
    _, v_lin, w_lin, r2 = floor_run(0.0, v0=0.05, n=600, model="linear")
    np.testing.assert_array_equal(v_roll, v_lin)
    np.testing.assert_array_equal(w_roll, w_lin)
    assert r1.state.contacts.wall_xi.shape[1:] == (2,)  # (tangential spring, rolling moment)


@pytest.mark.parametrize("theta, rolls", [(10.0, False), (25.0, True)])
def test_incline_holds_while_tan_theta_below_mu_r(theta, rolls):
    mu_r = 0.3
    t, v, _, res = floor_run(mu_r, theta_deg=theta, n=2000)
    if rolls:
        th = np.deg2rad(theta)
        expected = 2 / 3 * G * (np.sin(th) - mu_r * np.cos(th))
        assert _slope(t, v, (0.02, t[-1])) == pytest.approx(expected, rel=0.03)
    else:  # held by the rolling spring: it rocks a little and comes to rest
        travel = abs(float(res.records["x"][-1]) - 0.5 * L)
        assert travel < 0.05 * R
        assert np.max(np.abs(v[t > 0.75 * t[-1]])) < 1e-4


def test_rolling_torques_between_discs_are_equal_and_opposite():
    """Frictionless head-on collision of two counter-spinning discs: only the rolling moment
    acts on the spins, equal and opposite, so their sum is kept while their difference falls."""
    parts = dj.make_discs([[0.0, 0.0], [2.1 * R, 0.0]], R, vel=[[0.1, 0.0], [-0.1, 0.0]], omega=[100.0, -100.0])
    params = dj.make_params("linear-rolling", kn=KN, mu=0.0, eps=0.5, mu_r=0.5, gravity=(0.0, 0.0))
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params, 40), (-0.05, -0.05), (0.05, 0.05),
                         contact_model="linear-rolling")
    w = np.asarray(dj.run(parts, params, cfg, 3000).state.particles.omega)
    assert abs(w[0] + w[1]) < 1e-9 * 100
    assert w[0] < 99.0


def test_negative_rolling_friction_is_refused():
    with pytest.raises(ValueError, match=r"RollingParams.mu_r must be finite and >= 0"):
        _ = floor_run(-0.1, n=10)


@pytest.mark.slow
def test_derivative_with_respect_to_mu_r_matches_central_differences():
    _, _, _, res = floor_run(0.05, v0=0.05, n=20)
    state, cfg = res.state, res.config
    base = dj.make_params("linear-rolling", kn=KN, mu=0.8, eps=0.5, mu_r=0.05)

    def x_after(mu_r):
        p = base.replace(mu_r=jnp.full((1, 1), mu_r), mu_r_wall=jnp.full((1, 1), mu_r))
        return dj.rollout(state, p, cfg, 400)[0].particles.pos[0, 0]

    g = float(jax.jit(jax.grad(x_after))(0.05))
    h = 1e-4
    fd = (float(jax.jit(x_after)(0.05 + h)) - float(jax.jit(x_after)(0.05 - h))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-4)
    assert g < 0  # more rolling friction, less distance
