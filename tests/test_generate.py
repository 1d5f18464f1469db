"""Size distributions match their moments; polygon fills are overlap-free and hit the target."""

import math

import jax
import numpy as np
import pytest
from scipy import stats

import dem_jax as dj
from dem_jax import generate as gen

KEY = jax.random.PRNGKey(7)
N = 10_000


def moments(dist):
    """Exact mean and standard deviation of each distribution (scipy)."""
    if dist.kind == "constant":
        return dist.a, 0.0
    if dist.kind == "uniform":
        u = stats.uniform(dist.a, dist.b - dist.a)
        return u.mean(), u.std()
    if dist.kind == "normal":
        t = stats.truncnorm((dist.lo - dist.a) / dist.b, (dist.hi - dist.a) / dist.b, loc=dist.a, scale=dist.b)
        return t.mean(), t.std()
    w = stats.weibull_min(dist.b, scale=dist.a)  # Rosin-Rammler is a Weibull distribution
    t = stats.truncweibull_min(dist.b, dist.lo / dist.a, dist.hi / dist.a if math.isfinite(dist.hi) else np.inf, scale=dist.a)
    return (t.mean(), t.std()) if dist.lo > 0 or math.isfinite(dist.hi) else (w.mean(), w.std())


@pytest.mark.parametrize("dist", [
    gen.constant(1e-3),
    gen.uniform(0.75e-3, 1.5e-3),
    gen.normal(1.8e-3, 0.024 * 1.8e-3),
    gen.normal(1e-3, 0.3e-3, lo=0.5e-3, hi=1.5e-3),
    gen.rosin_rammler(1e-3, 3.0),
    gen.rosin_rammler(1e-3, 2.0, lo=0.5e-3, hi=2e-3),
], ids=["constant", "uniform", "normal", "normal-clipped", "rosin-rammler", "rosin-rammler-clipped"])
def test_size_distribution_moments(dist):
    d = dist.sample(KEY, N)
    mean, std = moments(dist)
    assert np.mean(d) == pytest.approx(mean, rel=0.02)
    assert np.std(d) == pytest.approx(std, rel=0.02, abs=1e-12)
    assert d.min() >= dist.lo and d.max() <= (dist.hi if math.isfinite(dist.hi) else np.inf)
    np.testing.assert_array_equal(d, dist.sample(KEY, N))  # the key decides


def test_polygon_fill_hits_count_without_overlap():
    poly = np.array([[0.0, 0.0], [0.04, 0.0], [0.04, 0.02], [0.02, 0.035], [0.0, 0.02]])
    groups = [gen.Subgroup(gen.uniform(0.75e-3, 1.5e-3), 0.7, material=0),
              gen.Subgroup(gen.constant(1e-3), 0.3, density=7800.0, material=1)]
    parts = gen.fill_polygon(KEY, poly, groups, count=400)
    assert parts.n == 400
    assert dj.validate.max_initial_overlap(parts) <= 0.0
    pos, r = np.asarray(parts.pos), np.asarray(parts.radius)
    assert np.all(gen._inside_polygon(pos, poly)) and np.all(gen._edge_distance(pos, poly) >= r - 1e-12)
    assert np.sum(np.asarray(parts.material) == 1) == 120


def test_polygon_fill_to_area_fraction_and_its_limit():
    square = np.array([[0.0, 0.0], [0.02, 0.0], [0.02, 0.02], [0.0, 0.02]])
    groups = [gen.Subgroup(gen.uniform(0.8e-3, 1.2e-3))]
    parts = gen.fill_polygon(KEY, square, groups, area_fraction=0.4)
    phi = float(np.sum(np.pi * np.asarray(parts.radius) ** 2)) / 0.02**2
    assert phi == pytest.approx(0.4, abs=0.01)
    with pytest.raises(ValueError, match="polygon is full"):
        gen.fill_polygon(KEY, square, groups, area_fraction=0.8)
    with pytest.raises(ValueError, match="fractions must be"):
        gen.fill_polygon(KEY, square, [gen.Subgroup(gen.constant(1e-3), 0.5)], count=10)


@pytest.mark.slow
def test_settle_relaxes_a_loose_fill_under_gravity():
    W, H = 0.01, 0.02
    poly = np.array([[0.0, 0.0], [W, 0.0], [W, H], [0.0, H]])
    loose = dj.generate.fill_polygon(jax.random.PRNGKey(4), poly, [dj.generate.Subgroup(dj.generate.uniform(0.8e-3, 1.2e-3))],
                                     area_fraction=0.3)
    walls = dj.box_walls((0.0, 0.0), (W, H), open_top=True)
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.3)
    lo, hi = (-1e-3, -1e-3), (W + 1e-3, H + 1e-3)
    with pytest.raises(ValueError, match="max_steps"):
        dj.generate.settle(loose, walls, params, lo, hi, max_steps=500, check_every=500)
    bed = dj.generate.settle(loose, walls, params, lo, hi)
    top = lambda p: float(np.max(np.asarray(p.pos[:, 1] + p.radius)))
    assert top(bed) < 0.75 * top(loose)  # it fell together: area fraction 0.3 -> ~0.8
    assert float(np.max(np.abs(bed.vel))) == 0.0
    # at rest means at rest: a further run barely moves it
    cfg = dj.make_config(bed, dj.stable_timestep(bed, params), lo, hi, walls=walls)
    later = dj.run(bed, params, cfg, 2000, walls=walls, max_overlap=0.2).state.particles  # own weight: ~6 %
    assert float(np.max(np.linalg.norm(np.asarray(later.pos - bed.pos), axis=1))) < 0.02 * 0.8e-3


def test_clip_above_keeps_the_part_of_a_polygon_over_a_line():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    part = gen._clip_above(square, 0.5)
    area = 0.5 * abs(np.dot(part[:, 0], np.roll(part[:, 1], -1)) - np.dot(part[:, 1], np.roll(part[:, 0], -1)))
    assert area == pytest.approx(3.0) and part[:, 1].min() == pytest.approx(0.5)
    assert gen._clip_above(square, 3.0).shape == (0, 2)


@pytest.mark.slow
def test_pour_places_a_bed_one_fill_cannot():
    """Blocky 2 : 1 particles at a bed density whose bounding circles jam one random fill:
    poured in layers, every particle is there, inside the box, at rest and without deep overlaps."""
    W, H = 0.02, 0.02
    box = np.array([[0.0, 0.0], [W, 0.0], [W, H], [0.0, H]])
    groups = [gen.Subgroup(gen.uniform(1.6e-3, 2.4e-3), aspect=0.5, sharpness=4.0)]
    count = 110  # solid fraction 0.5 of the box; the bounding circles would need 0.9
    with pytest.raises(ValueError, match="polygon is full"):
        gen.fill_polygon(KEY, box, groups, count=count)
    walls = dj.box_walls((0.0, 0.0), (W, H))
    params = dj.make_params(kn=1e4, mu=0.5, eps=0.3)
    lo, hi = (-1e-3, -1e-3), (W + 1e-3, H + 1e-3)
    bed = gen.pour(KEY, box, groups, count, walls, params, lo, hi)
    assert bed.n == count and bed.shape == "superellipse"
    pos = np.asarray(bed.pos)
    assert np.all((pos > 0) & (pos < W))
    assert float(np.max(np.abs(bed.vel))) == 0.0
    assert dj.particles.superellipse.max_initial_overlap(bed) < 0.2  # overlaps of a settled bed, not of a jam
    with pytest.raises(ValueError, match="space above the bed is full"):
        gen.pour(KEY, box, groups, 3 * count, walls, params, lo, hi)


@pytest.mark.parametrize("axis", ["y", "z"])
def test_cylinder_fill_lies_inside_lowest_first_without_overlap(axis):
    """cylinder_spheres: every sphere within the mantle by the clearance and within the ends,
    no pair overlapping, the lowest sites taken first; too many spheres are refused with the
    number that fits."""
    from scipy.spatial.distance import pdist, squareform

    centre, radius, length, clearance = np.array([0.01, -0.02, 0.03]), 0.04, 0.03, 0.004
    sp = gen.cylinder_spheres(jax.random.PRNGKey(2), 400, centre, radius, length, 2e-3, 3e-3, axis=axis,
                              clearance=clearance)
    pos, r = np.asarray(sp.pos, np.float64) - centre, np.asarray(sp.radius, np.float64)
    a = "xyz".index(axis)
    off_axis = np.linalg.norm(np.delete(pos, a, axis=1), axis=1)
    assert np.all(off_axis + r <= radius - clearance)
    assert np.all(np.abs(pos[:, a]) + r <= length / 2)
    gap = squareform(pdist(pos)) - (r[:, None] + r[None, :])
    np.fill_diagonal(gap, np.inf)
    assert gap.min() > 0
    sites = gen.cylinder_lattice(centre, radius, length, 1.05 * 3e-3, axis=axis, clearance=clearance)
    assert np.all(np.diff(sites[:, 2]) >= 0)  # lowest first
    assert pos[:, 2].max() <= sites[400:, 2].min() - centre[2] + 0.5 * 1.05 * 3e-3  # the 400 lowest taken
    with pytest.raises(ValueError, match=f"holds {len(sites)} lattice sites"):
        gen.cylinder_spheres(jax.random.PRNGKey(2), len(sites) + 1, centre, radius, length, 2e-3, 3e-3, axis=axis,
                             clearance=clearance)


def test_cylinder_lattice_keeps_its_pitch_across_a_periodic_seam():
    pitch, length = 0.01, 0.043
    along = np.unique(gen.cylinder_lattice((0, 0, 0), 0.05, length, pitch)[:, 1])
    assert np.allclose(np.diff(along), pitch)
    assert along[0] + length - along[-1] >= pitch  # across the seam of a slice periodic over length
    high = gen.cylinder_lattice((0, 0, 0), 0.05, length, pitch, above=0.01)
    assert high[:, 2].min() - 0.5 * pitch >= 0.01
