"""Planes moved by bodies in 3-D: a prescribed plane striking a sphere, a force-controlled lid
and a free piston at rest on a pile, derivatives through the lid's motion, a ball rolling on a
turntable of triangles, and the door checks of 3-D bodies."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.contact.linear import damping_ratio

R = 0.005  # [m]
RHO = 2500.0
MASS = RHO * 4.0 / 3.0 * np.pi * R**3
G = 9.81


def kn_for(eps, m_eff, t_c=8e-4):
    gamma = float(damping_ratio(eps))
    return m_eff * np.pi**2 / (t_c**2 * (1 - gamma**2))


@pytest.mark.parametrize("eps", [0.5, 0.9])
def test_a_moving_plane_strikes_a_resting_sphere(eps):
    """A floor rising at V hits a sphere at rest (no gravity): the sphere leaves at (1 + eps) V
    (an infinitely heavy wall) along the normal, and the plane's point follows its body."""
    v = 0.5
    sp = dj.make_spheres([[0.05, 0.05, 0.02]], R, density=RHO)
    floor = dj.make_planes([[0, 0, 0.02 - R - 2e-4]], [[0, 0, 1]], body=0)
    bodies = dj.make_bodies([[0.05, 0.05, 0.0]], vel=[[0, 0, v]])
    params = dj.make_params("linear", kn=kn_for(eps, MASS), eps=eps, mu=0.3, gravity=(0, 0, 0))
    dt = 8e-4 / 25
    cfg = dj.make_config(sp, dt, (0, 0, 0), (0.1, 0.1, 0.1), walls=floor, skin=2e-3)
    n = int((2e-4 / v + 3 * 8e-4) / dt)
    res = dj.run(sp, params, cfg, n, walls=floor, bodies=bodies)
    vz = float(res.state.particles.vel[0, 2])
    assert vz == pytest.approx((1 + eps) * v, rel=0.01)
    assert float(res.state.wall_force[0, 2]) == 0.0  # separated
    np.testing.assert_allclose(np.asarray(res.state.particles.vel[0, :2]), 0.0, atol=1e-12)
    assert float(res.state.walls.point[0, 2]) == pytest.approx(0.02 - R - 2e-4 + v * n * dt, rel=1e-9)


def pile(mu_wall=0.0):
    pts = np.array(list(itertools.product(range(3), repeat=3)), np.float64) * 2.2 * R + 0.006
    pts += np.random.default_rng(0).uniform(-0.05 * R, 0.05 * R, pts.shape)
    sp = dj.make_spheres(pts, R, density=RHO)
    lo, hi = (0.0, 0.0, 0.0), (0.034, 0.034, 0.08)
    sides = dj.box_planes(lo, hi, open_top=True)
    z_lid = float(pts[:, 2].max()) + R + 1e-3
    lid = dj.make_planes([[0, 0, z_lid]], [[0, 0, -1]], body=0)
    params = dj.make_params("linear", kn=2e3, eps=0.3, mu=0.5, mu_wall=mu_wall, gravity=(0, 0, -G))
    return sp, dj.join_planes(sides, lid), params, lo, hi, z_lid


def lid_obs(state, params):
    b = state.bodies
    return {"lid": b.force[0], "s": b.s[0], "s_acc": b.s_acc[0], "floor": state.wall_force[4]}


def test_force_controlled_lid_rests_on_a_pile():
    """A lid pressed down by a load L on 27 spheres in a frictionless box comes to rest; the
    pile then pushes it up with L + its weight, and the floor carries pile, lid and load."""
    sp, planes, params, lo, hi, z_lid = pile()
    load, mass = 0.5, 0.02
    bodies = dj.make_bodies([[0.017, 0.017, z_lid]], axis=[[0, 0, -1.0]], mass=[mass], load_values=[[load]],
                            servo_c=[2.0])
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 25), lo, hi, walls=planes, max_neighbors=16)
    res = dj.run(sp, params, cfg, 10_000, walls=planes, bodies=bodies, observe=lid_obs, record_every=50)
    rec = res.records
    last = slice(-20, None)
    assert np.mean(rec["lid"][last, 2]) == pytest.approx(load + mass * G, rel=1e-3)
    assert np.max(np.abs(rec["s_acc"][last])) < 1e-3 * load / mass
    assert rec["s"][-1] > 0  # it moved down onto the pile
    weight = 27 * MASS * G
    assert -np.mean(rec["floor"][last, 2]) == pytest.approx(weight + load + mass * G, rel=1e-3)
    np.testing.assert_allclose(np.asarray(res.state.bodies.force[0, :2]), 0.0, atol=1e-9)  # frictionless lid


def test_free_piston_comes_to_rest_on_a_pile_with_its_weight_carried():
    """A plane free to move along z (a piston of mass M, no prescribed motion) falls onto 27
    spheres in a frictionless box and comes to rest: the pile then carries its weight, the
    floor carries pile and piston, and it did not move sideways."""
    sp, planes, params, lo, hi, z_lid = pile()
    mass = 0.05
    bodies = dj.make_bodies([[0.017, 0.017, z_lid]], free=[[0, 0, 1, 0]], mass=[mass])
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 25), lo, hi, walls=planes, max_neighbors=16)
    res = dj.run(sp, params, cfg, 12_000, walls=planes, bodies=bodies, observe=lambda s, p: {
        "lid": s.bodies.force[0], "q": s.bodies.q[0], "q_dot": s.bodies.q_dot[0], "floor": s.wall_force[4]},
        record_every=50)
    rec = res.records
    last = slice(-20, None)
    assert np.mean(rec["lid"][last, 2]) == pytest.approx(mass * G, rel=1e-3)
    assert np.max(np.abs(rec["q_dot"][last, 2])) < 1e-4  # at rest
    assert rec["q"][-1, 2] < -1e-4  # it fell onto the pile
    np.testing.assert_array_equal(rec["q"][:, :2], 0.0)  # x, y are not free
    assert -np.mean(rec["floor"][last, 2]) == pytest.approx(27 * MASS * G + mass * G, rel=1e-3)
    assert float(res.state.walls.point[5, 2]) == pytest.approx(z_lid + float(rec["q"][-1, 2]), abs=1e-6)


@pytest.mark.slow  # compile-heavy (forward and reverse mode); the long suite runs it
def test_gradient_through_a_moving_lid_matches_central_differences():
    """d(lid travel)/d(kn, mu, load) over the 600 steps in which a lid falls onto a pile and
    presses it, by forward and reverse mode against central differences (float64): the
    plane's motion is part of the differentiated run. (Later, with the pile at rest, contacts
    sit at the Coulomb cap and central differences of mu need steps below 1e-6 to agree.)"""
    sp, planes, params, lo, hi, z_lid = pile(mu_wall=0.4)
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 25), lo, hi, walls=planes, max_neighbors=16)
    bodies = dj.make_bodies([[0.017, 0.017, z_lid]], axis=[[0, 0, -1.0]], mass=[0.02], load_values=[[0.5]],
                            servo_c=[0.5])
    state = dj.init_state(sp, planes, params, cfg, bodies)

    def travel(theta):
        kn, mu, load = theta
        p = params.replace(kn=kn, kt=2.0 / 7.0 * kn, mu=jnp.full_like(params.mu, mu))
        s = state.replace(bodies=state.bodies.replace(load_values=jnp.full_like(state.bodies.load_values, load)))
        final, _ = dj.rollout(s, p, cfg, 600, checkpoint=True)
        return final.bodies.s[0] * 1e3 + jnp.mean(final.particles.pos[:, 0]) * 1e2

    theta = jnp.array([2e3, 0.5, 2.0])
    rev = np.asarray(jax.jit(jax.grad(travel))(theta))
    fwd = np.asarray(jax.jit(jax.jacfwd(travel))(theta))
    f = jax.jit(travel)
    for k in range(3):
        h = 1e-6 * float(theta[k])
        fd = (float(f(theta.at[k].add(h))) - float(f(theta.at[k].add(-h)))) / (2 * h)
        assert rev[k] == pytest.approx(fd, rel=1e-4), (k, rev[k], fd)
        assert fwd[k] == pytest.approx(rev[k], rel=1e-9)
    final = jax.jit(lambda s: dj.rollout(s, params, cfg, 600)[0])(state)
    assert float(final.bodies.force[0, 2]) > 0.1  # the lid presses on the pile


def test_3d_bodies_are_checked_at_the_door():
    with pytest.raises(ValueError, match="turn at a prescribed omega about turn_axis; drop \\['orbit_radius'\\]"):
        dj.make_bodies([[0, 0, 0]], orbit_radius=[1.0])
    with pytest.raises(ValueError, match="drop \\['free angle'\\]"):
        dj.make_bodies([[0, 0, 0]], free=[[0, 0, 1, 1]], mass=[1.0], inertia=[1.0])
    with pytest.raises(ValueError, match="turn_axis must be unit vectors"):
        dj.make_bodies([[0, 0, 0]], omega=[1.0], turn_axis=[[0.0, 0.0, 2.0]])
    sp, planes, params, lo, hi, z_lid = pile()
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 25), lo, hi, walls=planes, max_neighbors=16)
    with pytest.raises(ValueError, match="Planes.body must be -1"):
        dj.run(sp, params, cfg, 10, walls=planes)  # the lid's body is missing
    with pytest.raises(ValueError, match="Bodies are 2-D"):
        dj.run(sp, params, cfg, 10, walls=planes, bodies=dj.make_bodies([[0.0, 0.0]]))


def turntable_run(spin=20.0, v0=0.05, n=12000):
    """A sphere rolling without slip on a square turntable of two triangles (half-width 6 cm,
    turning at ``spin`` about z through the origin), started at (1 cm, 0) moving at v0 along
    y. Returns (times, positions (T, 3), velocities (T, 3), the table's torque and power, the
    contact force on the sphere, the result)."""
    h = 0.06
    table = dj.make_triangles([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]], [[0, 1, 2], [0, 2, 3]], body=0)
    bodies = dj.make_bodies([[0.0, 0.0, 0.0]], omega=[spin])
    kn = kn_for(0.5, MASS)
    x0 = np.array([0.01, 0.0, R - MASS * G / kn])  # at rest on it, in the lab frame, at the start
    v = np.array([0.0, v0, 0.0])
    table_vel = spin * np.array([-x0[1], x0[0], 0.0])  # spin e_z x x0
    omega = np.cross([0.0, 0.0, 1.0], v - table_vel) / R  # the contact point moves with the table
    sp = dj.make_spheres([x0], R, vel=[v], omega=[omega], density=RHO)
    params = dj.make_params("linear", kn=kn, mu=0.8, eps=0.5, gravity=(0.0, 0.0, -G))
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 25), (-h, -h, -0.01), (h, h, 0.03), walls=table)

    def obs(state, params):
        b = state.bodies
        return {"pos": state.particles.pos[0], "vel": state.particles.vel[0], "torque": b.torque[0],
                "power": b.power[0], "force": state.force[0]}

    res = dj.run(sp, params, cfg, n, walls=table, bodies=bodies, observe=obs, record_every=10)
    return res.times, res.records, res


def test_a_ball_on_a_turntable_circles_at_two_sevenths_of_its_spin():
    """A solid sphere rolling without slip on a turntable turning at Omega moves on a circle at
    the constant speed it started with, its velocity turning at 2 Omega / 7 (the table's
    surface velocity at the moving contact point, on triangles that turn under it). The
    table's torque about its axis is the moment of the sphere's push (r x F).z and its power
    -torque Omega."""
    spin, v0 = 20.0, 0.05
    t, rec, res = turntable_run(spin, v0)
    assert int(res.state.diag.flags) == 0
    vel = rec["vel"]
    speed = np.linalg.norm(vel[:, :2], axis=1)
    np.testing.assert_allclose(speed, v0, rtol=0.01)
    heading = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    assert heading[-1] - heading[0] > 2.0  # about a third of a turn
    assert np.polyfit(t, heading, 1)[0] == pytest.approx(2 * spin / 7, rel=0.01)
    centre = rec["pos"][:, :2] + np.stack([-vel[:, 1], vel[:, 0]], axis=1) / (2 * spin / 7)  # v = k e_z x (x - c)
    np.testing.assert_allclose(centre - centre[0], 0.0, atol=2e-4)  # one fixed circle
    contact = rec["pos"] - np.array([0.0, 0.0, R])
    push = -rec["force"]  # the sphere's force on the table
    moment = contact[:, 0] * push[:, 1] - contact[:, 1] * push[:, 0]
    np.testing.assert_allclose(rec["torque"], moment, atol=1e-3 * np.max(np.abs(moment)))
    np.testing.assert_allclose(rec["power"], -rec["torque"] * spin, rtol=1e-9, atol=1e-15)


def test_only_triangles_turn():
    sp = dj.make_spheres([[0.0, 0.0, 0.01]], R)
    floor = dj.make_planes([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], body=0)
    params = dj.make_params("linear", kn=1e3, gravity=(0.0, 0.0, -G))
    cfg = dj.make_config(sp, 1e-5, (-0.05, -0.05, -0.01), (0.05, 0.05, 0.05), walls=floor)
    with pytest.raises(ValueError, match="plane 0 is infinite and on body 0, which turns"):
        dj.run(sp, params, cfg, 10, walls=floor, bodies=dj.make_bodies([[0.0, 0.0, 0.0]], omega=[1.0]))


@pytest.mark.slow
def test_a_turning_drum_of_triangles_delivers_the_energy_its_charge_gains_and_dissipates():
    """150 spheres in a closed drum of 96 triangles (dj.walls.planes.drum_triangles) spun up
    about its axis: at every record the work the drum has done (its power integrated) equals
    the charge's energy gain plus what its contacts dissipated."""
    from dem_jax import measure
    from dem_jax.walls.planes import drum_triangles

    radius, length, r = 0.015, 0.008, 1e-3
    drum = drum_triangles((0.0, 0.0, 0.0), radius, length, sides=24, body=0)
    grid = np.arange(-0.0115, 0.0116, 2.3 * r)
    pos = np.array([(x, y, z) for x in grid for y in (-0.0023, 0.0, 0.0023) for z in grid
                    if np.hypot(x, z) < radius - 2 * r and z < 0.004])[:150]
    sp = dj.make_spheres(pos, r)
    bodies = dj.make_bodies([[0.0, 0.0, 0.0]], omega=[4.0], ramp_time=[0.2], turn_axis=[[0.0, 1.0, 0.0]])
    params = dj.make_params("linear", kn=100.0, mu=0.5, eps=0.5, gravity=(0.0, 0.0, -G))
    box = 1.05 * radius
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 25), (-box, -0.6 * length, -box), (box, 0.6 * length, box),
                         walls=drum, max_neighbors=16)

    def obs(state, params):
        e = measure.kinetic_energy(state) + measure.potential_energy(state, params) + \
            measure.elastic_energy(state, params, cfg)
        return jnp.stack([e, measure.contact_dissipation(state, params, cfg), state.bodies.power[0]])

    s0 = dj.init_state(sp, drum, params, cfg, bodies=bodies)
    res = dj.run(s0, params, cfg, 24000, observe=obs, record_every=1, grow=True)  # the charge spreads over the mantle
    assert int(res.state.diag.flags) == 0
    first = np.asarray(obs(s0, params))
    e, loss, power = np.concatenate([first[None], res.records]).T
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * cfg.dt)])
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * (loss[1:] + loss[:-1]) * cfg.dt)])
    assert work[-1] > 0.5 * abs(e[-1] - e[0])  # the drum lifts and stirs the charge
    np.testing.assert_allclose(work, e - e[0] + dissipated, atol=0.02 * (work[-1] + dissipated[-1]))
    assert abs(float(res.state.bodies.angle[0])) > 1.0  # it turned
