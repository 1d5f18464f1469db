"""Arc segments, joints of polylines, drums: geometry against brute force and small analytic
checks (issue 4, must-shows 1, 2 and 5)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.walls import segments, shapes

G = 9.81


def arc_samples(a, b, bulge, n=20_001):
    """Dense points along a segment (for brute-force closest points)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if bulge == 0:
        t = np.linspace(0, 1, n)[:, None]
        return a + t * (b - a)
    cx, cy, r = segments.arc_center_radius(a[0], a[1], b[0], b[1], bulge)
    c = np.array([float(cx), float(cy)])
    start = math.atan2(*(a - c)[::-1])
    theta = 4 * math.atan(bulge)
    t = start + theta * np.linspace(0, 1, n)
    return c + float(r) * np.stack([np.cos(t), np.sin(t)], axis=1)


@pytest.mark.parametrize("bulge", [0.0, 0.3, -0.3, 1.0, 2.5, -4.0])
def test_closest_point_matches_brute_force(bulge):
    a, b = (0.3, -0.2), (-0.5, 0.4)
    pts = arc_samples(a, b, bulge)
    np.testing.assert_allclose(pts[0], a, atol=1e-12)
    np.testing.assert_allclose(pts[-1], b, atol=1e-12)
    p = np.random.default_rng(1).uniform(-2, 2, (120, 2))
    qx, qy, feature = segments.closest_point(p[:, 0], p[:, 1], *a, *b, bulge)
    q = np.stack([qx, qy], axis=1)
    brute = np.min(np.linalg.norm(p[:, None] - pts[None], axis=-1), axis=1)
    spacing = np.max(np.linalg.norm(np.diff(pts, axis=0), axis=1))
    np.testing.assert_allclose(np.linalg.norm(q - p, axis=1), brute, atol=spacing)
    # the closest point lies on the segment, and the feature names the end points it returns
    on = np.min(np.linalg.norm(q[:, None] - pts[None], axis=-1), axis=1)
    assert np.max(on) < spacing
    f = np.asarray(feature)
    np.testing.assert_allclose(q[f == 1], np.broadcast_to(a, q[f == 1].shape), atol=1e-12)
    np.testing.assert_allclose(q[f == 2], np.broadcast_to(b, q[f == 2].shape), atol=1e-12)
    assert 0 < np.sum(f == 0) < len(p)


def test_closest_point_gradient_finite_at_centre_and_on_lines():
    f = lambda p: segments.closest_point(p[0], p[1], 1.0, 0.0, -1.0, 0.0, 1.0)[1]
    g = jax.grad(f)(jnp.zeros(2))  # a particle at the centre of a half circle
    assert np.all(np.isfinite(g))
    h = jax.grad(lambda p: segments.closest_point(p[0], p[1], 0.0, 0.0, 1.0, 0.0, 0.0)[0])(jnp.array([0.5, 0.3]))
    np.testing.assert_allclose(h, [1.0, 0.0])


def test_builders_join_their_segments_and_close_circles():
    ring = shapes.circle((0.0, 0.0), 0.1, n=4)
    np.testing.assert_array_equal(np.asarray(ring.joint), [[3, 1], [0, 2], [1, 3], [2, 0]])
    np.testing.assert_array_equal(np.asarray(ring.a), np.roll(np.asarray(ring.b), 1, axis=0))
    np.testing.assert_allclose(np.asarray(ring.center), 0.0, atol=1e-15)  # arcs spin about their centre
    drum = shapes.drum((0.0, 0.0), 0.5, lifters=23, lifter_height=0.05, lifter_width=0.06)
    assert drum.n == 23 * 4 and np.all(np.asarray(drum.joint) >= 0)
    quarter = shapes.arc((1.0, 2.0), 0.5, 0.0, 0.5 * math.pi, n=3)  # a joined quarter circle
    np.testing.assert_allclose(np.asarray(quarter.a[0]), [1.5, 2.0], atol=1e-15)
    np.testing.assert_allclose(np.asarray(quarter.b[-1]), [1.0, 2.5], atol=1e-15)
    np.testing.assert_allclose(np.asarray(quarter.center), np.broadcast_to([1.0, 2.0], (3, 2)), atol=1e-12)
    assert np.asarray(quarter.joint).tolist() == [[-1, 1], [0, 2], [1, -1]]
    # segments of different bodies never join, even where their end points coincide
    two = dj.join_walls(dj.make_walls([[0, 0]], [[1, 0]]), dj.make_walls([[1, 0]], [[2, 0]], body=0))
    assert np.all(np.asarray(two.joint) == -1)
    with pytest.raises(ValueError, match="n >= 2"):
        shapes.circle((0, 0), 1.0, n=1)
    with pytest.raises(ValueError, match="lifter"):
        shapes.drum((0, 0), 0.5, lifters=23, lifter_height=0.05, lifter_width=0.5)


def single_disc(pos, r=0.5e-3, vel=(0.0, 0.0), spin=True):
    p = dj.make_discs(np.array([pos]), r, density=2500.0, vel=np.array([vel]))
    return p if spin else p.replace(inertia=p.inertia * 1e12)  # a disc that cannot turn


def run_disc(parts, walls, params, steps, lo, hi, bodies=None, record_every=10, observe=None):
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), lo, hi, walls=walls)
    return dj.run(parts, params, cfg, steps, walls=walls, bodies=bodies, observe=observe, record_every=record_every)


def wall_obs(state, params):
    return {"force": jnp.sum(state.wall_force, axis=0), "pos": state.particles.pos[0], "vel": state.particles.vel[0]}


def test_disc_rests_in_fixed_drum_on_its_joint():
    """Must-show 1a: a disc at the bottom of a two-arc drum shell (the joint of the arcs sits
    exactly there) stays at rest, carried by one contact of overlap m g / k_n."""
    R, r, kn = 0.01, 0.5e-3, 1e4
    parts = single_disc((0.0, 0.0), r)
    m = float(parts.mass[0])
    delta = m * G / kn
    parts = parts.replace(pos=jnp.array([[0.0, -R + r - delta]]))
    walls = shapes.circle((0.0, 0.0), R, n=2)
    params = dj.make_params(kn=kn, mu=0.5, eps=0.5)
    res = run_disc(parts, walls, params, 4000, (-1.1 * R, -1.1 * R), (1.1 * R, 1.1 * R), observe=wall_obs)
    rec = res.records
    np.testing.assert_allclose(rec["force"][:, 1], -m * G, rtol=1e-6)  # one contact, not two
    assert np.max(np.abs(rec["pos"] - np.asarray(parts.pos[0]))) < 1e-6 * r
    assert np.max(np.abs(rec["vel"])) < 1e-8


def test_rotating_drum_carries_a_disc_to_its_friction_angle():
    """Must-show 1b: a disc that cannot turn, in a slowly rotating drum with wall friction
    mu_w, is carried up to the angle atan(mu_w) from the bottom where gravity balances sliding
    friction. It settles into the stick-slip cycle of a mass on a moving belt: carried up while
    it sticks, sliding back in a harmonic swing centred on that angle."""
    R, r, mu_w = 0.01, 0.5e-3, 0.6
    parts = single_disc((0.0, -R + r), r, spin=False)
    omega = 1.0  # rad/s: shell speed 1 cm/s; centripetal acceleration 1e-2 g at the disc
    walls = shapes.circle((0.0, 0.0), R, n=8, body=0)
    bodies = dj.make_bodies([[0.0, 0.0]], omega=[omega])
    params = dj.make_params(kn=1e4, mu=0.3, mu_wall=mu_w, eps=0.5)
    res = run_disc(parts, walls, params, 20_000, (-1.1 * R, -1.1 * R), (1.1 * R, 1.1 * R), bodies=bodies, observe=wall_obs)
    x, y = res.records["pos"][-800:].T  # the last 0.45 s: two cycles
    angle = np.arctan2(x, -y)  # from the bottom, counter-clockwise: the shell moves up on the right
    assert 0.5 * (angle.max() + angle.min()) == pytest.approx(math.atan(mu_w), rel=0.005)
    assert angle.max() - angle.min() < 0.15 * math.atan(mu_w)


def slide_obs(state, params):
    return {"fy": jnp.sum(state.wall_force[:, 1]), "x": state.particles.pos[0, 0]}


@pytest.mark.parametrize("kink", [0.0, 4.0])
def test_force_continuous_across_a_polyline_joint(kink):
    """Must-show 2: a disc sliding along a polyline (straight, or bent down by a few degrees)
    across its joint feels the same normal force on both sides of the joint: no spike (two
    contacts counted) and no drop (none counted)."""
    r, kn = 0.5e-3, 1e4
    drop = math.tan(math.radians(kink)) * 0.01
    walls = shapes.polyline([(-0.01, 0.0), (0.0, 0.0), (0.01, -drop)])
    parts = single_disc((-0.004, r), r, vel=(0.05, 0.0))  # v^2 / r = g / 2: it stays on the bend
    m = float(parts.mass[0])
    parts = parts.replace(pos=jnp.array([[-0.004, r - m * G / kn]]))
    params = dj.make_params(kn=kn, mu=0.0, eps=0.5)  # frictionless: no spin-up transient
    res = run_disc(parts, walls, params, 2800, (-0.011, -0.011), (0.011, 0.005), record_every=1, observe=slide_obs)
    x, fy = res.records["x"], -res.records["fy"]
    near = np.abs(x) < 2 * r
    assert near.sum() > 20 and x[-1] > 2 * r  # it crossed the joint
    if kink == 0:
        np.testing.assert_allclose(fy[near], m * G, rtol=1e-3)
    else:  # over the bend the disc rolls round the apex, lighter (centripetal), and rings
        # as it lands on the far side; a contact doubled or dropped at the joint would jump
        assert np.max(np.abs(np.diff(fy[near]))) < 0.1 * m * G
        assert np.min(fy[near]) > 0.3 * m * G and np.max(fy[near]) < 1.5 * m * G


def rest_obs(state, params):
    return {"force": state.wall_force, "vel": state.particles.vel[0]}


@pytest.mark.parametrize("shape", ["valley", "peak"])
def test_disc_at_rest_on_a_corner(shape):
    """A disc in a V valley touches both sides (two contacts, normal to each side); a disc
    balanced on the apex of a peak touches the apex once. Either way the walls carry m g."""
    r, kn, s = 0.5e-3, 1e4, 0.005
    params = dj.make_params(kn=kn, mu=0.5, eps=0.5)
    parts = single_disc((0.0, 0.0), r)
    m = float(parts.mass[0])
    if shape == "valley":  # sides at +-45 degrees: each carries m g / sqrt(2)
        walls = shapes.polyline([(-s, s), (0.0, 0.0), (s, s)])
        y = math.sqrt(2) * (r - m * G / math.sqrt(2) / kn)
    else:
        walls = shapes.polyline([(-s, -s), (0.0, 0.0), (s, -s)])
        y = r - m * G / kn
    parts = parts.replace(pos=jnp.array([[0.0, y]]))
    res = run_disc(parts, walls, params, 2000, (-2 * s, -2 * s), (2 * s, 2 * s), observe=rest_obs)
    f = res.records["force"][-1]
    np.testing.assert_allclose(f.sum(0), [0.0, -m * G], atol=1e-6 * m * G)
    if shape == "valley":
        np.testing.assert_allclose(np.abs(f), m * G / 2, rtol=1e-5)
    else:
        assert np.count_nonzero(np.abs(f[:, 1]) > 1e-3 * m * G) == 1
    assert np.max(np.abs(res.records["vel"])) < 1e-6


def drum_obs(state, params, config):
    b = state.bodies
    return {"power": b.power[0], "torque": b.torque[0], "spin": b.spin[0],
            "loss": dj.measure.contact_dissipation(state, params, config),
            "energy": dj.measure.kinetic_energy(state) + dj.measure.potential_energy(state, params)}


@pytest.mark.slow
def test_rotating_drum_power_equals_torque_omega_and_dissipation():
    """Must-show 5: a drum with four lifters started over 0.05 s and then turning a bed at
    constant omega. The recorded power is torque x spin step by step, and in steady rotation
    its time average equals the power dissipated in the contacts within 5 %."""
    R, omega = 0.012, 8.0
    drum = shapes.drum((0.0, 0.0), R, lifters=4, lifter_height=1.5e-3, lifter_width=1.5e-3, arcs_between=2, body=0)
    key = jax.random.PRNGKey(0)
    t = np.linspace(np.pi, 2 * np.pi, 25)
    poly = 0.0095 * np.stack([np.cos(t), np.sin(t)], axis=1)  # the lower half, clear of the lifters
    parts = dj.generate.fill_polygon(key, poly, [dj.generate.Subgroup(dj.generate.uniform(0.8e-3, 1.2e-3))], count=70)
    params = dj.make_params(kn=2e4, mu=0.5, eps=0.5)
    bodies = dj.make_bodies([[0.0, 0.0]], omega=[omega], ramp_time=[0.05])
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1.1 * R, -1.1 * R), (1.1 * R, 1.1 * R), walls=drum)
    obs = lambda s, p: drum_obs(s, p, cfg)
    res = dj.run(parts, params, cfg, 60_000, walls=drum, bodies=bodies, observe=obs, record_every=10, max_overlap=0.2)
    rec = res.records
    np.testing.assert_allclose(rec["power"], -rec["torque"] * rec["spin"], rtol=1e-12, atol=1e-15)
    t = (np.arange(len(rec["spin"])) + 1) * 10 * cfg.dt
    np.testing.assert_allclose(rec["spin"], omega * np.minimum(1.0, t / 0.05), rtol=1e-9)
    rec = {k: v[len(v) // 3:] for k, v in rec.items()}  # the first revolution settles the bed
    mean_power, mean_loss = np.mean(rec["power"]), np.mean(rec["loss"])
    assert mean_power > 0
    assert mean_loss == pytest.approx(mean_power, rel=0.05)
    # and the bed's mechanical energy is steady, so the balance is not a drift
    span = len(rec["energy"]) * 10 * cfg.dt
    assert abs(rec["energy"][-1] - rec["energy"][0]) / span < 0.1 * mean_power


def test_fill_inside_a_drum_outline():
    """The region inside an object: its outline (arcs sampled) filled to a count, every disc
    inside the shell and clear of the lifters."""
    R = 0.01
    shell = shapes.drum((0.0, 0.0), R, lifters=6, lifter_height=1e-3, lifter_width=1e-3, arcs_between=2)
    poly = shapes.outline(shell)
    parts = dj.generate.fill_polygon(jax.random.PRNGKey(2), poly, [dj.generate.Subgroup(dj.generate.constant(0.8e-3))], count=60)
    p, r = np.asarray(parts.pos), np.asarray(parts.radius)
    assert len(p) == 60 and np.all(np.linalg.norm(p, axis=1) + r <= R * (1 + 1e-9))
    qx, qy, _ = segments.closest_point(p[:, None, 0], p[:, None, 1], *(np.asarray(shell.a).T[:, None]),
                                       *(np.asarray(shell.b).T[:, None]), np.asarray(shell.bulge)[None])
    gap = np.min(np.hypot(np.asarray(qx) - p[:, None, 0], np.asarray(qy) - p[:, None, 1]), axis=1) - r
    assert gap.min() > -1e-6 * R  # polygon chords cut inside the arcs: no disc crosses the shell
    with pytest.raises(ValueError, match="chain"):
        shapes.outline(dj.join_walls(shell, shapes.circle((0.0, 0.0), 0.5 * R)))
