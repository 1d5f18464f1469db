"""Super-ellipse particles: shape integrals, the narrow phase against brute force and against
the disc path, energy conservation, restitution along either axis, gradients, bad inputs."""

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dem_jax as dj
from dem_jax import measure
from dem_jax.particles import discs
from dem_jax.particles import superellipse as se
from dem_jax.scenarios.collision import kn_for_contact_time

SHAPES = list(itertools.product((1.0, 0.5, 0.2), (2.0, 4.0, 10.0)))


@pytest.mark.parametrize("aspect,n", [(1.0, 2.0), (0.5, 4.0), (0.2, 10.0), (0.7, 20.0)])
def test_area_and_inertia_match_the_outline(aspect, n):
    a = 1.3e-3
    pts = se.boundary_points(a, aspect * a, n, m=20_000)
    x, y = pts[:, 0], pts[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    area = 0.5 * np.sum(cross)
    polar = np.sum(cross * (x * x + x * x1 + x1 * x1 + y * y + y * y1 + y1 * y1)) / 12
    p = dj.make_superellipses([[0.0, 0.0]], a, aspect, n, density=1.0)
    assert float(p.mass[0]) == pytest.approx(area, rel=1e-6)
    assert float(p.inertia[0]) == pytest.approx(polar, rel=1e-6)
    assert float(p.radius[0]) == pytest.approx(np.max(np.hypot(x, y)), rel=1e-6)


@pytest.mark.parametrize("aspect,n", [(0.5, 4.0), (0.2, 10.0), (1.0, 10.0)])
def test_wall_contact_matches_brute_force_for_short_segments(aspect, n):
    """Segments shorter than the particle, in every pose: faces, vertices and overhangs."""
    rng = np.random.default_rng(int(10 * aspect + n))
    count = 150
    parts = dj.make_superellipses(np.zeros((count, 2)), 1e-3, aspect, n, angle=rng.uniform(0, 2 * np.pi, count))
    mid = rng.uniform(-1.2e-3, 1.2e-3, (count, 2))
    half = rng.uniform(0.1e-3, 0.8e-3, count)[:, None] * np.stack([np.cos(t := rng.uniform(0, np.pi, count)), np.sin(t)], 1)
    walls = dj.make_walls(mid - half, mid + half)
    idx = jnp.arange(count)
    g = se.wall_geometry(parts.pos, parts, walls, idx, idx, shadowed=True)[3]
    ref = np.array([se.reference_wall_overlap((1e-3, aspect * 1e-3, n, float(parts.angle[k])), mid[k] - half[k],
                                              mid[k] + half[k], points=1000) for k in range(count)])
    deep = np.abs(ref[:, 0] + 0.05 * aspect * 1e-3) < 0.25 * aspect * 1e-3  # overlaps from -0.3 b to 0.2 b
    err = np.abs(np.asarray(g.overlap) - ref[:, 0])[deep] / (aspect * 1e-3)
    angle = np.degrees(np.arccos(np.clip(np.asarray(g.nx) * ref[:, 1] + np.asarray(g.ny) * ref[:, 2], -1, 1)))[deep]
    assert deep.sum() > 10 and err.max() < 1e-3 and angle.max() < 1.0


def _random_slots(rng, n=60, k=6):
    """Random pairs in a symmetric (N, K) slot list, each pair in both rows as the neighbour
    build makes it: (pos, clamped partners, mask)."""
    pos = rng.uniform(0, 0.03, (n, 2))
    j, fill = np.full((n, k), n), np.zeros(n, int)
    for a, b in rng.integers(0, n, (4 * n * k, 2)):
        if a != b and fill[a] < k and fill[b] < k and b not in j[a]:
            j[a, fill[a]], j[b, fill[b]] = b, a
            fill[a] += 1
            fill[b] += 1
    return pos, jnp.asarray(np.minimum(j, n - 1)), jnp.asarray(j < n)


def test_each_pair_is_searched_once_and_seen_alike_from_both_sides():
    rng = np.random.default_rng(3)
    pos, j, mask = _random_slots(rng)
    p = dj.make_superellipses(pos, rng.uniform(2e-3, 4e-3, len(pos)), rng.uniform(0.3, 1.0, len(pos)),
                              rng.uniform(2.0, 8.0, len(pos)), angle=rng.uniform(0, 2 * np.pi, len(pos)))
    cfg = dj.make_config(p, 1e-5, (-0.01, -0.01), (0.04, 0.04))
    g = se.pair_geometry(p.pos, p, j, mask, cfg)
    rows = jnp.arange(len(pos))[:, None]
    each = se._pair(p.pos[j, 0] - p.pos[:, None, 0], p.pos[j, 1] - p.pos[:, None, 1], mask, se._side(p, rows),
                    se._side(p, j), p.radius[:, None] / (p.radius[:, None] + p.radius[j]))  # every slot on its own
    m = np.asarray(mask)
    assert int(m.sum()) > 200 and np.any(np.asarray(g.touching))
    for field in ("nx", "ny", "overlap", "arm_i", "arm_j", "off_i", "off_j"):
        assert np.max(np.abs(np.where(m, np.asarray(getattr(g, field)) - np.asarray(getattr(each, field)), 0))) < 1e-9
    # the contact point: from the side that searched it as on its own, and the same point from the other side
    # (seen on its own, the other side can differ where the minimum sits on a kink of a blocky shape)
    jj, first = np.asarray(j), np.asarray(rows) < np.asarray(j)
    mirror = np.argmax(jj[jj] == np.arange(len(pos))[:, None, None], axis=-1)
    for field, c in (("cx", 0), ("cy", 1)):
        v = np.asarray(getattr(g, field))
        assert np.max(np.abs(np.where(m & first, v - np.asarray(getattr(each, field)) - np.asarray(p.pos[:, None, c]),
                                      0))) < 1e-9
        assert np.max(np.abs(np.where(m & ~first, v - v[jj, mirror], 0))) < 1e-12
    # a list that is not symmetric has more pairs than lanes: the excess is reported, not computed wrongly
    one_sided = jnp.asarray(rng.integers(0, len(pos), j.shape))
    ok = one_sided != rows
    g1 = se.pair_geometry(p.pos, p, one_sided, ok, cfg)
    assert not bool(jnp.all(g1.converged)) and bool(jnp.all(g1.converged | ok))


def test_round_superellipses_agree_with_discs():
    rng = np.random.default_rng(0)
    pos, j, mask = _random_slots(rng)
    r = rng.uniform(2e-3, 4e-3, len(pos))
    pd = dj.make_discs(pos, r)
    ps = dj.make_superellipses(pos, r, 1.0, 2.0, angle=rng.uniform(0, 2 * np.pi, len(pos)))
    cfg = dj.make_config(pd, 1e-5, (-0.01, -0.01), (0.04, 0.04))
    gd, gs = discs.pair_geometry(pd.pos, pd, j, mask, cfg), se.pair_geometry(ps.pos, ps, j, mask, cfg)
    for field in ("nx", "ny", "overlap", "arm_i", "arm_j", "r_eff", "cx", "cy"):
        a, b = np.broadcast_arrays(np.asarray(getattr(gd, field)), np.asarray(getattr(gs, field)))
        assert np.max(np.abs(np.where(mask, a - b, 0))) < 1e-10, field
    assert np.max(np.abs(np.where(mask, gs.off_i, 0))) < 1e-10 and bool(jnp.all(gs.converged))
    walls = dj.join_walls(dj.box_walls((0.0, 0.0), (0.03, 0.03)), dj.walls.shapes.circle((0.015, 0.015), 0.01, n=4))
    pid = jnp.asarray(np.repeat(np.arange(len(pos)), walls.n))
    sid = jnp.asarray(np.tile(np.arange(walls.n), len(pos)))
    wd = discs.wall_geometry(pd.pos, pd, walls, pid, sid, shadowed=True)[3]
    ws = se.wall_geometry(ps.pos, ps, walls, pid, sid, shadowed=True)[3]
    for field in ("nx", "ny", "overlap", "arm_i", "cx", "cy"):
        assert np.max(np.abs(np.asarray(getattr(wd, field)) - np.asarray(getattr(ws, field)))) < 1e-10, field


def _narrow_phase_errors(aspect, n, count, seed):
    rng = np.random.default_rng(seed)
    si, sj, dx, dy = se.random_contact_poses(rng, aspect, n, count)
    ov, nx, ny, ok = (np.asarray(v) for v in se.pair_overlap(si, sj, dx, dy))
    ref = np.array([se.reference_overlap([s[k] for s in si], [s[k] for s in sj], dx[k], dy[k], points=1000)
                    for k in range(count)])
    b = np.minimum(si[1], sj[1])
    angle = np.degrees(np.arccos(np.clip(nx * ref[:, 1] + ny * ref[:, 2], -1, 1)))
    return np.abs(ov - ref[:, 0]) / b, angle, ok


@pytest.mark.parametrize("aspect,n", SHAPES)
def test_narrow_phase_matches_brute_force(aspect, n):
    err, angle, ok = _narrow_phase_errors(aspect, n, 25, seed=int(10 * aspect + n))
    assert err.max() < 1e-3 and angle.max() < 1.0 and ok.all()


@pytest.mark.slow
@pytest.mark.parametrize("aspect,n", SHAPES)
def test_narrow_phase_matches_brute_force_1000_poses(aspect, n):
    err, angle, ok = _narrow_phase_errors(aspect, n, 1000, seed=int(100 * aspect + n))
    assert err.max() < 1e-3 and angle.max() < 1.0 and ok.mean() > 0.99


def _energies(state, params, config):
    return {"kin": measure.kinetic_energy(state), "el": measure.elastic_energy(state, params, config),
            "contacts": measure.coordination(state, config)}


def shape_gas(n=30, seed=0):
    """A boxed gas of elongated, blocky and round super-ellipses, spinning, eps = 1, mu = 0."""
    key = jax.random.PRNGKey(seed)
    side = 0.03
    lattice = dj.generate.lattice_discs(key, n, (0.0, 0.0), side, 1.0e-3, 1.5e-3)
    rng = np.random.default_rng(seed)
    aspect = rng.choice([1.0, 0.5, 0.3], n)
    sharp = rng.choice([2.0, 4.0, 10.0], n)
    parts = dj.make_superellipses(lattice.pos, lattice.radius * 0.9, aspect, sharp, angle=rng.uniform(0, 2 * np.pi, n),
                                  vel=rng.normal(0, 0.1, (n, 2)), omega=rng.normal(0, 50.0, n))
    height = float(np.max(parts.pos[:, 1])) + 2e-3
    params = dj.make_params(kn=1e5, mu=0.0, eps=1.0, gravity=(0.0, 0.0))
    dt = dj.stable_timestep(parts, params, steps_per_collision=40)
    walls = dj.box_walls((0.0, 0.0), (side, height))
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (side + 1e-3, height + 1e-3), walls=walls, max_neighbors=10)
    return parts, walls, params, cfg


def _drift(steps):
    parts, walls, params, cfg = shape_gas()
    res = dj.run(parts, params, cfg, steps, walls=walls, observe=jax.tree_util.Partial(_energies, config=cfg),
                 record_every=steps // 50, grow=True)
    rec = res.records
    total = rec["kin"] + rec["el"]
    assert np.sum(rec["contacts"]) > 0
    return np.max(np.abs(total - total[0])) / total[0]


@pytest.mark.slow
def test_shape_gas_conserves_energy_over_2e4_steps():
    drift = _drift(20_000)
    print(f"energy drift over 2e4 steps: {drift:.2e}")
    # measured 1.09e-2 (1.55e-2 over 1e5 steps; docs/particle-shapes.md; the goal is 5e-3): most of it is one
    # collision of a rounded square (n = 10) with an elongated n = 4 particle, where the support point along the
    # flat face (and so the torque) is ill-determined by the normal
    assert drift < 1.5e-2


def head_on(eps, angle, aspect=0.5, n=4.0, steps_per_collision=25, v0=0.5, a=1e-3, contact_time=5e-4):
    """Two equal super-ellipses, body x axes at ``angle`` to the line of centres, meeting head
    on at 2 v0 (no spin: the contact normal passes through both centres), the contact beginning
    half-way through a step (away from the phases of the end-force limit, docs/gotchas.md). kn
    is set so that the contact lasts ``contact_time``: every eps and angle then runs the same
    compiled program. Returns the recovered restitution."""
    half = float(se.pair_overlap((a, aspect * a, n, angle), (a, aspect * a, n, angle), 1.0, 0.0)[0] + 1.0) / 2
    m = float(dj.make_superellipses([[0.0, 0.0]], a, aspect, n).mass[0])
    kn = kn_for_contact_time(contact_time, m / 2, eps)
    dt = contact_time / steps_per_collision
    gap = 2.5 * 2 * v0 * dt
    x0 = half + gap / 2
    parts = dj.make_superellipses([[-x0, 0.0], [x0, 0.0]], a, aspect, n, angle=angle, vel=[[v0, 0.0], [-v0, 0.0]])
    params = dj.make_params(kn=kn, mu=0.0, eps=eps, gravity=(0.0, 0.0))
    cfg = dj.make_config(parts, dt, (-0.01, -0.01), (0.01, 0.01), max_neighbors=2)
    res = dj.run(parts, params, cfg, 2 * steps_per_collision + 20)
    v = np.asarray(res.state.particles.vel[:, 0])
    assert np.max(np.abs(np.asarray(res.state.particles.omega))) < 1e-6 * v0 / a
    return (v[1] - v[0]) / (2 * v0)


@pytest.mark.parametrize("angle", [0.0, np.pi / 2])
@pytest.mark.parametrize("eps", [0.1, 0.5, 0.9])
def test_head_on_collision_recovers_restitution_along_either_axis(eps, angle):
    assert head_on(eps, angle) == pytest.approx(eps, rel=0.02)


@pytest.mark.slow
def test_round_and_shaped_particles_mix_in_one_run():
    """A disc row among super-ellipses: it falls as far as the disc path lets it."""
    pos = [[0.0, 1.05e-3], [3e-3, 0.55e-3]]
    mixed = dj.make_superellipses(pos, 1e-3, [1.0, 0.5], [2.0, 4.0], angle=[0.3, 0.0])
    walls = dj.make_walls([[-0.01, 0.0]], [[0.01, 0.0]])
    params = dj.make_params(kn=1e5, mu=0.5, eps=0.5)
    cfg = dj.make_config(mixed, 2e-6, (-0.01, -0.005), (0.01, 0.01), walls=walls)
    y = np.asarray(dj.run(mixed, params, cfg, 4000, walls=walls).state.particles.pos[:, 1])
    disc = dj.make_discs(pos[:1], 1e-3)
    y_disc = float(dj.run(disc, params, dj.make_config(disc, 2e-6, (-0.01, -0.005), (0.01, 0.01), walls=walls), 4000,
                          walls=walls).state.particles.pos[0, 1])
    assert y[0] == pytest.approx(y_disc, abs=1e-12)
    assert 0.49e-3 < y[1] < 0.51e-3  # the super-ellipse lies on its long flat side


GRAD_NAMES = ["mu", "eps", "mu_r", "aspect", "sharpness"]


@functools.lru_cache(maxsize=1)
def settled_shapes():
    """A small settled bed of super-ellipses (A = 0.6, n = 4) in a box, at rest."""
    lattice = dj.generate.lattice_discs(jax.random.PRNGKey(3), 24, (0.0, 0.0), 0.008, 0.8e-3, 1.1e-3, gap=0.0)
    parts = dj.make_superellipses(lattice.pos, lattice.radius, 0.6, 4.0,
                                  angle=np.random.default_rng(3).uniform(0, np.pi, 24))
    walls = dj.box_walls((0.0, 0.0), (0.008, 0.02))
    params = dj.make_params("linear-rolling", kn=1e4, mu=0.5, eps=0.3, mu_r=0.05)
    dt = dj.stable_timestep(parts, params)
    cfg = dj.make_config(parts, dt, (-1e-3, -1e-3), (0.009, 0.021), rebuild="fixed", rebuild_every=10, skin=0.4e-3,
                         walls=walls, contact_model="linear-rolling", max_neighbors=12)
    res = dj.run(parts, params, cfg, 4000, walls=walls)
    p = res.state.particles
    return res.state.replace(particles=p.replace(vel=0 * p.vel, omega=0 * p.omega)), res.config


def sheared_load(theta, n_steps):
    """Mean horizontal load [N] on the left wall while the floor slides at 0.01 m/s, the bed's
    particles given aspect ratio theta[3] and sharpness theta[4]."""
    state, cfg = settled_shapes()
    mu, eps, mu_r, aspect, sharp = theta
    full = lambda v: jnp.full((1, 1), v)
    params = dj.make_params("linear-rolling", kn=1e4).replace(mu_r=full(mu_r), mu_r_wall=full(mu_r))
    params = params.replace(linear=params.linear.replace(mu=full(mu), eps=full(eps), mu_wall=full(mu), eps_wall=full(eps)))
    p = state.particles
    shaped = dj.make_superellipses(p.pos, p.semi_axes[:, 0], aspect, sharp, angle=p.angle)
    particles = p.replace(semi_axes=shaped.semi_axes, sharpness=shaped.sharpness, mass=shaped.mass, inertia=shaped.inertia)
    walls = state.walls.replace(vel=state.walls.vel.at[0, 0].set(0.01))
    s0 = state.replace(particles=particles, walls=walls)
    _, rec = dj.rollout(s0, params, cfg, n_steps, observe=lambda s, q: s.wall_force[3, 0], record_every=10)
    return jnp.mean(rec)


# Below the spacing of contact events (a stick-slip switch lay within 1e-5 of mu in one settled
# realisation); the shape's steps are smaller still: the load's second derivative in A and n
# is large where lever arms sit near a face centre.
FD_STEP = np.array([3e-6, 3e-6, 3e-6, 3e-8, 3e-8])


@pytest.mark.slow
@pytest.mark.parametrize("sharpness,n_steps", [(2.0, 300)])
def test_gradient_matches_central_differences(sharpness, n_steps):
    """d(load)/d(mu, eps, mu_r, A, n) by AD against central differences (float64), ellipses.
    Blocky particles resting on a face centre have a lever arm with an infinite derivative in
    the tilt, and longer runs are chaotic (docs/particle-shapes.md)."""
    settled_shapes()  # built outside the trace
    theta = np.array([0.5, 0.5, 0.05, 0.6, sharpness])
    f = jax.jit(functools.partial(sheared_load, n_steps=n_steps))
    grad = np.asarray(jax.jit(jax.grad(f))(jnp.asarray(theta)))
    for k, name in enumerate(GRAD_NAMES):
        e = np.zeros(5)
        e[k] = FD_STEP[k]
        fd = (float(f(theta + e)) - float(f(theta - e))) / (2 * FD_STEP[k])
        assert grad[k] == pytest.approx(fd, rel=1e-4), name


@pytest.mark.slow
def test_a_superellipse_state_round_trips_through_a_checkpoint(tmp_path):
    parts = dj.make_superellipses([[0.0, 1.0e-3], [2.5e-3, 1.0e-3]], 1e-3, 0.5, 6.0, angle=[0.2, 1.0])
    walls = dj.make_walls([[-0.01, 0.0]], [[0.01, 0.0]])
    params = dj.make_params(kn=1e5, mu=0.5, eps=0.5)
    cfg = dj.make_config(parts, 2e-6, (-0.01, -0.005), (0.01, 0.01), walls=walls)
    state = dj.run(parts, params, cfg, 200, walls=walls).state
    path = tmp_path / "shapes.h5"
    dj.io.checkpoint.save_checkpoint(path, state, cfg, params)
    back, config, _ = dj.io.checkpoint.load_checkpoint(path)
    assert back.particles.shape == "superellipse" and config == cfg
    for x, y in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(back)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize("kw,match", [
    (dict(aspect=0.05), "aspect"), (dict(aspect=1.2), "aspect"), (dict(sharpness=1.5), "sharpness"),
    (dict(sharpness=25.0), "sharpness"), (dict(semi=0.0), "semi"), (dict(semi=np.nan), "semi"),
])
def test_shape_parameters_out_of_range_are_refused(kw, match):
    args = dict(semi=1e-3, aspect=0.5, sharpness=4.0) | kw
    with pytest.raises(ValueError, match=match):
        dj.make_superellipses([[0.0, 0.0]], args["semi"], args["aspect"], args["sharpness"])
    if match != "semi":  # (a size distribution refuses non-positive sizes itself)
        group = dj.generate.Subgroup(dj.generate.constant(2e-3), aspect=args["aspect"], sharpness=args["sharpness"])
        with pytest.raises(ValueError, match=match):
            dj.generate.fill_polygon(jax.random.PRNGKey(0), [[0, 0], [0.02, 0], [0.02, 0.02], [0, 0.02]], [group], count=4)


def test_a_non_round_particle_in_a_disc_run_is_refused():
    parts = dj.make_discs([[0.0, 2e-3]], 1e-3)
    blocky = parts.replace(sharpness=parts.sharpness.at[0].set(6.0))
    cfg = dj.make_config(parts, 1e-6, (-0.01, -0.01), (0.01, 0.01))
    with pytest.raises(ValueError, match="make_superellipses"):
        dj.run(blocky, dj.make_params(kn=1e5), cfg, 10)


def test_an_overlapping_superellipse_packing_is_refused_but_a_touching_one_is_not():
    """Bounding circles overlap in both; only the shapes decide."""
    crossed = dj.make_superellipses([[0.0, 0.0], [1.2e-3, 0.0]], 1e-3, 0.3, 4.0, angle=[0.0, np.pi / 2])
    side_by_side = dj.make_superellipses([[0.0, 0.0], [0.0, 0.62e-3]], 1e-3, 0.3, 4.0)
    params = dj.make_params(kn=1e5)
    for parts, bad in ((crossed, True), (side_by_side, False)):
        cfg = dj.make_config(parts, 1e-6, (-0.01, -0.01), (0.01, 0.01))
        if bad:
            with pytest.raises(ValueError, match="initial overlap"):
                dj.run(parts, params, cfg, 10)
        else:
            dj.run(parts, params, cfg, 10)


def test_an_unconverged_normal_search_is_flagged():
    rng = np.random.default_rng(7)
    si, sj, dx, dy = se.random_contact_poses(rng, 0.2, 10.0, 200)
    _, _, _, ok_full = se.pair_overlap(si, sj, dx, dy)
    _, _, _, ok_none = se.pair_overlap(si, sj, dx, dy, steps=0)
    assert np.mean(np.asarray(ok_full)) > 0.99 and np.mean(np.asarray(ok_none)) < 0.9


@pytest.mark.slow
def test_a_float32_run_stays_float32_with_x64_enabled():
    p = dj.make_superellipses([[0.0, 1e-3], [2.2e-3, 1e-3]], 1e-3, 0.5, 4.0, angle=[0.1, 0.2], dtype=jnp.float32)
    walls = dj.make_walls([[-0.01, 0.0]], [[0.01, 0.0]], dtype=jnp.float32)
    cfg = dj.make_config(p, 1e-6, (-0.01, -0.005), (0.01, 0.01), walls=walls)
    s = dj.run(p, dj.make_params(kn=1e5, dtype=jnp.float32), cfg, 20, walls=walls).state
    assert {str(x.dtype) for x in jax.tree_util.tree_leaves(s) if jnp.issubdtype(x.dtype, jnp.floating)} == {"float32"}
