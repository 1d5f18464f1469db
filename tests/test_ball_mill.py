"""The ball-mill scenario on a small mill: the charge (balls, and super-ellipses) fills what was
asked, the power is what the torque says, and forward-mode derivatives of the mean power match
central finite differences over a short horizon (float64); the 3-D slice of spheres keeps
its energy books."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dem_jax.contact import with_mu_eps
from dem_jax.particles.superellipse import boundary_points
from dem_jax.scenarios import ball_mill as bm
from dem_jax.scenarios import ball_mill_3d as bm3

SMALL = bm.BallMill(diameter=0.5, lifters=8, lifter_height=0.03, lifter_width=0.04, fill=0.3,
                    sizes=((0.04, 0.5), (0.03, 0.5)), kn=1e6, spin_up=0.25, measure=0.25, settle_steps=30_000)

SHAPED = dataclasses.replace(SMALL, aspect=0.5, sharpness=4.0)  # blocky bodies of 2 : 1


@functools.lru_cache(maxsize=2)
def charge(mill=SMALL):
    return bm.prepare(mill, jax.random.PRNGKey(0))


@pytest.mark.slow
@pytest.mark.parametrize("mill", [SMALL, SHAPED], ids=["balls", "super-ellipses"])
def test_charge_fills_the_mill_as_asked(mill):
    bed, info = charge(mill)
    assert info["n_balls"] == mill.n_balls
    assert bed.shape == ("disc" if mill is SMALL else "superellipse")
    # the charge's area is what the count was sized for: the shape's area ratio is in it
    area = float(np.sum(np.asarray(bed.mass))) / (mill.density)
    assert area == pytest.approx(mill.n_balls * sum(f * np.pi * d * d / 4 for d, f in mill.sizes) * mill.area_ratio, rel=0.1)
    # the bed solid fraction was assumed (0.82); 49 balls among lifters pack looser: 0.34 measured
    assert info["fill"] == pytest.approx(mill.fill, rel=0.2)
    if mill is SMALL:
        r = np.hypot(*np.asarray(bed.pos).T) + np.asarray(bed.radius)
    else:  # the farthest point of each body's outline from the mill's axis
        sa, n, th, pos = (np.asarray(v, float) for v in (bed.semi_axes, bed.sharpness, bed.angle, bed.pos))
        r = np.array([np.hypot(*boundary_points(a, b, k, t, c, m=128).T).max() for (a, b), k, t, c in zip(sa, n, th, pos)])
    assert np.all(r < mill.radius * (1 + 0.01))


@pytest.mark.slow
@pytest.mark.parametrize("mill", [SMALL, SHAPED], ids=["balls", "super-ellipses"])
def test_power_draw_is_torque_times_spin_and_positive(mill):
    bed, _ = charge(mill)
    out = bm.power_draw(mill, bed, 0.8)
    rec = out["records"]
    omega = mill.omega(0.8)
    k = len(rec["power"]) // 2  # after the ramp
    np.testing.assert_allclose(rec["power"][k:], -rec["torque"][k:] * omega, rtol=1e-9)
    assert out["power"] > 0 and out["torque"] * omega < 0  # the charge resists the turning mill


@pytest.mark.slow
def test_power_derivatives_match_finite_differences_on_a_short_horizon():
    bed, _ = charge()
    mill = dataclasses.replace(SMALL, measure=0.01)  # ~100 steps: the tangent has not yet grown
    spun = bm.power_draw(SMALL, bed, 0.8)
    state, cfg = spun["state"], spun["config"]
    params = bm.mill_params(mill)
    _, (d_mu, d_eps) = bm.power_jacobian(mill, state, params, cfg, 0.8)
    h = 1e-5
    def p(**kw):
        return bm.window_power(mill, state, with_mu_eps(params, kw.get("mu", mill.mu), kw.get("eps", mill.eps)), cfg, 0.8)
    fd_mu = (p(mu=mill.mu + h) - p(mu=mill.mu - h)) / (2 * h)
    fd_eps = (p(eps=mill.eps + h) - p(eps=mill.eps - h)) / (2 * h)
    assert abs(fd_mu) > 0 and abs(fd_eps) > 0
    assert d_mu == pytest.approx(fd_mu, rel=1e-3)
    assert d_eps == pytest.approx(fd_eps, rel=1e-3)


def test_bad_mill_is_refused():
    with pytest.raises(ValueError, match="fill"):
        bm.BallMill(fill=0.95)
    with pytest.raises(ValueError, match="sizes"):
        bm.BallMill(sizes=((0.1, 0.5), (0.05, 0.4)))
    with pytest.raises(ValueError, match="aspect"):
        bm.BallMill(aspect=0.05)
    with pytest.raises(ValueError, match="sharpness"):
        bm.BallMill.scaled(sharpness=25.0)


# --- the 3-D slice ------------------------------------------------------------------------------

SMALL_3D = bm3.small_mill()


def test_bad_3d_mill_is_refused():
    with pytest.raises(ValueError, match="below 3 cells of the periodic slice"):
        dataclasses.replace(SMALL_3D, length=0.015)
    with pytest.raises(ValueError, match="bed_solid_fraction"):
        bm3.BallMill3D(bed_solid_fraction=0.8)
    with pytest.raises(ValueError, match="lifters standing out of the panels"):
        dataclasses.replace(SMALL_3D, lifter_height=1e-4)


@pytest.mark.slow
def test_3d_mill_slice_delivers_the_energy_its_charge_gains_and_dissipates():
    """Spheres charged into a periodic slice of a mill with lifters fill what was asked, and
    while it spins up, at every step's record the work the mill has done (its power integrated)
    equals the charge's energy gain plus what the contacts dissipated: contacts across the
    slice's periodic seam and with the turning lifters keep the books."""
    from dem_jax import measure, run

    mill = SMALL_3D
    bed, info = bm3.prepare(mill, jax.random.PRNGKey(0))
    assert info["n_balls"] == mill.n_balls
    assert abs(info["fill"] - mill.fill) < 0.08
    params, cfg = bm3.mill_params(mill), bm3.config(mill, bed)

    def obs(state, params):
        e = measure.kinetic_energy(state) + measure.potential_energy(state, params) + \
            measure.elastic_energy(state, params, cfg)
        return jnp.stack([e, measure.contact_dissipation(state, params, cfg), state.bodies.power[0]])

    steps = mill.steps(0.8, 0.4)
    res = run(bed, params, cfg, steps, walls=bm3.shell(mill), bodies=bm3.mill_bodies(mill, 0.8), observe=obs,
              record_every=1, grow=True, max_overlap=0.2)
    assert int(res.state.diag.flags) == 0
    e, loss, power = np.asarray(res.records).T
    work = np.cumsum(0.5 * (power[1:] + power[:-1]) * mill.dt)
    dissipated = np.cumsum(0.5 * (loss[1:] + loss[:-1]) * mill.dt)
    assert e[-1] - e[0] > 0.5 * work[-1] > 0  # the lifters raise the charge
    np.testing.assert_allclose(work, e[1:] - e[0] + dissipated, atol=0.01 * work[-1])
    y = np.asarray(res.state.particles.pos)[:, 1]
    assert np.all((y >= -0.5 * mill.length) & (y < 0.5 * mill.length))  # wrapped into the slice
