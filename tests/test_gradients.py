"""Gradients through whole runs: AD against central finite differences (float64),
forward against reverse mode, vmap of gradients against a loop.

Finite differences of a DEM run see discrete events (a contact starting one step earlier)
that AD of the discrete map cannot; the step h is chosen below the spacing of such events,
and the bed is pre-settled so that most contacts persist while a driven wall shears it
(both sticking and sliding contacts occur).
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj

NAMES = ["mu", "eps", "kn", "kt", "mu_wall", "eps_wall", "wall_speed"]
THETA0 = np.array([0.5, 0.5, 1e4, 3e3, 0.4, 0.6, 0.01])
H = np.array([1e-6, 1e-6, 1e-3, 1e-3, 1e-6, 1e-6, 1e-8])


@functools.lru_cache(maxsize=1)
def settled_bed():
    parts = dj.generate.lattice_discs(jax.random.PRNGKey(0), 60, (0.0, 0.0), 0.01, 0.8e-3, 1.2e-3, gap=0.0)
    walls = dj.box_walls((0.0, 0.0), (0.01, 0.02))
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.3)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (0.011, 0.021), rebuild="fixed", rebuild_every=10, skin=0.4e-3, walls=walls)
    res = dj.run(parts, params, cfg, 6000, walls=walls)
    p = res.state.particles
    state = res.state.replace(particles=p.replace(vel=0 * p.vel, omega=0 * p.omega))
    return state, res.config


def to_params(theta, like):
    mu, eps, kn, kt, mu_w, eps_w, _ = theta
    full = lambda v: jnp.full((1, 1), v)
    return like.replace(mu=full(mu), eps=full(eps), kn=kn, kt=kt, mu_wall=full(mu_w), eps_wall=full(eps_w))


def shear_force(theta, n_steps=800, checkpoint=False):
    """Mean shear force [N] on the left wall while the floor slides at theta[6] m/s."""
    state, cfg = settled_bed()
    params = to_params(theta, dj.make_params(kn=1e4))
    floor = 0  # box_walls: segment 0 is the floor
    walls = state.walls.replace(vel=state.walls.vel.at[floor, 0].set(theta[6]))
    s0 = state.replace(walls=walls)
    _, rec = dj.rollout(s0, params, cfg, n_steps, observe=lambda s, p: s.wall_force[3, 1], record_every=10, checkpoint=checkpoint)
    return jnp.mean(rec)


@pytest.fixture(scope="module", autouse=True)
def _bed_built_outside_any_trace():
    settled_bed()  # cached; building it under jit would trace its random draws


@pytest.fixture(scope="module")
def ad_grad():
    return np.asarray(jax.jit(jax.grad(shear_force))(jnp.asarray(THETA0)))


@pytest.mark.parametrize("i", range(len(NAMES)), ids=NAMES)
def test_grad_matches_central_differences(ad_grad, i):
    f = jax.jit(shear_force)
    e = np.zeros(len(THETA0))
    e[i] = H[i]
    fd = float((f(jnp.asarray(THETA0 + e)) - f(jnp.asarray(THETA0 - e))) / (2 * H[i]))
    assert abs(fd) > 0
    assert ad_grad[i] == pytest.approx(fd, rel=1e-4)


def test_run_has_sticking_and_sliding_contacts():
    state, cfg = settled_bed()
    theta = jnp.asarray(THETA0)
    params = to_params(theta, dj.make_params(kn=1e4))
    walls = state.walls.replace(vel=state.walls.vel.at[0, 0].set(THETA0[6]))
    s, _ = jax.jit(lambda s, p: dj.rollout(s, p, cfg, 800))(state.replace(walls=walls), params)
    spring = np.abs(np.asarray(s.contacts.nbr_xi)) * THETA0[3]
    cap = THETA0[0] * THETA0[2] * np.asarray(dj.measure.pair_overlaps(s, cfg))  # mu k_n overlap
    touching = cap > 0
    sliding = touching & (spring > 0.98 * cap)
    sticking = touching & (spring < 0.9 * cap)
    assert sliding.sum() >= 4 and sticking.sum() >= 40


def test_forward_and_reverse_mode_agree(ad_grad):
    jac = np.asarray(jax.jit(jax.jacfwd(shear_force))(jnp.asarray(THETA0)))
    np.testing.assert_allclose(jac, ad_grad, rtol=1e-8)


@pytest.mark.slow
def test_vmap_of_gradients_equals_a_loop():
    thetas = jnp.asarray(THETA0) * jnp.linspace(0.9, 1.1, 8)[:, None]
    g = jax.jit(jax.grad(functools.partial(shear_force, n_steps=200)))
    batched = jax.jit(jax.vmap(jax.grad(functools.partial(shear_force, n_steps=200))))(thetas)
    looped = jnp.stack([g(t) for t in thetas])
    np.testing.assert_allclose(batched, looped, rtol=1e-9)


@pytest.mark.slow
def test_adaptive_policy_is_differentiable():
    """The adaptive rebuild (a lax.cond) differentiates like the fixed schedule."""
    state, cfg = settled_bed()
    acfg = cfg.replace(rebuild="adaptive")

    def f(theta, config):
        params = to_params(theta, dj.make_params(kn=1e4))
        walls = state.walls.replace(vel=state.walls.vel.at[0, 0].set(theta[6]))
        _, rec = dj.rollout(state.replace(walls=walls), params, config, 400, observe=lambda s, p: s.wall_force[3, 1], record_every=10)
        return jnp.mean(rec)

    ga = jax.jit(jax.grad(lambda t: f(t, acfg)))(jnp.asarray(THETA0))
    gf = jax.jit(jax.grad(lambda t: f(t, cfg)))(jnp.asarray(THETA0))
    np.testing.assert_allclose(ga, gf, rtol=1e-6)


@pytest.mark.slow
def test_checkpointed_reverse_mode_equals_plain():
    state, cfg = settled_bed()

    def f(theta, checkpoint):
        params = to_params(theta, dj.make_params(kn=1e4))
        s, rec = dj.rollout(state, params, cfg, 200, observe=lambda s, p: s.wall_force[0, 1], record_every=10, checkpoint=checkpoint)
        return jnp.mean(rec)

    plain = jax.grad(lambda t: f(t, False))(jnp.asarray(THETA0))
    ckpt = jax.grad(lambda t: f(t, True))(jnp.asarray(THETA0))
    np.testing.assert_allclose(ckpt, plain, rtol=1e-9)  # recomputation fuses differently: round-off only


def _grad_peak_bytes(n_steps, checkpoint):
    """Peak bytes (XLA's compiled memory analysis) of the gradient of the shear force."""
    f = functools.partial(shear_force, n_steps=n_steps, checkpoint=checkpoint)
    m = jax.jit(jax.grad(f)).lower(jnp.asarray(THETA0)).compile().memory_analysis()
    return m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes


@pytest.mark.slow
def test_checkpointed_reverse_memory_grows_like_sqrt_T():
    """10x the horizon: checkpointed reverse mode needs < 4x the memory (sqrt(10) = 3.2); plain
    reverse mode, which keeps every step's state, needs > 8x (this is what the test tells apart)."""
    ck = [_grad_peak_bytes(t, True) for t in (2_000, 20_000)]
    plain = [_grad_peak_bytes(t, False) for t in (2_000, 20_000)]
    assert ck[1] < 4 * ck[0], ck
    assert plain[1] > 8 * plain[0], plain
    assert ck[1] < plain[1] / 4, (ck, plain)


@pytest.mark.slow
def test_gradient_is_finite_after_1e5_steps():
    """Forward mode (O(1) memory) through 10^5 steps of the sheared bed."""
    f = functools.partial(shear_force, n_steps=100_000)
    jac = np.asarray(jax.jit(jax.jacfwd(lambda mu_eps: f(jnp.asarray(THETA0).at[:2].set(mu_eps))))(jnp.asarray(THETA0[:2])))
    assert np.all(np.isfinite(jac)) and np.all(jac != 0)


def test_gradient_hygiene_at_degenerate_points():
    """No NaN/inf at eps -> 1, at exactly touching contacts, at zero relative velocity,
    and with padding rows present."""
    r = 1e-3
    pos = [[0.004, r], [0.004 + 2 * r, r], [0.008, 0.005], [0.0, 0.0]]  # pair 0-1 exactly touching
    parts = dj.make_discs(pos, r, active=[True, True, True, False])  # row 3 is padding
    walls = dj.box_walls((-0.001, 0.0), (0.012, 0.01))
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-0.002, -0.001), (0.013, 0.011), walls=walls)
    state = jax.jit(dj.init_state, static_argnums=3)(parts, walls, params, cfg)

    def f(theta):
        mu, eps = theta
        p = params.replace(mu=jnp.full((1, 1), mu), eps=jnp.full((1, 1), eps), mu_wall=jnp.full((1, 1), mu), eps_wall=jnp.full((1, 1), eps))
        s, rec = dj.rollout(state, p, cfg, 50, observe=lambda s, q: s.wall_force[0, 1], record_every=10)
        return jnp.mean(rec) + jnp.sum(s.particles.pos)

    grad = jax.jit(jax.grad(f))
    for theta in ([0.5, 1.0], [0.0, 0.5], [0.5, 1.0 - 1e-12]):
        g = np.asarray(grad(jnp.asarray(theta)))
        assert np.all(np.isfinite(g)), theta


@pytest.mark.slow
def test_force_derivative_at_rest_has_nothing_from_slots_off_contact():
    """Discs at rest: every slot off contact (a separated neighbour, padding, a wall within the
    skin) has trial = limit = 0, a tie of the Coulomb limit. The jvp of the contact forces with
    respect to the velocities must equal central differences there (the forces are linear in
    the velocities while all contacts stick), i.e. those slots add nothing to the derivative."""
    from dem_jax.forces import compute_forces

    r = 1e-3
    pos = [[0.004, 0.95 * r], [0.004 + 1.9 * r, 0.95 * r], [0.004 + 4.3 * r, 0.95 * r], [0.004 + 1.9 * r, 3.1 * r],
           [0.012 - 1.3 * r, 5 * r]]
    # 0-1 overlap; 1-2 and 1-3 apart within the skin; 0, 1, 2 on the floor; 4 near the right wall
    parts = dj.make_discs(pos, r)
    walls = dj.box_walls((0.0, 0.0), (0.012, 0.01))
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-0.001, -0.001), (0.013, 0.011), skin=0.5 * r, walls=walls)
    state = jax.jit(dj.init_state, static_argnums=3)(parts, walls, params, cfg)
    c = state.contacts
    assert int(jnp.sum(c.nbr_idx < parts.n)) > 2  # separated neighbours in the list
    assert int(jnp.sum(c.nbr_idx == parts.n)) > 0  # and padding slots
    assert int(jnp.sum(c.wall_pid < parts.n)) > 3  # and a wall slot off contact

    def loads(vel, omega):
        force, torque, _, wall_force, _, _ = compute_forces(state.particles.pos, vel, omega, state.particles, state.walls, c, params, cfg, cfg.dt)
        return jnp.concatenate([force.ravel(), torque, wall_force.ravel()])

    p = state.particles
    keys = jax.random.split(jax.random.PRNGKey(4), 2)
    dv, dw = jax.random.normal(keys[0], p.vel.shape), jax.random.normal(keys[1], p.omega.shape) * 1e3
    _, ad = jax.jvp(loads, (p.vel, p.omega), (dv, dw))
    h = 1e-7
    fd = (loads(p.vel + h * dv, p.omega + h * dw) - loads(p.vel - h * dv, p.omega - h * dw)) / (2 * h)
    assert np.abs(np.asarray(ad)).max() > 0
    np.testing.assert_allclose(np.asarray(ad), np.asarray(fd), rtol=1e-6, atol=1e-9 * np.abs(np.asarray(fd)).max())


@pytest.mark.slow
@pytest.mark.parametrize("rebuild", ["adaptive", "fixed"])
def test_gradient_memory_forgets_before_every_step_or_block(rebuild):
    """A block sliding down an incline: once it slides, the exact tangent dv/dmu gains the same
    -g cos dt every step. With a memory tau the tangent must be scaled by exp(-1/tau) before
    every step (adaptive) or by exp(-5/tau) before every rebuild block of 5 steps (fixed),
    not once per record (records here every 10 steps); forward values are unchanged."""
    th, r, kn, tau, n, every = np.deg2rad(35.0), 1e-3, 1e5, 40.0, 400, 10
    g = (9.81 * np.sin(th), -9.81 * np.cos(th))
    probe = dj.make_discs([[0.0, r]], r)
    parts = dj.make_discs([[0.0, r - float(probe.mass[0]) * 9.81 * np.cos(th) / kn]], r)
    parts = parts.replace(inertia=parts.inertia * 1e12)  # no rolling
    walls = dj.make_walls([[-0.1, 0.0]], [[0.5, 0.0]])
    params = dj.make_params(kn=kn, mu=0.5, eps=0.5, gravity=g)
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (-0.1, -0.01), (0.5, 0.01), walls=walls,
                         rebuild=rebuild, rebuild_every=5)
    state = dj.init_state(parts, walls, params, cfg)

    def speeds(mu, memory, record_every):
        prm = params.replace(mu_wall=jnp.full_like(params.mu_wall, mu))
        _, rec = dj.rollout(state, prm, cfg, n, observe=lambda s, p: s.particles.vel[0, 0],
                            record_every=record_every, gradient_memory=memory)
        return rec

    v_exact, t_exact = jax.jvp(lambda m: speeds(m, None, 1), (0.5,), (1.0,))
    v_mem, t_mem = jax.jvp(lambda m: speeds(m, tau, every), (0.5,), (1.0,))
    np.testing.assert_array_equal(np.asarray(v_mem), np.asarray(v_exact)[every - 1::every])
    gain = np.diff(np.concatenate([[0.0], np.asarray(t_exact)]))  # exact tangent gained in step k
    assert np.all(gain[50:] < 0) and np.std(gain[50:]) < 1e-6 * abs(gain[50:].mean())  # sliding throughout
    keep = [np.exp(-1 / tau) if rebuild == "adaptive" else (np.exp(-5 / tau) if k % 5 == 0 else 1.0) for k in range(n)]
    t_mem = np.asarray(t_mem)
    for j in range(6, len(t_mem) - 1):  # from record j (after step 10 (j + 1)) to record j + 1
        t = t_mem[j]
        for k in range(every * (j + 1), every * (j + 2)):
            # velocity Verlet: half of a step's gain comes from the force stored in the state,
            # which is forgotten with it
            t = keep[k] * (t + gain[k] / 2) + gain[k] / 2
        assert t_mem[j + 1] == pytest.approx(t, rel=1e-9)
    assert abs(t_mem[-1]) < 0.5 * abs(t_exact[-1])  # the memory did shorten the tangent
