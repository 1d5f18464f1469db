"""Rolling resistance (contact model "linear-rolling") against its closed forms: a disc
rolling on a floor decelerates at (2/3) mu_r g, one on an incline rests while tan(theta) <=
mu_r and otherwise rolls down at (2/3) g (sin(theta) - mu_r cos(theta)); the rolling torques
between two discs are equal and opposite; mu_r = 0 is the linear model; the derivative with
respect to mu_r matches central differences. In 3-D the same for spheres ((5/7) in place of
(2/3)), the twist about the normal left alone, and a spin braked on a frictionless floor at
the rate and with the dissipation the limit gives."""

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
    return {"vx": state.particles.vel[0, 0], "omega": state.particles.omega[0],
            "travel": state.particles.pos[0, 0] - 0.5 * L}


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


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("theta, rolls", [(10.0, False), (25.0, True)])
def test_incline_holds_while_tan_theta_below_mu_r(theta, rolls, dim):
    mu_r = 0.3
    run, share = (floor_run, 2 / 3) if dim == 2 else (sphere_floor_run, 5 / 7)  # 1 / (1 + I / (m r^2))
    t, v, _, res = run(mu_r, theta_deg=theta, n=2000)
    if rolls:
        th = np.deg2rad(theta)
        expected = share * G * (np.sin(th) - mu_r * np.cos(th))
        assert _slope(t, v, (0.02, t[-1])) == pytest.approx(expected, rel=0.03)
    else:  # held by the rolling spring: it rocks a little and comes to rest
        assert abs(float(res.records["travel"][-1])) < 0.05 * R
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


ROLL = np.array([0.6, 0.8, 0.0])  # the direction a sphere rolls in, oblique to the axes
KN_3D = KN * 4 / 3 * R  # [N/m] a sphere of the discs' radius and density collides as long as they do


def sphere_floor_run(mu_r, theta_deg=0.0, v0=0.0, twist=0.0, n=1500):
    """A sphere on a floor plane of a domain periodic in x and y (gravity tilted by theta
    along ROLL: an incline), started rolling at v0 along ROLL without slip and spinning at
    ``twist`` about the normal. Returns (times [s], velocity along ROLL [m/s], omega (T, 3),
    the run's result)."""
    th = np.deg2rad(theta_deg)
    g = G * np.sin(th) * ROLL + np.array([0.0, 0.0, -G * np.cos(th)])
    probe = dj.make_spheres([[0.5 * L, 0.5 * L, R]], R)
    z0 = R - float(probe.mass[0]) * G * np.cos(th) / KN_3D  # resting overlap
    omega = v0 / R * np.cross([0.0, 0.0, 1.0], ROLL) + [0.0, 0.0, twist]  # v = omega x (R e_z)
    sp = dj.make_spheres([[0.5 * L, 0.5 * L, z0]], R, vel=[v0 * ROLL], omega=[omega])
    params = dj.make_params("linear-rolling", kn=KN_3D, mu=0.8, eps=0.5, mu_r=mu_r, gravity=tuple(g))
    floor = dj.make_planes([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params), (0.0, 0.0, -0.005), (L, L, 0.01), walls=floor,
                         periodic_x=True, periodic_y=True, contact_model="linear-rolling")

    def obs(state, params):
        q = state.particles
        roll = jnp.asarray(ROLL, q.vel.dtype)
        return {"v": jnp.dot(q.vel[0], roll), "omega": q.omega[0], "travel": jnp.dot(q.pos[0] - sp.pos[0], roll)}

    res = dj.run(sp, params, cfg, n, walls=floor, observe=obs, record_every=10)
    return res.times, res.records["v"], res.records["omega"], res


def test_rolling_sphere_decelerates_at_five_sevenths_mu_r_g_and_keeps_its_twist():
    """3-D: the rolling moment resists the rolling part of the spin only (its twist about the
    normal is left alone), so a sphere rolling at the limit decelerates at (5/7) mu_r g."""
    t, v, w, res = sphere_floor_run(0.05, v0=0.05, twist=20.0)
    a = _slope(t, v, (0.01, 0.08))
    assert a == pytest.approx(-5 / 7 * 0.05 * G, rel=0.03)
    rolling = np.cross(w, [0.0, 0.0, R]) @ ROLL  # the centre speed rolling without slip needs
    np.testing.assert_allclose(rolling[t < 0.08], v[t < 0.08], rtol=0.02)  # still rolling, not sliding
    np.testing.assert_allclose(w[:, 2], 20.0, rtol=1e-9)  # no torsion
    assert res.state.contacts.wall_xi.shape[1:] == (6,)  # (tangential spring, rolling moment)


@pytest.mark.slow  # the 2-D twin stays in the default suite
def test_rolling_torques_between_spheres_are_equal_and_opposite():
    """3-D: a frictionless head-on collision of two spheres spinning against each other about
    an oblique axis across the line of centres: the sum of their spins is kept, their
    difference falls."""
    axis = np.array([0.0, 0.6, 0.8])
    sp = dj.make_spheres([[0.0, 0.0, 0.0], [2.1 * R, 0.0, 0.0]], R, vel=[[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]],
                         omega=[100.0 * axis, -100.0 * axis])
    params = dj.make_params("linear-rolling", kn=KN_3D, mu=0.0, eps=0.5, mu_r=0.5, gravity=(0.0, 0.0, 0.0))
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 40), (-0.05,) * 3, (0.05,) * 3,
                         contact_model="linear-rolling")
    w = np.asarray(dj.run(sp, params, cfg, 3000).state.particles.omega)
    np.testing.assert_allclose(w[0] + w[1], 0.0, atol=1e-9 * 100)
    assert w[0] @ axis < 99.0


def test_spin_on_a_frictionless_floor_stops_at_the_rolling_limit_in_3d():
    """A sphere resting on a frictionless floor, spun about a horizontal axis: the rolling moment
    at its limit mu_r R m g brakes the spin at the constant rate (5/2) mu_r g / R, and the spin
    energy lost equals the model's dissipation (M . w_roll) integrated over the run."""
    mu_r, w0 = 0.05, 60.0
    spin = w0 * np.array([0.8, -0.6, 0.0])
    probe = dj.make_spheres([[0.5 * L, 0.5 * L, R]], R)
    z0 = R - float(probe.mass[0]) * G / KN_3D
    sp = dj.make_spheres([[0.5 * L, 0.5 * L, z0]], R, omega=[spin])
    params = dj.make_params("linear-rolling", kn=KN_3D, mu=0.0, eps=0.5, mu_r=mu_r, gravity=(0.0, 0.0, -G))
    floor = dj.make_planes([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params), (0.0, 0.0, -0.005), (L, L, 0.01), walls=floor,
                         contact_model="linear-rolling")

    def obs(state, params):
        q = state.particles
        spin_energy = 0.5 * q.inertia[0] * jnp.sum(q.omega[0] ** 2)
        return jnp.stack([jnp.linalg.norm(q.omega[0]), spin_energy, dj.measure.contact_dissipation(state, params, cfg)])

    res = dj.run(sp, params, cfg, 1500, walls=floor, observe=obs, record_every=1)
    t, w, e, loss = res.times, res.records[:, 0], res.records[:, 1], res.records[:, 2]
    rate = 2.5 * mu_r * G / R
    braking = (t > 0.01) & (w > 0.2 * w0)
    assert braking.sum() > 100
    assert _slope(t, w, (0.01, t[braking][-1])) == pytest.approx(-rate, rel=0.01)
    np.testing.assert_allclose(res.records[-1, 0], max(w0 - rate * t[-1], 0.0), atol=0.02 * w0)
    dissipated = np.cumsum(0.5 * (loss[1:] + loss[:-1]) * cfg.dt)
    np.testing.assert_allclose(e[0] - e[1:], dissipated, atol=0.01 * e[0])
