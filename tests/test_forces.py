"""The force path and the contact-model seam.

1. The force path (gather -> geometry -> model -> reduce) against a direct transcription of
   eqs. (2)-(3) for discs, written out here independently of dem_jax.forces, on a sheared bed
   with walls, a moving body and periodic x (float64, to 1e-12).
2. A second contact model registered from outside the engine (a frictionless Hooke law, a
   test double) runs beside the linear model in one process, and behaves as its law says.
3. Bad choices of model or parameters are refused at the door, naming the model and its
   parameters.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.contact import ContactModel, ContactResponse, register
from dem_jax.struct import pytree_dataclass

L = 0.016
R = 1e-3


def _gamma(eps):
    le = jnp.log(eps)
    return -le / jnp.sqrt(jnp.pi**2 + le**2)


def _law(nx, ny, overlap, touching, vx, vy, spin, m_eff, xi, kn, kt, eps, ct_ratio, mu, dt):
    """Eqs. (2)-(3) for one batch, seen from particle i: force on i, tangential force, spring."""
    tx, ty = -ny, nx
    vn = -(vx * nx + vy * ny)
    vt = vx * tx + vy * ty - spin
    cn = 2 * _gamma(eps) * jnp.sqrt(m_eff * kn)
    fn = jnp.where(touching, kn * overlap + cn * vn, 0.0)
    xi = jnp.where(touching, xi + vt * dt, 0.0)
    trial = kt * xi + ct_ratio * cn * vt
    limit = mu * jnp.abs(fn)
    sliding = touching & (jnp.abs(trial) > limit)
    ft = jnp.where(sliding, jnp.sign(trial) * limit, jnp.where(touching, trial, 0.0))
    xi = jnp.where(touching, jnp.where(sliding, (ft - ct_ratio * cn * vt) / kt, xi), 0.0)
    return -fn * nx + ft * tx, -fn * ny + ft * ty, ft, xi


def reference_forces(state, params, cfg):
    """Force (N, 2), torque (N,), wall force (S, 2) of the state, written out directly."""
    p, c, w = state.particles, state.contacts, state.walls
    pos, vel, om, r, m, mat = p.pos, p.vel, p.omega, p.radius, p.mass, p.material
    n = p.n
    mask = c.nbr_idx < n
    j = jnp.minimum(c.nbr_idx, n - 1)
    dx = pos[j, 0] - pos[:, None, 0]
    dx = dx - L * jnp.round(dx / L)  # periodic x
    dy = pos[j, 1] - pos[:, None, 1]
    d = jnp.sqrt(jnp.where(mask, dx * dx + dy * dy, 1.0))
    overlap = r[:, None] + r[j] - d
    fx, fy, ft, _ = _law(dx / d, dy / d, overlap, mask & (overlap > 0), vel[j, 0] - vel[:, None, 0],
                         vel[j, 1] - vel[:, None, 1], om[:, None] * r[:, None] + om[j] * r[j],
                         m[:, None] * m[j] / (m[:, None] + m[j]), c.nbr_xi, params.kn, params.kt,
                         params.eps[mat[:, None], mat[j]], params.ct_ratio, params.mu[mat[:, None], mat[j]], cfg.dt)
    force = jnp.stack([fx.sum(1), fy.sum(1)], axis=1)
    torque = r * ft.sum(1)
    # walls: closest points of the live slots (the geometry module's; joints handled there)
    i, seg, px, py, qx, qy, live = dj.walls.segments.wall_pair_points(pos, w, c.wall_pid, c.wall_sid)
    ex, ey = qx - px, qy - py
    dw = jnp.sqrt(jnp.where(live, ex * ex + ey * ey, 1.0))
    ov = r[i] - dw
    wv = w.omega[seg]
    wvx = w.vel[seg, 0] - wv * (qy - w.center[seg, 1])
    wvy = w.vel[seg, 1] + wv * (qx - w.center[seg, 0])
    wfx, wfy, wft, _ = _law(ex / dw, ey / dw, ov, live & (ov > 0), wvx - vel[i, 0], wvy - vel[i, 1], om[i] * r[i],
                            m[i], c.wall_xi, params.kn, params.kt, params.eps_wall[mat[i], w.material[seg]],
                            params.ct_ratio, params.mu_wall[mat[i], w.material[seg]], cfg.dt)
    to = jnp.where(live, i, n)
    force = force + jnp.stack([jax.ops.segment_sum(wfx, to, n + 1)[:n], jax.ops.segment_sum(wfy, to, n + 1)[:n]], 1)
    torque = torque + jax.ops.segment_sum(r[i] * wft, to, n + 1)[:n]
    to_s = jnp.where(live, seg, w.n)
    wall_force = -jnp.stack([jax.ops.segment_sum(wfx, to_s, w.n + 1)[:-1], jax.ops.segment_sum(wfy, to_s, w.n + 1)[:-1]], 1)
    return force, torque, wall_force


@pytest.fixture(scope="module")
def sheared_bed():
    """A periodic bed of two materials between a fixed floor and a lid body moving along x,
    run until contacts slide and stick, with springs in both lists."""
    rng = np.random.default_rng(3)
    nx_, ny_ = 6, 4
    xs, ys = np.meshgrid((np.arange(nx_) + 0.5) * L / nx_, 1.02 * R + np.arange(ny_) * 2.05 * R)
    pos = np.stack([xs.ravel(), ys.ravel()], 1) + rng.uniform(-0.02 * R, 0.02 * R, (nx_ * ny_, 2))
    radius = rng.uniform(0.85 * R, 1.0 * R, nx_ * ny_)
    parts = dj.make_discs(pos, radius, material=np.arange(nx_ * ny_) % 2, vel=rng.normal(0, 0.02, (nx_ * ny_, 2)))
    top = float(pos[:, 1].max() + 1.02 * R)
    floor = dj.make_walls([[0.0, 0.0]], [[L, 0.0]], material=0)
    lid = dj.make_walls([[0.0, top]], [[L, top]], material=1, body=0)
    walls = dj.join_walls(floor, lid)
    bodies = dj.make_bodies([[0.0, top]], vel=[[0.05, 0.0]])
    params = dj.make_params(kn=2e4, mu=[[0.3, 0.5], [0.5, 0.7]], eps=[[0.5, 0.6], [0.6, 0.8]],
                            mu_wall=[[0.4, 0.6], [0.2, 0.9]], eps_wall=[[0.3, 0.7], [0.5, 0.4]], gravity=(0.0, -9.81))
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params), (0.0, -0.004), (L, top + 0.004), periodic_x=True,
                         walls=walls, max_neighbors=10)
    res = dj.run(parts, params, cfg, 600, walls=walls, bodies=bodies)
    return res.state, params, res.config


def test_force_path_matches_the_written_out_law(sheared_bed):
    state, params, cfg = sheared_bed
    c, p = state.contacts, state.particles
    assert np.count_nonzero(np.asarray(c.nbr_xi)) > 10 and np.count_nonzero(np.asarray(c.wall_xi)) > 4
    # perturb the velocities so that the dashpots and the sliding branch both act
    rng = np.random.default_rng(0)
    vel = p.vel + jnp.asarray(rng.normal(0, 0.05, p.vel.shape))
    omega = p.omega + jnp.asarray(rng.normal(0, 20.0, p.omega.shape))
    s = state.replace(particles=p.replace(vel=vel, omega=omega))
    force, torque, _, wall_force, _, _ = dj.forces.compute_forces(p.pos, vel, omega, p, s.walls, c, params, cfg, cfg.dt)
    ref_f, ref_t, ref_w = reference_forces(s, params, cfg)
    scale = float(jnp.max(jnp.abs(ref_f)))
    np.testing.assert_allclose(force, ref_f, rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(torque, ref_t, rtol=1e-12, atol=1e-12 * scale * R)
    np.testing.assert_allclose(wall_force, ref_w, rtol=1e-12, atol=1e-12 * scale)
    # the measures see the same contacts: the elastic energy of the linear law
    ov = np.asarray(dj.measure.pair_overlaps(s, cfg))
    expected = 0.5 * np.sum(0.5 * float(params.kn) * ov**2 + 0.5 * float(params.kt) * np.asarray(c.nbr_xi) ** 2)
    expected += np.sum(0.5 * float(params.kn) * np.asarray(dj.measure.wall_overlaps(s)) ** 2
                       + 0.5 * float(params.kt) * np.asarray(c.wall_xi) ** 2)
    assert float(dj.measure.elastic_energy(s, params, cfg)) == pytest.approx(expected, rel=1e-12)


# --- a second model through the seam: a frictionless Hooke law (test double) ---------------------


@pytree_dataclass
class HookeParams:
    """kn: () [N/m]; eps: (M, M), eps_wall: (M, W) restitution; gravity: (2,) [m/s^2]."""

    kn: jnp.ndarray
    eps: jnp.ndarray
    eps_wall: jnp.ndarray
    gravity: jnp.ndarray

    @property
    def n_materials(self):
        return self.eps.shape[0]

    @property
    def n_wall_materials(self):
        return self.eps_wall.shape[1]


def make_hooke_params(kn=1e5, eps=0.5, eps_wall=None, gravity=(0.0, -9.81), dtype=None):
    dtype = dtype or jnp.zeros(()).dtype
    eps_wall = eps if eps_wall is None else eps_wall
    return HookeParams(kn=jnp.asarray(kn, dtype), eps=jnp.full((1, 1), eps, dtype),
                       eps_wall=jnp.full((1, 1), eps_wall, dtype), gravity=jnp.asarray(gravity, dtype))


class FrictionlessHooke(ContactModel):
    name = "test-frictionless-hooke"
    params_type = HookeParams
    make_params = staticmethod(make_hooke_params)

    def validate(self, params):
        if not float(params.kn) > 0:
            raise ValueError(f"HookeParams.kn must be > 0; got {float(params.kn)}")

    def pair_values(self, params, mi, mj):
        return dict(kn=params.kn, gamma=dj.damping_ratio(params.eps[0, 0]))

    def wall_values(self, params, mp, mw):
        return dict(kn=params.kn, gamma=dj.damping_ratio(params.eps_wall[0, 0]))

    def response(self, values, g, kin, history, dt):
        cn = 2 * values["gamma"] * jnp.sqrt(kin.m_eff * values["kn"])
        fn = jnp.where(g.touching, values["kn"] * g.overlap + cn * kin.vn, 0.0)
        zero = jnp.zeros_like(fn)
        return ContactResponse(fn=fn, ft=zero, history=zero, dissipation=jnp.where(g.touching, cn * kin.vn**2, 0.0))

    def elastic_energy(self, values, g, history):
        return 0.5 * values["kn"] * jnp.where(g.touching, g.overlap, 0.0) ** 2

    def shortest_collision_time(self, params, m_eff, r_eff=None, speed=None):
        return float(dj.collision_time(params.kn, m_eff, float(np.max(params.eps))))


register(FrictionlessHooke())


def oblique_spinning_collision(model, params):
    """Two discs meeting off-centre, one spinning: the initial and the final state."""
    parts = dj.make_discs([[0.0, 0.0], [2.2 * R, 0.8 * R]], R, vel=[[0.1, 0.0], [-0.1, 0.0]], omega=[50.0, 0.0])
    cfg = dj.make_config(parts, dj.stable_timestep(parts, params, 40), (-0.05, -0.05), (0.05, 0.05), contact_model=model)
    state0 = dj.init_state(parts, dj.no_walls(), params, cfg)
    return state0, dj.run(parts, params, cfg, 3000).state


def test_two_models_in_one_process():
    g0 = (0.0, 0.0)
    linear = dj.make_params(kn=1e4, mu=0.5, eps=0.8, gravity=g0)
    hooke = dj.make_params("test-frictionless-hooke", kn=1e4, eps=0.8, gravity=g0)
    s0, s_lin = oblique_spinning_collision("linear", linear)
    _, s_hk = oblique_spinning_collision("test-frictionless-hooke", hooke)
    w_lin, w_hk = np.asarray(s_lin.particles.omega), np.asarray(s_hk.particles.omega)
    # frictionless: the spins are untouched; with friction the spinning disc loses spin to its partner
    np.testing.assert_allclose(w_hk, [50.0, 0.0], rtol=0, atol=1e-12)
    assert abs(w_lin[0] - 50.0) > 1.0 and abs(w_lin[1]) > 1.0
    # both conserve momentum, and the central forces of the frictionless law angular momentum
    # too (the linear law's tangential force, with the radius as its lever arm, does not
    # while the discs overlap); they collided (the velocities turned)
    for s in (s_lin, s_hk):
        np.testing.assert_allclose(dj.measure.momentum(s), dj.measure.momentum(s0), atol=1e-15)
        assert abs(float(s.particles.vel[0, 1])) > 1e-3
    assert float(dj.measure.angular_momentum(s_hk)) == pytest.approx(float(dj.measure.angular_momentum(s0)), rel=1e-9)
    assert not np.allclose(np.asarray(s_lin.particles.vel), np.asarray(s_hk.particles.vel), rtol=1e-3)


def test_hooke_head_on_matches_the_linear_normal_law():
    """Head on and without spin, no tangential force arises: both models give the same run."""
    g0 = (0.0, 0.0)
    parts = dj.make_discs([[0.0, 0.0], [2.1 * R, 0.0]], R, vel=[[0.1, 0.0], [-0.1, 0.0]])
    out = []
    for model, params in (("linear", dj.make_params(kn=1e4, mu=0.5, eps=0.6, gravity=g0)),
                          ("test-frictionless-hooke", dj.make_params("test-frictionless-hooke", kn=1e4, eps=0.6, gravity=g0))):
        cfg = dj.make_config(parts, dj.stable_timestep(parts, params, 30), (-0.05, -0.05), (0.05, 0.05), contact_model=model)
        out.append(np.asarray(dj.run(parts, params, cfg, 2000).state.particles.vel))
    np.testing.assert_allclose(out[0], out[1], rtol=1e-12, atol=1e-15)


# --- bad input ---------------------------------------------------------------------------


def test_unknown_model_and_parameter_are_refused_at_the_door():
    parts = dj.make_discs([[0.0, 0.0]], R)
    params = dj.make_params(kn=1e4)
    cfg = dj.make_config(parts, 1e-6, (-0.01, -0.01), (0.01, 0.01), contact_model="jkr")
    with pytest.raises(ValueError, match=r"unknown contact model 'jkr'.*'linear'"):
        dj.run(parts, params, cfg, 10)
    with pytest.raises(ValueError, match=r"contact model 'linear' has no parameter 'mu_r'; its parameters are .*'kn'"):
        dj.make_params(kn=1e4, mu_r=0.1)
    with pytest.raises(ValueError, match=r"unknown contact model 'jkr'"):
        dj.make_params("jkr", kn=1e4)
    # parameters of one model given to a run of another
    hooke = dj.make_params("test-frictionless-hooke", kn=1e4)
    cfg = dj.make_config(parts, 1e-6, (-0.01, -0.01), (0.01, 0.01))
    with pytest.raises(ValueError, match=r"contact_model='linear' takes ContactParams .*got HookeParams"):
        dj.run(parts, hooke, cfg, 10)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_computed_once_leaves_values_and_derivatives_unchanged(dtype):
    """The division that ends XLA's fusion before the gathers is by an exact 1: the arrays come
    back bitwise, under jit too, and its derivative is the identity."""
    rng = np.random.default_rng(3)
    n = 50
    radius = rng.uniform(1e-4, 5e-2, n)  # masses over seven decades
    parts = dj.make_discs(rng.uniform(0, 1, (n, 2)), radius, density=rng.uniform(500, 8000), dtype=dtype)
    vel = jnp.asarray(rng.normal(0, 3, (n, 2)) * 10.0 ** rng.integers(-8, 3, (n, 1)), dtype)
    omega = jnp.asarray(rng.normal(0, 100, n), dtype)
    for out, x in zip(jax.jit(dj.forces.computed_once)(parts, vel, omega), (vel, omega)):
        np.testing.assert_array_equal(np.asarray(out), np.asarray(x))
    tangent = jnp.asarray(rng.normal(size=vel.shape), dtype)
    _, t_out = jax.jvp(lambda v: dj.forces.computed_once(parts, v)[0], (vel,), (tangent,))
    np.testing.assert_array_equal(np.asarray(t_out), np.asarray(tangent))
    grad = jax.grad(lambda v: jnp.sum(dj.forces.computed_once(parts, v)[0] * tangent))(vel)
    np.testing.assert_array_equal(np.asarray(grad), np.asarray(tangent))
