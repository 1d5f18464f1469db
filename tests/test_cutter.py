"""The sample cutter (issue 8, seed section 9) and the open bottom it needs: the ensemble
scores equal separate runs member by member, every particle is accounted for exactly once,
a failed member is named and the others stand, the score is 100 for a perfect sample."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax.scenarios import cutter as ct


def tiny(**kw):
    """A quick cutter: a soft ore (dt x 2.2), a short belt and drop, a fast cutter."""
    base = dict(kn=3e6, cutter_speed=1.0, belt_length=0.6, drop=0.15, slot_depth=0.2, linger=0.05, max_linger=0.1)
    base.update(kw)
    return ct.Cutter.small(**base)


# ---- the open bottom (SimConfig.outflow_y) ------------------------------------------------

def falling(outflow):
    """Three discs: two fall through the open bottom, one rests on a short floor, and a
    fourth disc starts in contact with a falling one."""
    floor = dj.make_walls([(-0.05, 0.0)], [(0.0, 0.0)])
    pos = [(-0.025, 0.005), (0.02, 0.02), (0.03, 0.05), (0.02, 0.0299)]
    p = dj.make_discs(pos, 0.005, density=2500.0)
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.5)
    cfg = dj.make_config(p, dj.stable_timestep(p, params), (-0.06, -0.1), (0.06, 0.1), walls=floor,
                         outflow_y=outflow)
    return p, floor, params, cfg


@pytest.mark.slow
def test_outflow_retires_what_falls_through():
    p, floor, params, cfg = falling(-0.05)
    res = dj.run(p, params, cfg, 3000, walls=floor)
    s = res.state.particles
    assert np.asarray(s.active).tolist() == [True, False, False, False]
    gone = ~np.asarray(s.active)
    assert np.all(np.asarray(s.pos)[gone, 1] < cfg.domain_lo[1])  # parked below the domain
    assert np.all(np.asarray(s.vel)[gone] == 0) and np.all(np.asarray(s.omega)[gone] == 0)
    # the disc on the floor is at rest there, untouched by the ones that left
    np.testing.assert_allclose(np.asarray(s.pos)[0, 1], 0.005, atol=2e-4)
    assert float(jnp.sum(jnp.abs(res.state.force[0] - jnp.array([0.0, float(p.mass[0]) * 9.81])))) < 1e-6
    # without an open bottom, the same run is an error that names the domain
    p, floor, params, cfg = falling(None)
    with pytest.raises(dj.SimulationError, match="ESCAPED"):
        dj.run(p, params, cfg, 3000, walls=floor)


def test_outflow_must_lie_inside_the_domain():
    p, floor, params, cfg = falling(-0.2)
    with pytest.raises(ValueError, match="outflow_y"):
        dj.run(p, params, cfg, 20, walls=floor)


# ---- the cutter ---------------------------------------------------------------------------

@pytest.mark.parametrize("design, tip", [("A", 60.0), ("B", 40.0)])
def test_blade_geometry(design, tip):
    c = ct.Cutter(design=design)
    pts = c.blade_outline()
    w = 0.5 * c.aperture
    inner = pts[np.isclose(np.abs(pts[:, 0]), w)]
    assert np.all(np.isclose(inner[:, 0], w) | np.isclose(inner[:, 0], -w))  # clear width = aperture
    apex = pts[np.isclose(pts[:, 1], 0.0)]
    assert len(apex) == 2 and np.allclose(apex[:, 0], -apex[::-1, 0])  # mirror-symmetric pair
    k = int(np.flatnonzero(np.isclose(pts[:, 1], 0.0) & (pts[:, 0] > 0))[0])
    u, v = pts[k - 1] - pts[k], pts[(k + 1) % len(pts)] - pts[k]
    angle = math.degrees(math.acos(u @ v / np.linalg.norm(u) / np.linalg.norm(v)))
    assert angle == pytest.approx(tip, abs=1e-9)
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - pts[:, 1] * np.roll(pts[:, 0], -1))
    assert area > 0  # counter-clockwise


@pytest.mark.slow
def test_score_is_100_for_a_perfect_sample():
    c = tiny()
    (p,), _ = ct.member_streams(c, [jax.random.PRNGKey(3)])
    walls, bodies = ct.cutter_walls(c)
    cfg = ct.config_for(c, p, walls)
    state = dj.init_state(p, walls, ct.cutter_params(c), cfg, bodies)
    # put every particle (overlaps do not matter to a score) inside the slot
    ref = np.asarray(state.bodies.ref[0])
    inside = jnp.asarray(c.to_world(np.array([[0.0, -0.5 * c.slot_depth]]), ref)).repeat(p.n, 0)
    full = state.replace(particles=state.particles.replace(pos=inside))
    assert bool(jnp.all(ct.in_sample(c, full)))
    assert float(ct.score(c, full, p)) == pytest.approx(100.0, rel=1e-12)
    big = full.replace(particles=full.particles.replace(active=p.radius > jnp.median(p.radius)))
    assert float(ct.score(c, big, p)) > 105.0  # a sample of the large ones scores high


def test_bad_cutters_are_named():
    with pytest.raises(ValueError, match="design"):
        ct.Cutter(design="C")
    with pytest.raises(ValueError, match="belt_length to at least"):
        ct.Cutter(belt_length=0.3)
    with pytest.raises(ValueError, match="aperture"):
        ct.Cutter(aperture=0.015)


@pytest.mark.slow
def test_ensemble_equals_separate_runs_and_accounts_for_every_particle():
    c = tiny()
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    streams, n_real = ct.member_streams(c, keys)
    # a fourth member whose first disc is shot out of the top of the domain: it must fail alone
    bad = streams[0].replace(vel=streams[0].vel.at[0].set(jnp.array([0.0, 40.0])))
    r = ct.run_members(c, streams + [bad])
    assert list(r.failed) == [3] and "ESCAPED" in r.failed[3] and np.isnan(r.scores[3])
    assert np.all(np.isfinite(r.scores[:3])) and np.all(r.sampled[:3] > 5)
    # bookkeeping: sampled + gone + left on the cutter = every real particle, at every record
    rec = r.records
    assert np.all(rec["active"] + rec["left"] == n_real[np.r_[0:3, 0]][:, None])
    np.testing.assert_array_equal(r.sampled + rec["left"][:, -1] + r.unresolved, r.n_particles)
    # once the cutter has left the stream, nothing leaves the sample
    after = r.times > c.t_leave
    assert np.all(np.diff(rec["sampled"][:3][:, after], axis=1) >= 0)
    # member by member, the same score as the member run on its own by the host driver
    walls, bodies = ct.cutter_walls(c)
    for m in range(3):
        one = dj.run(streams[m], ct.cutter_params(c), r.config, r.n_steps, walls=walls, bodies=bodies)
        assert float(ct.score(c, one.state, streams[m])) == pytest.approx(r.scores[m], rel=1e-9)
        np.testing.assert_array_equal(np.asarray(ct.in_sample(c, one.state)),
                                      np.asarray(ct.in_sample(c, jax.tree_util.tree_map(lambda a: a[m], r.final))))
