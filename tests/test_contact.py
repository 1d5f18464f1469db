"""The pair kernel against the closed forms of seed eqs. (2)-(3)."""

import jax.numpy as jnp
import numpy as np
import pytest

from dem_jax.contact import damping_ratio, pair_forces


def kernel(nx, ny, overlap, touching, vx, vy, spin, m_eff, xi, kn, kt, gamma, ct_ratio, mu, dt):
    """The kernel seen from particle i as the force path uses it: (fx, fy, ft, fn, xi, loss)
    for a partner moving at (vx, vy) relative to i, spin = omega_i r_i + omega_j r_j."""
    tx, ty = -ny, nx
    vn, vt = -(vx * nx + vy * ny), vx * tx + vy * ty - spin
    fn, ft, xi, loss = pair_forces(vn, vt, overlap, touching, m_eff, xi, kn, kt, gamma, ct_ratio, mu, dt)
    return -fn * nx + ft * tx, -fn * ny + ft * ty, ft, fn, xi, loss


def call(overlap=1e-5, vx=0.0, vy=0.0, spin=0.0, xi=0.0, kn=1e5, kt=3e4, eps=0.5, ct_ratio=0.5, mu=0.5, dt=1e-6, nx=1.0, ny=0.0):
    a = lambda v: jnp.asarray(v, jnp.float64)
    return kernel(a(nx), a(ny), a(overlap), a(overlap) > 0, a(vx), a(vy), a(spin), a(1e-3), a(xi),
                  a(kn), a(kt), damping_ratio(a(eps)), a(ct_ratio), a(mu), dt)[:5]


def loss(**kw):
    a = lambda v: jnp.asarray(v, jnp.float64)
    kw = {**dict(overlap=1e-5, vx=0.0, vy=0.0, spin=0.0, xi=0.0, kn=1e5, kt=3e4, eps=0.5, ct_ratio=0.5, mu=0.5), **kw}
    out = kernel(a(1.0), a(0.0), a(kw["overlap"]), a(kw["overlap"]) > 0, a(kw["vx"]), a(kw["vy"]), a(kw["spin"]),
                      a(1e-3), a(kw["xi"]), a(kw["kn"]), a(kw["kt"]), damping_ratio(a(kw["eps"])), a(kw["ct_ratio"]),
                      a(kw["mu"]), 1e-6)
    return out[2], out[3], out[5]


def test_dissipated_power_sticking_and_sliding():
    cn = 2 * float(damping_ratio(jnp.asarray(0.5))) * np.sqrt(1e-3 * 1e5)
    # sticking: both dashpots, C_n v_n^2 + C_t v_t^2 (v_n = 0.1 closing, v_t = 0.01)
    ft, fn, p = loss(vx=-0.1, vy=0.01)
    assert float(abs(ft)) < 0.5 * float(fn)
    assert float(p) == pytest.approx(cn * 0.1**2 + 0.5 * cn * 0.01**2, rel=1e-12)
    # sliding: the friction power mu F_n |v_t| replaces the tangential dashpot's
    ft, fn, p = loss(vx=-0.1, vy=1.0, xi=1e-3)
    assert float(abs(ft)) == pytest.approx(0.5 * float(fn), rel=1e-12)
    assert float(p) == pytest.approx(cn * 0.1**2 + 0.5 * float(fn) * 1.0, rel=1e-12)
    assert float(loss(overlap=-1e-6, vx=-1.0)[2]) == 0.0


def test_hooke_value_and_no_force_apart():
    fx, fy, ft, fn, xi = call(overlap=2e-5)
    assert float(fn) == pytest.approx(1e5 * 2e-5)
    assert float(fx) == pytest.approx(-2.0)  # pushes i away from a partner in +x
    fx, fy, ft, fn, xi = call(overlap=-1e-6, vx=-1.0)
    assert float(fx) == float(fy) == float(ft) == float(xi) == 0.0


def test_damping_matches_gamma_formula():
    eps, kn, m = 0.3, 1e5, 1e-3
    le = np.log(eps)
    gamma = -le / np.sqrt(np.pi**2 + le**2)
    assert float(damping_ratio(jnp.asarray(eps))) == pytest.approx(gamma, rel=1e-12)
    # partner approaching at 0.1 m/s: F_n = C_n v_n, C_n = 2 gamma sqrt(m k)
    _, _, _, fn, _ = call(overlap=1e-12, vx=-0.1, eps=eps, kn=kn, dt=0.0)
    assert float(fn) == pytest.approx(2 * gamma * np.sqrt(m * kn) * 0.1 + kn * 1e-12, rel=1e-9)
    assert float(damping_ratio(jnp.asarray(1.0))) == 0.0


def test_coulomb_cap_exactly_when_trial_exceeds_limit():
    kn, kt, ov, mu = 1e5, 3e4, 1e-5, 0.4
    limit = mu * kn * ov
    for xi0, sliding in [(0.5 * limit / kt, False), (2.0 * limit / kt, True)]:
        _, _, ft, fn, xi = call(overlap=ov, xi=xi0, kt=kt, mu=mu, dt=0.0, eps=1.0)
        if sliding:
            assert float(ft) == pytest.approx(limit)
            assert float(xi) == pytest.approx(limit / kt)  # spring reset to the limit
        else:
            assert float(ft) == pytest.approx(kt * xi0)
            assert float(xi) == pytest.approx(xi0)


def test_pair_is_antisymmetric():
    # Row i sees n, partner velocity v; row j sees -n, -v, same spin term: F_j = -F_i.
    args = dict(overlap=3e-6, vx=0.2, vy=-0.3, spin=0.05, xi=1e-7)
    fi = call(nx=0.6, ny=0.8, **args)
    fj = call(nx=-0.6, ny=-0.8, **{**args, "vx": -0.2, "vy": 0.3})
    np.testing.assert_allclose(np.array(fi[:2]), -np.array(fj[:2]), rtol=1e-14)
    assert float(fi[2]) == pytest.approx(float(fj[2]), rel=1e-14)  # same scalar F_t -> torques r_i F_t, r_j F_t
