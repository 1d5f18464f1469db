"""The 3-D engine (spheres, planes, the linear and Hertz-Mindlin laws) against analytic results:
restitution and contact time, oblique impacts, sliding and rolling, a resting pile's load,
conservation laws, the neighbour list against brute force, and the door checks."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax import measure
from dem_jax.contact.hertz import effective_moduli, hertz_collision_time
from dem_jax.contact.linear import damping_ratio
from dem_jax.neighbors import brute_force_pairs, build_neighbors, build_pairs

R = 0.005  # [m] sphere radius
RHO = 2500.0
MASS = RHO * 4.0 / 3.0 * np.pi * R**3
T_C = 8e-4  # [s] every linear collision lasts this long (kn follows): one time step for all
BOX = ((0.0, 0.0, 0.0), (0.2, 0.1, 0.1))


def kn_for(eps, m_eff, t_c=T_C):
    """The normal stiffness [N/m] that makes a linear collision of reduced mass m_eff last t_c."""
    gamma = float(damping_ratio(eps))
    return m_eff * np.pi**2 / (t_c**2 * (1 - gamma**2))


def separation(state, params):
    p = state.particles
    return jnp.linalg.norm(p.pos[1] - p.pos[0]) - p.radius[0] - p.radius[1]


def head_on(params, model, dt, v=1.0, gap_steps=2.5, n_steps=300):
    """Two spheres approaching along x at relative speed v: (restitution, steps in contact)."""
    sp = dj.make_spheres([[0.05, 0.05, 0.05], [0.05 + 2 * R + gap_steps * v * dt, 0.05, 0.05]], R,
                         vel=[[v / 2, 0, 0], [-v / 2, 0, 0]], density=RHO)
    cfg = dj.make_config(sp, dt, *BOX, skin=0.004, contact_model=model)
    res = dj.run(sp, params, cfg, n_steps, observe=separation, record_every=1)
    vel = np.asarray(res.state.particles.vel)
    return (vel[1, 0] - vel[0, 0]) / v, int(np.sum(res.records < 0))


@pytest.mark.parametrize("eps", [0.1, 0.3, 0.5, 0.8, 1.0])
def test_linear_head_on_restitution_and_contact_time(eps):
    params = dj.make_params("linear", kn=kn_for(eps, MASS / 2), eps=eps, mu=0.3, gravity=(0, 0, 0))
    e_out, steps = head_on(params, "linear", T_C / 25)
    assert e_out == pytest.approx(eps, rel=0.01)
    assert steps == pytest.approx(25, abs=1)


def hertz_params(eps, **kw):
    return dj.make_params("hertz", youngs=5e6, poisson=0.3, eps=eps, mu=0.3, gravity=(0, 0, 0), **kw)


def hertz_time(v, m_eff=MASS / 2, r_eff=R / 2, youngs=5e6, poisson=0.3):
    y_eff = effective_moduli(youngs, poisson, youngs, poisson)[0]
    return float(hertz_collision_time(y_eff, r_eff, m_eff, v))


HERTZ_SLOW = pytest.mark.slow  # the Hertz twins of the linear checks: the long suite runs them


@pytest.mark.parametrize("eps", [0.1, pytest.param(0.3, marks=HERTZ_SLOW), 0.5, pytest.param(0.8, marks=HERTZ_SLOW), 1.0])
def test_hertz_restitution_is_the_one_set_and_independent_of_speed(eps):
    """LIGGGHTS' damping of the Hertz law gives a restitution within 2.5 % of the one set (it is
    exact for the linear law only), the same at every impact speed resolved with as many steps
    (the damped Hertz contact is scale-free)."""
    slow, _ = head_on(hertz_params(eps), "hertz", hertz_time(0.5) / 25, v=0.5, n_steps=400)
    fast, _ = head_on(hertz_params(eps), "hertz", hertz_time(2.0) / 25, v=2.0, n_steps=400)
    assert slow == pytest.approx(eps, rel=0.025)
    assert fast == pytest.approx(slow, rel=1e-6)


@pytest.mark.parametrize("v", [0.5, 2.0])
def test_elastic_hertz_contact_lasts_the_analytic_time(v):
    """t = 2.87 (m*^2 / (R* Y*^2 v))^(1/5): shorter for faster impacts."""
    dt = hertz_time(2.0) / 25
    _, steps = head_on(hertz_params(1.0), "hertz", dt, v=v, n_steps=400)
    assert steps * dt == pytest.approx(hertz_time(v), abs=1.01 * dt)


def test_hertz_stable_timestep_needs_an_impact_speed():
    sp = dj.make_spheres([[0.05, 0.05, 0.05]], R)
    with pytest.raises(ValueError, match="impact_speed"):
        dj.stable_timestep(sp, hertz_params(0.5))
    slow, fast = (dj.stable_timestep(sp, hertz_params(0.5), impact_speed=v) for v in (0.5, 5.0))
    assert fast < slow


def floor_impact(model_params, model, dt, vel, omega=(0, 0, 0), n_steps=200, gravity=None):
    """A sphere falling onto the floor plane z = 0 of a box; the final state's sphere."""
    h = R + 2.5 * abs(vel[2]) * dt
    sp = dj.make_spheres([[0.05, 0.05, h]], R, vel=[vel], omega=[omega], density=RHO)
    planes = dj.make_planes([[0, 0, 0]], [[0, 0, 1]])
    cfg = dj.make_config(sp, dt, *BOX, skin=0.004, walls=planes, contact_model=model)
    return dj.run(sp, model_params, cfg, n_steps, walls=planes).state


@pytest.mark.parametrize("axis", [0, 1])
def test_oblique_impact_sliding_throughout(axis):
    """A sphere that slides through the whole impact: the tangential impulse is mu times the
    normal one, so v_t drops by mu (1 + e) v_n and the spin grows by 5/2 of that over r,
    about the axis perpendicular to the slip and the normal."""
    eps, mu, vn, vt = 0.9, 0.1, 1.0, 2.0
    params = dj.make_params("linear", kn=kn_for(eps, MASS), eps=eps, mu=mu, gravity=(0, 0, 0))
    vel = [0.0, 0.0, -vn]
    vel[axis] = vt
    p = floor_impact(params, "linear", T_C / 40, vel).particles
    v, w = np.asarray(p.vel)[0], np.asarray(p.omega)[0]
    e_out = v[2] / vn
    assert e_out == pytest.approx(eps, rel=0.01)
    dv = vt - v[axis]
    # The unclamped normal force turns slightly attractive as the contact opens; mu |F_n|
    # counts that tail too, a few tenths of a percent at eps = 0.9.
    assert dv == pytest.approx(mu * (1 + e_out) * vn, rel=5e-3)
    assert v[1 - axis] == pytest.approx(0.0, abs=1e-12)
    spin = np.zeros(3)
    spin[1 - axis] = (1 if axis == 0 else -1) * 2.5 * dv / R  # omega = (5 / 2 r) dv about (n x slip)
    np.testing.assert_allclose(w, spin, rtol=1e-9, atol=1e-9)


def incline(mu, theta, n_steps, v0=0.0, eps=0.3):
    """A sphere on the floor z = 0 under gravity tilted by theta (an incline along x), started at
    speed v0 along x without spin; returns (times, x-velocity, spin about y times r)."""
    g = 9.81
    gravity = (g * np.sin(theta), 0.0, -g * np.cos(theta))
    params = dj.make_params("linear", kn=kn_for(eps, MASS), eps=eps, mu=mu, gravity=gravity)
    sp = dj.make_spheres([[0.01, 0.05, R - MASS * g * np.cos(theta) / params.kn]], R, vel=[[v0, 0, 0]], density=RHO)
    planes = dj.make_planes([[0, 0, 0]], [[0, 0, 1]])
    dt = T_C / 25
    cfg = dj.make_config(sp, dt, (0, 0, -0.01), (0.5, 0.1, 0.05), skin=0.004, walls=planes)

    def obs(state, params):
        p = state.particles
        return jnp.stack([p.vel[0, 0], p.omega[0, 1] * p.radius[0]])

    res = dj.run(sp, params, cfg, n_steps, walls=planes, observe=obs, record_every=10)
    return res.times, res.records[:, 0], res.records[:, 1]


def test_sliding_to_rolling_on_a_flat_floor():
    """v = v0 - mu g t, omega r = 5/2 mu g t until they meet at t* = 2 v0 / (7 mu g); then
    it rolls on at 5/7 v0."""
    v0, mu, g = 0.5, 0.2, 9.81
    t_star = 2 * v0 / (7 * mu * g)
    times, v, wr = incline(mu, 0.0, 2500, v0=v0)
    slip = v - wr
    sliding = times < 0.9 * t_star
    np.testing.assert_allclose(v[sliding], v0 - mu * g * times[sliding], atol=2e-3 * v0)
    np.testing.assert_allclose(wr[sliding], 2.5 * mu * g * times[sliding], atol=2e-3 * v0)
    t_roll = times[np.argmax(slip < 1e-3 * v0)]
    assert t_roll == pytest.approx(t_star, rel=0.03)
    late = times > 1.2 * t_star
    np.testing.assert_allclose(v[late], 5 / 7 * v0, rtol=5e-3)


@pytest.mark.parametrize("mu, rolls", [(0.3, True), (0.05, False)])
def test_sphere_on_an_incline_rolls_or_slides(mu, rolls):
    """From rest on a 20 degree incline: with mu >= 2/7 tan(theta) it rolls without slipping,
    a = 5/7 g sin(theta); below, it slides, a = g (sin - mu cos) and r omega' = 5/2 mu g cos."""
    theta, g = np.deg2rad(20.0), 9.81
    assert (mu >= 2 / 7 * np.tan(theta)) == rolls
    times, v, wr = incline(mu, theta, 1500)
    late = times > 0.01
    if rolls:
        a = 5 / 7 * g * np.sin(theta)
        np.testing.assert_allclose(wr[late], v[late], rtol=2e-3)
        np.testing.assert_allclose(v[late], a * times[late], rtol=0.01)
    else:
        a = g * (np.sin(theta) - mu * np.cos(theta))
        np.testing.assert_allclose(v[late], a * times[late], rtol=0.01)
        np.testing.assert_allclose(wr[late], 2.5 * mu * g * np.cos(theta) * times[late], rtol=0.01)


def lattice(n_side, spacing, origin, jitter=0.0, seed=0):
    rng = np.random.default_rng(seed)
    pts = np.array(list(itertools.product(range(n_side), repeat=3)), np.float64) * spacing + origin
    return pts + rng.uniform(-jitter, jitter, pts.shape)


@pytest.mark.parametrize("model", ["linear", pytest.param("hertz", marks=HERTZ_SLOW)])
def test_resting_pile_floor_load_equals_its_weight(model):
    """27 spheres dropped into a box with frictionless side walls settle; the floor then
    carries their weight, and the side walls none of it."""
    pos = lattice(3, 2.2 * R, (0.006, 0.006, 0.006), jitter=0.05 * R)
    sp = dj.make_spheres(pos, R, density=RHO)
    lo, hi = (0.0, 0.0, 0.0), (0.034, 0.034, 0.06)
    planes = dj.box_planes(lo, hi, open_top=True)
    g = 9.81
    if model == "linear":
        params = dj.make_params("linear", kn=2e3, eps=0.3, mu=0.5, mu_wall=0.0, gravity=(0, 0, -g))
        dt = dj.stable_timestep(sp, params, 25)
    else:
        params = dj.make_params("hertz", youngs=1e6, eps=0.3, mu=0.5, mu_wall=0.0, gravity=(0, 0, -g))
        dt = dj.stable_timestep(sp, params, 25, impact_speed=1.0)
    cfg = dj.make_config(sp, dt, lo, hi, walls=planes, contact_model=model, max_neighbors=16)
    state = dj.run(sp, params, cfg, 8000, walls=planes).state
    weight = 27 * MASS * g
    floor = np.asarray(state.wall_force)[4]  # planes: x lo, x hi, y lo, y hi, z lo
    assert np.max(np.abs(np.asarray(state.particles.vel))) < 1e-3
    assert floor[2] == pytest.approx(-weight, rel=1e-3)
    np.testing.assert_allclose(np.asarray(state.wall_force)[:4, 2], 0.0, atol=1e-12)


def gas(n_side=4, seed=1, periodic=False):
    """A cube of spheres with random velocities and spins in a box without gravity."""
    rng = np.random.default_rng(seed)
    pos = lattice(n_side, 2.4 * R, (0.01, 0.01, 0.01))
    n = len(pos)
    sp = dj.make_spheres(pos, R * rng.uniform(0.8, 1.0, n), density=RHO, vel=rng.normal(0, 0.3, (n, 3)),
                         omega=rng.normal(0, 30.0, (n, 3)))
    return sp


@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_momentum_and_angular_momentum_conserved_without_walls(mu):
    """Pair forces are equal and opposite: total momentum stays put to round-off. Without
    friction the angular momentum (orbital + spin) does too; with friction the torques use the
    radii as lever arms (as LAMMPS does), whose sum exceeds the centre distance by the overlap,
    so the angular momentum drifts by about the overlap's share of the radius."""
    sp = gas()
    params = dj.make_params("linear", kn=1e3, eps=0.5, mu=mu, gravity=(0, 0, 0))
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 25), (-0.2,) * 3, (0.3,) * 3, max_neighbors=16)
    s0 = dj.init_state(sp, dj.no_planes(), params, cfg)
    state = dj.run(s0, params, cfg, 1500).state
    assert float(measure.kinetic_energy(state)) < 0.9 * float(measure.kinetic_energy(s0))  # it collided
    p0 = np.asarray(measure.momentum(s0))
    np.testing.assert_allclose(np.asarray(measure.momentum(state)), p0, atol=1e-14)
    l0, l1 = np.asarray(measure.angular_momentum(s0)), np.asarray(measure.angular_momentum(state))
    np.testing.assert_allclose(l1, l0, rtol=1e-12 if mu == 0 else 3e-3, atol=1e-17)


@pytest.mark.parametrize("model", ["linear", pytest.param("hertz", marks=HERTZ_SLOW)])
def test_elastic_frictionless_gas_in_a_box_conserves_energy(model):
    sp = gas()
    planes = dj.box_planes((0, 0, 0), (0.06, 0.06, 0.06))
    if model == "linear":
        params = dj.make_params("linear", kn=1e3, eps=1.0, mu=0.0, gravity=(0, 0, -9.81))
        dt = dj.stable_timestep(sp, params, 50)
    else:
        params = dj.make_params("hertz", youngs=1e6, eps=1.0, mu=0.0, gravity=(0, 0, -9.81))
        dt = dj.stable_timestep(sp, params, 50, impact_speed=3.0)
    cfg = dj.make_config(sp, dt, (0, 0, 0), (0.06, 0.06, 0.06), walls=planes, max_neighbors=16, contact_model=model)

    def energy(state, params):
        return measure.kinetic_energy(state) + measure.potential_energy(state, params) + \
            measure.elastic_energy(state, params, cfg)

    res = dj.run(sp, params, cfg, 3000, walls=planes, observe=energy, record_every=100)
    e0 = float(energy(dj.init_state(sp, planes, params, cfg), params))
    drift = np.max(np.abs(res.records - e0)) / e0
    assert drift < 2e-3


def test_dissipated_energy_balances_the_loss():
    """With damping and friction, E(0) - E(t) equals the dissipated work, the integral of the
    contact model's dissipation (trapezoidal over steps)."""
    sp = gas()
    planes = dj.box_planes((0, 0, 0), (0.06, 0.06, 0.06))
    params = dj.make_params("linear", kn=1e3, eps=0.5, mu=0.4, gravity=(0, 0, -9.81))
    cfg = dj.make_config(sp, dj.stable_timestep(sp, params, 50), (0, 0, 0), (0.06, 0.06, 0.06), walls=planes,
                         max_neighbors=16)

    def obs(state, params):
        e = measure.kinetic_energy(state) + measure.potential_energy(state, params) + \
            measure.elastic_energy(state, params, cfg)
        return jnp.stack([e, measure.contact_dissipation(state, params, cfg)])

    s0 = dj.init_state(sp, planes, params, cfg)
    res = dj.run(s0, params, cfg, 2000, observe=obs, record_every=1)
    e = np.concatenate([[float(obs(s0, params)[0])], res.records[:, 0]])
    loss = np.concatenate([[float(obs(s0, params)[1])], res.records[:, 1]])
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * (loss[1:] + loss[:-1]) * cfg.dt)])
    assert e[0] - e[-1] > 0.3 * e[0]
    np.testing.assert_allclose(e[0] - e, dissipated, atol=0.01 * e[0])


@pytest.mark.parametrize("periodic", ["", "x", "yz", "xyz"])
def test_neighbor_list_matches_brute_force_in_3d(periodic):
    rng = np.random.default_rng(5)
    n, side = 300, 0.06
    r = rng.uniform(0.6e-3, 1.5e-3, n)
    pos = rng.uniform(0, side, (n, 3))
    pos[:3] = [[0.0, 0.0, 0.0], [side, side, side], [0.5 * side, 0.0, side]]  # on the seams
    sp = dj.make_spheres(pos, r)
    axes = {f"periodic_{a}": True for a in periodic}
    cfg = dj.make_config(sp, 1e-6, (0, 0, 0), (side, side, side), skin=0.3e-3, max_neighbors=32, **axes)
    close = brute_force_pairs(pos, r, np.ones(n, bool), cfg.skin, periods=[side if a in periodic else None for a in "xyz"])
    idx, need = jax.jit(build_neighbors, static_argnums=1)(sp, cfg)
    idx = np.asarray(idx)
    found = {(i, int(j)) for i in range(n) for j in idx[i] if j < n}
    assert found == {(i, j) for i, j in zip(*np.nonzero(close))}
    assert int(need) == close.sum(1).max()
    # the pair list the force path works on: each pair i < j once, in ascending order of i
    pair_i, pair_j, _, count = jax.jit(build_pairs, static_argnums=1)(jnp.asarray(idx), cfg.pair_capacity(n))
    pair_i, pair_j = np.asarray(pair_i), np.asarray(pair_j)
    real = pair_i < n
    assert int(count) == real.sum() == np.triu(close).sum()
    assert set(zip(pair_i[real].tolist(), pair_j[real].tolist())) == set(zip(*np.nonzero(np.triu(close))))
    assert np.all(np.diff(pair_i) >= 0) and np.all(pair_j[~real] == n)


def pile(n_side=4):
    """A loose lattice of spheres above a floor that settles into a denser pile."""
    pos = lattice(n_side, 2.3 * R, (0.006, 0.006, R * 1.2))
    sp = dj.make_spheres(pos, R, density=RHO)
    planes = dj.make_planes([[0, 0, 0]], [[0, 0, 1]])
    params = dj.make_params("linear", kn=2e3, eps=0.3, mu=0.5, gravity=(0, 0, -9.81))
    return sp, planes, params, dj.stable_timestep(sp, params, 25)


def test_pair_overflow_names_max_pairs_and_growth_equals_ample_capacity():
    """A pile whose contacts outgrow a pair list of 4 entries stops with PAIR_OVERFLOW naming
    max_pairs and the count needed; grown, it runs as with ample capacity (the same pairs in
    the same order)."""
    sp, planes, params, dt = pile()
    cfg = dj.make_config(sp, dt, (-0.05, -0.05, -0.01), (0.1, 0.1, 0.1), walls=planes, max_neighbors=16, max_pairs=4)
    with pytest.raises(dj.SimulationError, match="max_pairs=4 but") as err:
        dj.run(sp, params, cfg, 3000, walls=planes)
    assert err.value.needed["max_pairs"] > 4 and err.value.code & dj.ErrorCode.PAIR_OVERFLOW
    grown = dj.run(sp, params, cfg, 3000, walls=planes, grow=True)
    ample = dj.run(sp, params, cfg.replace(max_pairs=None), 3000, walls=planes)
    assert 4 < grown.config.max_pairs < ample.state.contacts.pair_i.shape[0]
    assert int(jnp.sum(grown.state.contacts.pair_i < sp.n)) > 4
    np.testing.assert_array_equal(np.asarray(grown.state.particles.pos), np.asarray(ample.state.particles.pos))


@pytest.mark.slow  # compile-heavy; the 2-D twin stays in the default suite
def test_spring_history_survives_rebuilds():
    """A sheared pile run with a rebuild every step and with the adaptive rebuild gives the same
    motion: the tangential springs of persisting contacts are carried over."""
    pos = lattice(3, 2.05 * R, (0.006, 0.006, R * 1.02))
    sp = dj.make_spheres(pos, R, density=RHO, vel=np.tile([0.05, 0.02, 0.0], (27, 1)))
    planes = dj.make_planes([[0, 0, 0]], [[0, 0, 1]])
    params = dj.make_params("linear", kn=2e3, eps=0.5, mu=0.5, gravity=(0, 0, -9.81))
    dt = dj.stable_timestep(sp, params, 25)
    out = []
    for rebuild in ("adaptive", "fixed"):
        cfg = dj.make_config(sp, dt, (-0.05, -0.05, -0.01), (0.1, 0.1, 0.1), walls=planes, max_neighbors=16,
                             rebuild=rebuild, rebuild_every=1)
        state = dj.run(sp, params, cfg, 600, walls=planes).state
        out.append((np.asarray(state.particles.pos), np.asarray(state.particles.omega), int(state.diag.n_rebuilds)))
    (pos_a, w_a, n_a), (pos_f, w_f, n_f) = out
    assert n_f > 10 * n_a
    np.testing.assert_allclose(pos_f, pos_a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w_f, w_a, rtol=0, atol=1e-8)


def test_door_checks_name_what_to_change():
    sp = dj.make_spheres([[0.05, 0.05, 0.05]], R)
    lin = dj.make_params("linear", gravity=(0, 0, -9.81))
    cfg = dj.make_config(sp, 1e-5, (0, 0, 0), (0.1, 0.1, 0.1))
    with pytest.raises(ValueError, match="spheres take Planes"):
        dj.run(sp, lin, cfg, 10, walls=dj.box_walls((0, 0), (0.1, 0.1)))
    with pytest.raises(ValueError, match="gravity as 3 components"):
        dj.run(sp, dj.make_params("linear"), cfg, 10)
    with pytest.raises(ValueError, match="overlaps plane 0"):
        dj.run(sp, lin, cfg, 10, walls=dj.make_planes([[0, 0, 0.048]], [[0, 0, 1]]))
    discs = dj.make_discs([[0.05, 0.05]], R)
    with pytest.raises(ValueError, match="contact model 'hertz' has no 2-D form"):  # the other way round
        dj.run(discs, dj.make_params("hertz"), dj.make_config(discs, 1e-6, (0, 0), (0.1, 0.1), contact_model="hertz"), 10)
    with pytest.raises(ValueError, match="2-D one for discs"):
        dj.run(dj.make_discs([[0.05, 0.05]], R), lin, cfg, 10)
    with pytest.raises(ValueError, match="Poisson|poisson"):
        dj.run(sp, dj.make_params("hertz", poisson=0.6), cfg.replace(contact_model="hertz"), 10)
    with pytest.raises(ValueError, match="zero"):
        dj.make_planes([[0, 0, 0]], [[0, 0, 0]])
    hertz = dj.make_params("hertz", youngs=5e6, gravity=(0, 0, -9.81))
    fall = 2 * np.sqrt(2 * 9.81 * 0.1)  # two spheres falling across the domain, head on
    t_c = hertz_time(fall, m_eff=MASS, r_eff=R)
    with pytest.raises(ValueError, match="SimConfig.dt=.* exceeds the stable limit"):
        dj.run(sp, hertz, cfg.replace(contact_model="hertz", dt=t_c / 15), 10)


def short_3d_run(model):
    """Eight spheres thrown at each other and at a floor: (initial state, params, config)."""
    rng = np.random.default_rng(2)
    pos = lattice(2, 2.3 * R, (0.02, 0.02, R + 1e-3), jitter=0.1 * R, seed=3)
    sp = dj.make_spheres(pos, R, density=RHO, vel=rng.normal(0, 0.3, (8, 3)), omega=rng.normal(0, 20, (8, 3)))
    planes = dj.make_planes([[0, 0, 0]], [[0, 0, 1]])
    if model == "linear":
        params = dj.make_params("linear", kn=2e3, eps=0.5, mu=0.4, gravity=(0, 0, -9.81))
        dt = dj.stable_timestep(sp, params, 25)
    else:
        params = dj.make_params("hertz", youngs=1e6, eps=0.5, mu=0.4, gravity=(0, 0, -9.81))
        dt = dj.stable_timestep(sp, params, 25, impact_speed=2.0)
    cfg = dj.make_config(sp, dt, (-0.05, -0.05, -0.01), (0.1, 0.1, 0.1), walls=planes, max_neighbors=8,
                         contact_model=model)
    return dj.init_state(sp, planes, params, cfg), params, cfg


@pytest.mark.slow  # compile-heavy (reverse mode through 3-D steps); the 2-D gradient checks stay in the default suite
@pytest.mark.parametrize("model", ["linear", "hertz"])
def test_gradient_of_a_3d_run_matches_central_differences(model):
    """d(final kinetic energy + mean height)/d(mu, eps, stiffness) by reverse mode through 400
    steps (several impacts, sliding and sticking) against central differences, float64."""
    state, params, cfg = short_3d_run(model)
    stiff = "kn" if model == "linear" else "youngs"

    def outcome(theta):
        mu, eps, k = theta
        p = params.replace(mu=jnp.full_like(params.mu, mu), mu_wall=jnp.full_like(params.mu_wall, mu),
                           eps=jnp.full_like(params.eps, eps), eps_wall=jnp.full_like(params.eps_wall, eps),
                           **{stiff: jnp.full_like(getattr(params, stiff), k)})
        final, _ = dj.rollout(state, p, cfg, 400, checkpoint=True)
        return measure.kinetic_energy(final) * 1e3 + jnp.mean(final.particles.pos[:, 2]) * 1e2

    theta = jnp.array([0.4, 0.5, float(np.asarray(getattr(params, stiff)).reshape(-1)[0])])
    grad = np.asarray(jax.jit(jax.grad(outcome))(theta))
    f = jax.jit(outcome)
    for k in range(3):
        h = 1e-5 * float(theta[k])
        fd = (float(f(theta.at[k].add(h))) - float(f(theta.at[k].add(-h)))) / (2 * h)
        assert grad[k] == pytest.approx(fd, rel=1e-4), (k, grad[k], fd)

    def contacts(s, params):
        return jnp.stack([jnp.sum(measure.pair_overlaps(s, cfg) > 0), jnp.sum(measure.wall_overlaps(s) > 0)])

    seen = np.asarray(dj.rollout(state, params, cfg, 400, observe=contacts, record_every=10)[1])
    assert seen[:, 0].max() > 0 and seen[:, 1].max() > 0  # the run has pair and wall contacts


@pytest.mark.slow  # compile-heavy; the 2-D ensembles stay in the default suite
def test_an_ensemble_of_3d_runs_equals_its_members_run_alone():
    """Three pours of spheres stacked into one vmapped run: each member's end state is the one
    its own run reaches."""
    planes = dj.box_planes((0, 0, 0), (0.06, 0.06, 0.06))
    params = dj.make_params("linear", kn=1e3, eps=0.5, mu=0.4, gravity=(0, 0, -9.81))
    members = [gas(seed=k) for k in range(3)]
    cfg = dj.make_config(members[0], dj.stable_timestep(members[0], params, 25), (0, 0, 0), (0.06, 0.06, 0.06),
                         walls=planes, max_neighbors=16, rebuild="fixed", rebuild_every=5)
    states = [dj.init_state(sp, planes, params, cfg) for sp in members]
    batch, cfg = dj.ensemble.stack(states, cfg)
    final, _, flags = dj.ensemble.run_ensemble(batch, params, cfg, 500)
    assert not flags.any()
    for k, s in enumerate(states):
        alone = dj.run(s, params, cfg, 500).state
        np.testing.assert_allclose(np.asarray(final.particles.pos[k]), np.asarray(alone.particles.pos), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(final.particles.omega[k]), np.asarray(alone.particles.omega), rtol=0,
                                   atol=1e-9)
