"""Moving boundary objects: a force-controlled lid, a vibrating base, body loads and power."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj

W, H = 0.012, 0.03


@functools.lru_cache(maxsize=1)
def bed():
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(3), 96, (0.0, 0.0), W, 0.8e-3, 1.2e-3, gap=0.02)
    params = dj.make_params(kn=1e4, mu=0.4, eps=0.3)
    walls = dj.box_walls((0.0, 0.0), (W, H), open_top=True)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (W + 1e-3, H + 1e-3), walls=walls)
    res = dj.run(parts, params, cfg, 8000, walls=walls)
    p = res.state.particles
    return p.replace(vel=0 * p.vel, omega=0 * p.omega), params


def lid_obs(state, params):
    b = state.bodies
    fixed = state.walls.body < 0
    return {"lid_force": b.force[0], "s_acc": b.s_acc[0], "s": b.s[0],
            "fixed_walls": jnp.sum(jnp.where(fixed[:, None], state.wall_force, 0.0), axis=0)}


@pytest.mark.slow
def test_force_controlled_lid_reaches_equilibrium():
    parts, params = bed()
    top = float(np.max(parts.pos[:, 1] + parts.radius))
    y_lid = top + 0.5e-3
    side = dj.box_walls((0.0, 0.0), (W, H), open_top=True)
    lid = dj.make_walls([[0.0, y_lid]], [[W, y_lid]], body=0)
    walls = dj.join_walls(side, lid)
    load, mass = 2.0, 0.01  # [N per m depth], [kg per m depth]
    bodies = dj.make_bodies([[W / 2, y_lid]], axis=[[0.0, -1.0]], mass=[mass], load_values=[[load]], servo_c=[3.0])
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (W + 1e-3, H + 1e-3), walls=walls)
    res = dj.run(parts, params, cfg, 30_000, walls=walls, bodies=bodies, observe=lid_obs, record_every=100, max_overlap=0.2)
    rec = res.records
    last = slice(-50, None)
    reaction = np.mean(rec["lid_force"][last, 1])  # particles push the lid up
    assert reaction == pytest.approx(load + mass * 9.81, rel=0.01)
    assert np.max(np.abs(rec["s_acc"][last])) < 0.05 * (load / mass)  # at rest
    assert rec["s"][-1] > 0  # the lid moved down onto the bed
    weight = float(np.sum(parts.mass)) * 9.81
    # floor and side walls (friction carries part of the load: Janssen) hold bed + lid
    assert -np.mean(rec["fixed_walls"][last, 1]) == pytest.approx(weight + load + mass * 9.81, rel=0.005)


def ke_obs(state, params):
    return dj.measure.kinetic_energy(state)


@pytest.mark.slow
@pytest.mark.parametrize("vibrate", [True, False])
def test_vibrating_base_gains_energy_or_settles(vibrate):
    parts, params = bed()
    side = dj.make_walls([[W, 0.0], [0.0, H]], [[W, H], [0.0, 0.0]])
    floor = dj.make_walls([[0.0, 0.0]], [[W, 0.0]], body=0)
    walls = dj.join_walls(side, floor)
    amp, freq = (0.5e-3, 50.0) if vibrate else (0.0, 0.0)  # peak acceleration 5 g
    bodies = dj.make_bodies([[W / 2, 0.0]], vib_amp=[[0.0, amp]], vib_freq=[freq])
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -2e-3), (W + 1e-3, H + 1e-3), walls=walls)
    res = dj.run(parts, params, cfg, 20_000, walls=walls, bodies=bodies, observe=ke_obs, record_every=100, max_overlap=0.2)
    ke = res.records[-100:]
    scale = float(np.sum(parts.mass)) * 9.81 * 1e-3  # lifting the bed by 1 mm
    if vibrate:
        assert np.mean(ke) > 1e-2 * scale
        assert np.mean(res.state.bodies.power) != 0
    else:
        assert np.mean(ke) < 1e-6 * scale


def test_body_power_is_minus_force_dot_velocity_plus_torque_omega():
    """A rotating square 'drum' stirring a bed: recorded power = -(F . v + T omega) and the
    torque is the moment of the recorded segment forces about the reference point."""
    parts, params = bed()
    c = np.array([W / 2, 0.01])
    half = 0.0045
    corners = c + half * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    paddle = dj.make_walls(corners, np.roll(corners, -1, axis=0), body=0)
    walls = dj.join_walls(dj.box_walls((0.0, 0.0), (W, H), open_top=True), paddle)
    bodies = dj.make_bodies([c], omega=[2.0])
    parts = parts.replace(active=jnp.asarray(np.max(np.abs(np.asarray(parts.pos) - c), axis=1) > half + 1.3e-3))
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (W + 1e-3, H + 1e-3), walls=walls)

    def obs(s, p):
        b = s.bodies
        moment = jnp.sum(s.wall_moment[3:])  # the paddle's segments (after the 3 box walls)
        return {"power": b.power[0], "torque": b.torque[0], "force": b.force[0], "moment": moment}

    res = dj.run(parts, params, cfg, 4000, walls=walls, bodies=bodies, observe=obs, record_every=50, max_overlap=0.2)
    rec = res.records
    assert np.max(np.abs(rec["torque"])) > 0
    np.testing.assert_allclose(rec["power"], -rec["torque"] * 2.0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(rec["torque"], rec["moment"], rtol=1e-12, atol=1e-15)


def test_start_up_ramp_pose_velocity_and_gradient():
    """ramp_time T: velocity and spin rise linearly over T; the pose is their integral."""
    T, w, v = 0.2, 3.0, 0.5
    b = dj.make_bodies([[1.0, 2.0]], omega=[w], vel=[[v, 0.0]], ramp_time=[T])
    for t in (0.05, 0.2, 0.5):
        ref, angle, v_ref, spin = dj.walls.bodies.pose_and_velocity(b, jnp.asarray(t))
        tau = t * t / (2 * T) if t < T else t - T / 2
        np.testing.assert_allclose([float(angle[0]), float(ref[0, 0])], [w * tau, 1.0 + v * tau], rtol=1e-12)
        np.testing.assert_allclose([float(spin[0]), float(v_ref[0, 0])], [w * min(1, t / T), v * min(1, t / T)], rtol=1e-12)
    # gradients flow through the motion parameters, ramp included: d angle / dT = -w / 2 after the ramp
    g = jax.grad(lambda T_: dj.walls.bodies.prescribed_pose(b.replace(ramp_time=jnp.array([T_])), 0.5)[1][0])(T)
    assert float(g) == pytest.approx(-w / 2, rel=1e-12)
    with pytest.raises(ValueError, match="ramp_time"):
        dj.validate.validate_bodies(dj.make_bodies([[0.0, 0.0]], ramp_time=[-1.0]), dj.no_walls())


def test_orbit_with_counter_rotation_pose_and_velocity():
    """A centrifugal-mill cylinder (seed, section 5): its centre orbits at W on an arm of r_o
    while the cylinder turns at -W; pose and rigid velocity against the closed form."""
    r_o, W = 0.06, 2 * np.pi * 1000 / 60
    b = dj.make_bodies([[0.1, 0.0]], orbit_radius=[r_o], orbit_omega=[W], omega=[-W])
    for t in (0.0, 0.25 * np.pi / W, np.pi / (2 * W), 1.3 / W):
        ref, angle, v_ref, spin = dj.walls.bodies.pose_and_velocity(b, jnp.asarray(t))
        c = np.array([0.1 - r_o, 0.0])  # the arm's pivot
        np.testing.assert_allclose(ref[0], c + r_o * np.array([np.cos(W * t), np.sin(W * t)]), atol=1e-15)
        np.testing.assert_allclose(v_ref[0], r_o * W * np.array([-np.sin(W * t), np.cos(W * t)]), atol=1e-12)
        assert float(angle[0]) == pytest.approx(-W * t, abs=1e-15) and float(spin[0]) == -W
