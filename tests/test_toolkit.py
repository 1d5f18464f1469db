"""The seed's measurement toolkit (issue 5, must-show 4 and section 3): surface bins, the
smoothing of bin sequences, flow through a sample line, granular temperature."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax import measure

G = 9.81


def test_smoothing_removes_short_wavelengths_and_keeps_long_ones():
    d_min, d_max = 0.75e-3, 1.5e-3
    h = d_min / 2  # the seed's bin size
    x = h * np.arange(400)
    lam = measure.smoothing_lambda(h, d_max)
    spikes = (np.arange(400) % 4 == 0).astype(float)  # a spike train of period d_max
    long = np.sin(2 * np.pi * x / (20 * d_max))
    s_spikes = np.asarray(measure.smooth_sequence(spikes, lam))
    s_long = np.asarray(measure.smooth_sequence(long, lam))
    assert np.std(s_spikes[20:-20]) < 0.1 * np.std(spikes)  # > 90 % of the variation removed
    assert np.max(np.abs(s_long - long)) < 0.05  # the long wave kept within 5 %
    # batched along an axis, the same
    both = np.asarray(measure.smooth_sequence(np.stack([spikes, long], axis=0), lam, axis=1))
    np.testing.assert_allclose(both, np.stack([s_spikes, s_long]), rtol=1e-10, atol=1e-12)


def test_flow_rate_through_a_line_for_a_constructed_stream():
    """A stream 10 discs wide falling at v through a 5 mm sample line: the net mass that crossed
    in dt equals the mass in the slab v dt above the line (counted one by one)."""
    rng = np.random.default_rng(0)
    pos0 = np.stack([rng.uniform(-2.5e-3, 2.5e-3, 2000), rng.uniform(0.0, 0.02, 2000)], axis=1)
    mass = rng.uniform(1e-3, 2e-3, 2000)
    v, dt = 0.5, 0.01
    pos1 = pos0 - np.array([0.0, v * dt])
    line = ((-2.0e-3, 0.01), (2.0e-3, 0.01))  # narrower than the stream: edges excluded
    crossed = measure.flow_through_line(jnp.asarray(pos0), jnp.asarray(pos1), jnp.asarray(mass),
                                        jnp.ones(2000, bool), *line)
    expect = mass[(pos0[:, 1] > 0.01) & (pos1[:, 1] <= 0.01) & (np.abs(pos0[:, 0]) <= 2e-3)].sum()
    assert expect > 0 and float(crossed) == pytest.approx(expect, rel=1e-12)  # left of a->b is up: positive
    rate = float(crossed) / dt
    density = mass.sum() / (5e-3 * 0.02)  # kg per m^2 of stream
    assert rate == pytest.approx(density * 4e-3 * v, rel=0.15)  # the stream's flux through 4 mm
    back = measure.flow_through_line(jnp.asarray(pos1), jnp.asarray(pos0), jnp.asarray(mass), jnp.ones(2000, bool), *line)
    assert float(back) == pytest.approx(-expect, rel=1e-12)


def test_granular_temperature_of_constructed_velocities():
    rng = np.random.default_rng(1)
    n = 20_000
    pos = rng.uniform(0, 0.01, (n, 2))
    sigma = 0.03
    parts = dj.make_discs(pos, 1e-5, vel=np.array([1.0, -0.5]) + sigma * rng.standard_normal((n, 2)))
    state = dj.SimState(particles=parts, contacts=None, walls=None, bodies=None, force=None, torque=None,
                        wall_force=None, wall_moment=None, step=None, diag=None)
    t = np.asarray(measure.granular_temperature(state, (0, 0), (0.01, 0.01), 0.0025))
    assert t.shape == (4, 4)
    np.testing.assert_allclose(t, sigma**2, rtol=0.1)  # per degree of freedom
    drift = dj.SimState(**{**state.__dict__, "particles": parts.replace(vel=jnp.broadcast_to(jnp.array([1.0, -0.5]), (n, 2)))})
    assert float(np.max(measure.granular_temperature(drift, (0, 0), (0.01, 0.01), 0.0025))) < 1e-20


@pytest.mark.slow
def test_surface_bins_carry_each_resting_disc_weight_under_it():
    r, kn = 0.5e-3, 1e4
    xs = np.array([1.2e-3, 4.1e-3, 7.3e-3])
    parts = dj.make_discs(np.stack([xs, np.full(3, r)], axis=1), r)
    m = float(parts.mass[0])
    parts = parts.replace(pos=parts.pos.at[:, 1].set(r - m * G / kn))  # at equilibrium
    floor = dj.make_walls([[0.0, 0.0]], [[0.01, 0.0]])
    params = dj.make_params(kn=kn, mu=0.5, eps=0.5)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (0.011, 0.005), walls=floor)
    state = dj.init_state(parts, floor, params, cfg)
    bin_size = 0.375e-3
    normal, along = (np.asarray(v) for v in measure.surface_bins(state, params, cfg, bin_size, 32))
    expect = np.zeros(32)
    expect[(xs // bin_size).astype(int)] = m * G
    np.testing.assert_allclose(normal[0], expect, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(along)) < 1e-12
    np.testing.assert_allclose(normal.sum(), -float(state.wall_force[0, 1]), rtol=1e-12)


@pytest.mark.slow
def test_finnie_wear_of_single_impacts_against_the_closed_form():
    """A disc shot at a floor at angle alpha (no gravity): the impact found from consecutive
    states has the launch speed and angle, and its wear is Finnie's closed form; the model's
    shape: zero at grazing incidence, 0.3 c m v^2 / p at tan(alpha) = 1/3 from both branches,
    maximal at alpha = atan(2/3) / 2 (16.8 degrees), zero at normal incidence."""
    impacts = jax.jit(measure.wall_impacts)
    v = 2.0
    for deg in (10.0, 18.43, 30.0, 60.0):
        a = np.radians(deg)
        r, dt = 0.5e-3, 2e-6
        start = np.array([0.0, r + 5.5 * v * np.sin(a) * dt])  # touches in the 6th step
        parts = dj.make_discs(start[None], r, vel=np.array([[v * np.cos(a), -v * np.sin(a)]]))
        floor = dj.make_walls([[-0.01, 0.0]], [[0.02, 0.0]])
        params = dj.make_params(kn=1e4, mu=0.3, eps=0.5, gravity=(0.0, 0.0))
        cfg = dj.make_config(parts, dt, (-0.011, -1e-3), (0.021, 0.004), walls=floor)
        state = dj.init_state(parts, floor, params, cfg)
        step = jax.jit(lambda s: dj.rollout(s, params, cfg, 1)[0])
        binned = jax.jit(lambda s0, s1: measure.impact_wear_bins(s0, s1, 1e9, 1e-3, 40, efficiency=0.1))
        found, total = [], np.zeros((1, 40))
        for _ in range(30):
            nxt = step(state)
            new, speed, angle, seg, qx, qy = (np.asarray(x) for x in impacts(state, nxt))
            found += [(s, an, x) for s, an, x in zip(speed[new], angle[new], qx[new])]
            total += np.asarray(binned(state, nxt))
            state = nxt
        assert len(found) == 1
        speed, angle, x_hit = found[0]
        assert speed == pytest.approx(v, rel=1e-12) and angle == pytest.approx(a, rel=1e-9)
        w = float(measure.finnie_wear(float(parts.mass[0]), speed, angle, hardness=1e9, efficiency=0.1))
        f = np.sin(2 * a) - 3 * np.sin(a) ** 2 if np.tan(a) <= 1 / 3 else np.cos(a) ** 2 / 3
        assert w == pytest.approx(0.1 * float(parts.mass[0]) * v**2 / 1e9 * f, rel=1e-9)
        # the binned wear of the steps: that one impact, in the bin of its contact point (1 mm bins from x = -0.01)
        expect = np.zeros(40)
        expect[int((x_hit + 0.01) // 1e-3)] = w
        np.testing.assert_allclose(total[0], expect, rtol=1e-12, atol=1e-30)
    wear = lambda deg: float(measure.finnie_wear(1.0, 1.0, np.radians(deg), 1.0, 1.0))
    k = np.degrees(np.arctan(1 / 3))
    assert wear(k - 1e-6) == pytest.approx(wear(k + 1e-6), rel=1e-5) == pytest.approx(0.3, rel=1e-5)
    angles = np.linspace(0.1, 89.9, 900)
    assert abs(angles[np.argmax([wear(x) for x in angles])] - np.degrees(0.5 * np.arctan(2 / 3))) < 0.2
    assert wear(0.0) == 0.0 and wear(90.0) == pytest.approx(0.0, abs=1e-15)


def _shifted_body_state(angle, ref):
    """Two touching discs approaching each other (they dissipate), one resting on a floor
    segment, and a body whose pose is (ref, angle)."""
    floor = dj.make_walls([(-0.02, 0.0)], [(0.02, 0.0)])
    pos = [(0.0031, 0.0051), (0.0049, 0.0051), (-0.01, 0.00099)]
    parts = dj.make_discs(pos, [0.001, 0.001, 0.001], vel=[(0.1, 0.0), (-0.1, 0.0), (0.0, -0.05)])
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.3)
    cfg = dj.make_config(parts, 1e-5, (-0.03, -0.01), (0.03, 0.03), walls=floor)
    bodies = dj.make_bodies([ref], angle0=[angle])
    return dj.init_state(parts, floor, params, cfg, bodies), params, cfg


@pytest.mark.slow
def test_collision_intensity_puts_each_contact_loss_at_its_contact_point():
    state, params, cfg = _shifted_body_state(0.0, (0.0, 0.0))
    lo, hi, b = (-0.012, -0.002), (0.008, 0.008), 0.002
    m = np.asarray(measure.collision_intensity(state, params, cfg, lo, hi, b))
    total = float(measure.contact_dissipation(state, params, cfg))
    assert total > 0
    np.testing.assert_allclose(m.sum() * b * b, total, rtol=1e-12)  # nothing lost, nothing counted twice
    hot = sorted(zip(*np.nonzero(m)))
    # the pair touches at x = 4.0 mm, y = 5.1 mm; the wall contact lies at (-10 mm, 0)
    assert hot == [(1, 1), (8, 3)]
    # bins moving with a body: turned by 90 degrees about (0.004, 0.0051), the pair's bin follows
    moved, _, _ = _shifted_body_state(np.pi / 2, (0.004, 0.0051))
    mb = np.asarray(measure.collision_intensity(moved, params, cfg, (-0.001, -0.001), (0.001, 0.001), 0.001,
                                                body=0))
    pair = 0.5 * float(jnp.sum(dj.forces.particle_pairs(
        state.particles.pos, state.particles.vel, state.particles.omega, state.particles, state.contacts.nbr_idx,
        state.contacts.nbr_xi, params, cfg, cfg.dt).response.dissipation))
    np.testing.assert_allclose(mb.sum() * 1e-6, pair, rtol=1e-12)  # only the pair lies in the small region


def test_bins_moving_with_a_body_see_the_body_frame():
    state, _, _ = _shifted_body_state(np.pi / 2, (0.004, 0.0051))
    q = np.asarray(measure.to_body_frame(state, state.particles.pos, 0))
    # world offsets (-0.9 mm, 0) and (+0.9 mm, 0) from the ref, seen by a body turned by +90 degrees
    np.testing.assert_allclose(q[:2], [[0.0, 0.0009], [0.0, -0.0009]], atol=1e-15)
    cell, shape = measure.bin_index(jnp.asarray(q), state.particles.active, (-0.002, -0.002), (0.002, 0.002), 0.001)
    assert shape == (4, 4) and np.asarray(cell).tolist() == [2 * 4 + 2, 2 * 4 + 1, 16]  # the third lies outside
    # the pair moves at +-0.1 m/s along world x, i.e. along the body's -y / +y: one bin each, so no temperature
    t = np.asarray(measure.granular_temperature(state, (-0.002, -0.002), (0.002, 0.002), 0.001, body=0))
    assert np.all(t == 0)
    both = np.asarray(measure.granular_temperature(state, (-0.002, -0.002), (0.002, 0.002), 0.004, body=0))
    np.testing.assert_allclose(both, [[0.1**2 / 2]], rtol=1e-12)  # one bin holding both: <|dv|^2>/2


@pytest.mark.slow
def test_chain_bins_follow_a_polyline_through_its_joints():
    """Discs resting on a flat floor of three joined segments, the middle one drawn from right
    to left: the chain's sequence has each disc's weight at its distance along the floor."""
    r, kn = 0.5e-3, 1e4
    xs = np.array([1.2e-3, 4.1e-3, 7.3e-3, 9.6e-3])
    parts = dj.make_discs(np.stack([xs, np.full(4, r)], axis=1), r)
    m = float(parts.mass[0])
    parts = parts.replace(pos=parts.pos.at[:, 1].set(r - m * G / kn))
    floor = dj.make_walls([[0.0, 0.0], [0.0065, 0.0], [0.0065, 0.0]], [[0.003, 0.0], [0.003, 0.0], [0.011, 0.0]])
    params = dj.make_params(kn=kn, mu=0.5, eps=0.5)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (0.012, 0.005), walls=floor)
    state = dj.init_state(parts, floor, params, cfg)
    b = 0.5e-3
    normal, _ = measure.surface_bins(state, params, cfg, b, 32)
    seq, s = measure.chain_bins(np.asarray(normal), floor, [0, 1, 2], b)
    seq = np.asarray(seq)
    assert len(seq) == 6 + 7 + 9 and s[0] == 0 and np.all(np.diff(s) > 0)
    np.testing.assert_allclose(seq.sum(), 4 * m * G, rtol=1e-9)
    for x in xs:  # each weight sits in the bin whose span holds its x along the chain
        k = int(np.searchsorted(s, x, side="right") - 1)
        assert seq[k] == pytest.approx(m * G, rel=1e-9)
    with pytest.raises(ValueError, match="share no end point"):
        measure.chain_bins(np.asarray(normal), floor, [0, 2], b)


def test_wall_power_bins_hold_each_sliding_disc_friction_power_under_it():
    """Discs resting on a floor and launched sideways without spin slide: each dissipates
    mu m g v0 in the bin under it; later, rolling and sliding, the bins sum to the model's
    whole dissipation (no disc touches another); the wear rate is that power over p h."""
    r, kn, mu = 0.5e-3, 1e4, 0.4
    xs, v0 = np.array([1.2e-3, 4.1e-3, 7.3e-3]), np.array([0.05, -0.1, 0.2])
    parts = dj.make_discs(np.stack([xs, np.full(3, r)], axis=1), r, vel=np.stack([v0, np.zeros(3)], axis=1))
    m = float(parts.mass[0])
    parts = parts.replace(pos=parts.pos.at[:, 1].set(r - m * G / kn))  # at equilibrium
    floor = dj.make_walls([[0.0, 0.0]], [[0.01, 0.0]])
    params = dj.make_params(kn=kn, mu=mu, eps=0.5)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-1e-3, -1e-3), (0.011, 0.005), walls=floor)
    state = dj.init_state(parts, floor, params, cfg)
    bin_size = 0.375e-3
    power = np.asarray(measure.wall_power_bins(state, params, cfg, bin_size, 32))
    expect = np.zeros(32)
    expect[(xs // bin_size).astype(int)] = mu * m * G * np.abs(v0)
    np.testing.assert_allclose(power[0], expect, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(measure.wear_rate(power, 1e9, bin_size, 0.1), 0.1 * power / (1e9 * bin_size), rtol=1e-15)
    observe = lambda s, p: (measure.wall_power_bins(s, p, cfg, bin_size, 32).sum(), measure.contact_dissipation(s, p, cfg))
    _, (binned, total) = jax.jit(lambda s: dj.rollout(s, params, cfg, 400, observe=observe, record_every=20))(state)
    assert float(np.min(total)) > 0
    np.testing.assert_allclose(binned, total, rtol=1e-12)


@pytest.mark.parametrize("dim", [2, 3])
def test_coordination_counts_each_contact_at_both_ends(dim):
    """A chain of four touching particles and one apart: 3 contacts, each at two particles, so
    6 / 5 contacts per particle, in the slots (2-D) and in the pair list (3-D)."""
    r = 1e-3
    x = np.array([0.0, 1.99, 3.98, 5.97, 12.0]) * r  # neighbours overlap by 0.01 r
    pos = np.stack([x] + [np.zeros_like(x)] * (dim - 1), axis=1)
    make = dj.make_discs if dim == 2 else dj.make_spheres
    parts = make(pos, np.full(5, r))
    params = dj.make_params(kn=1e3, gravity=(0.0,) * dim)
    lo, hi = (-0.01,) * dim, (0.02,) + (0.01,) * (dim - 1)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), lo, hi, max_neighbors=4)
    walls = dj.no_walls() if dim == 2 else dj.walls.planes.no_planes()
    state = dj.init_state(parts, walls, params, cfg)
    assert float(measure.coordination(state, cfg)) == pytest.approx(6 / 5)
