"""The periodic belt slice of the seed's idler-induced segregation (section 8): the belt's
shape and surface speed, a layer carried at the belt's speed, the idler passages in the
particles' heights, and a belt that cannot hang so deep refused at the door."""

import math

import numpy as np
import pytest

from dem_jax.particles import make_discs
from dem_jax.scenarios import conveyor as C


def test_a_belt_sagging_deeper_than_its_spacing_allows_is_refused_naming_the_setting():
    with pytest.raises(ValueError, match="sag=1.0 m"):
        C.Conveyor(sag=1.0, idler_spacing=3.0)
    with pytest.raises(ValueError, match="idler_diameter"):
        C.Conveyor(idler_diameter=2.0)
    with pytest.raises(ValueError, match="size_ratio"):
        C.Conveyor(size_ratio=0.5)


def test_the_layer_shares_see_layers_that_follow_the_sagging_belt():
    """Two layers of equal area, each following the catenary (heights above the belt under
    each disc): small on the belt gives both shares 0, small on top both 1, a random mixture
    about the species' shares."""
    c = C.Conveyor()
    rng = np.random.default_rng(0)
    n = 4000
    x = rng.uniform(-0.2, c.idler_spacing + 0.2, n)  # a little beyond the slice: periodic
    h = rng.uniform(0.0, 0.2, n)
    radius = np.full(n, 0.005)
    pos = np.stack([x, c.belt_height(np.mod(x, c.idler_spacing)) + h], axis=1)
    assert C.layer_shares(c, pos, radius, h < 0.1) == (0.0, 0.0)
    assert C.layer_shares(c, pos, radius, h >= 0.1) == (1.0, 1.0)
    top, bottom = C.layer_shares(c, pos, radius, rng.uniform(size=n) < 0.3)
    assert top == pytest.approx(0.3, abs=0.04) and bottom == pytest.approx(0.7, abs=0.04)
    frames = C.layer_shares(c, np.stack([pos, pos]), radius, h < 0.1)
    np.testing.assert_array_equal(frames[0], [0.0, 0.0])
    with pytest.raises(ValueError, match="layer"):
        C.layer_shares(c, pos, radius, h < 0.1, layer=0.7)


def test_the_fluctuation_periods_are_found_under_a_slow_trend():
    t = np.arange(1, 9001) * 0.05  # 450 s, as the records of the seed's 1 350 m
    rng = np.random.default_rng(1)
    y = 0.1 + 2e-4 * t - 3e-7 * t**2 + 0.003 * np.sin(2 * np.pi * t / 5.0) + 0.004 * np.sin(2 * np.pi * t / 75.0)
    y += 0.002 * np.sin(2 * np.pi * t) + 0.001 * rng.standard_normal(t.size)  # the idler period, 1 s, outside both bands
    (short, short_prominence), (long, long_prominence) = C.fluctuation_periods(t, y)
    assert short == pytest.approx(5.0, rel=1e-3) and long == pytest.approx(75.0, rel=1e-3)
    assert short_prominence > 100 and long_prominence > 10
    short_run = C.fluctuation_periods(t[:1000], y[:1000])  # 50 s: a third of it is under the long band
    assert short_run[0][0] == pytest.approx(5.0, rel=1e-3) and short_run[1] is None


def test_the_belt_hangs_in_its_catenary_and_its_surface_moves_at_the_belt_speed():
    c = C.Conveyor()
    w = C.belt_walls(c)
    a, b, vel = (np.asarray(x, np.float64) for x in (w.a, w.b, w.vel))
    om, cen, bulge = (np.asarray(x, np.float64) for x in (w.omega, w.center, w.bulge))
    straight = bulge == 0
    # the catenary: sag deep at mid-span, at the idlers' tops at the ends, a to b in the travel direction
    assert c.belt_height(0.5 * c.idler_spacing) == pytest.approx(-c.sag, rel=1e-9)
    assert c.belt_height(0.0) == pytest.approx(0.0, abs=1e-9) and c.belt_height(c.idler_spacing) == pytest.approx(0.0, abs=1e-9)
    assert np.min(a[:, 1]) == pytest.approx(-c.sag, rel=0.01)
    assert np.all(b[:, 0] > a[:, 0])
    # every straight piece moves along itself at the belt speed; the arcs over the idlers spin with it
    t = (b - a)[straight] / np.linalg.norm((b - a)[straight], axis=1, keepdims=True)
    assert np.allclose(vel[straight], c.belt_speed * t, rtol=1e-6)
    top = cen[~straight] + [0.0, c.idler_radius]
    surface = -om[~straight, None] * (top - cen[~straight])[:, ::-1] * [1.0, -1.0]
    assert np.allclose(surface, [c.belt_speed, 0.0], atol=1e-6)
    # joined end to end over the span and a little beyond it on each side (the periodic copy)
    order = np.argsort(a[:, 0])
    assert np.allclose(a[order][1:], b[order][:-1], atol=1e-6)
    assert a[order][0, 0] < 0 and b[order][-1, 0] > c.idler_spacing
    assert c.wrap_angle == pytest.approx(math.atan(4 * c.sag / c.idler_spacing), rel=0.01)  # shallow catenary


@pytest.mark.slow
def test_a_layer_at_rest_on_a_flat_belt_is_brought_to_the_belt_speed_and_carried_rigidly():
    c = C.Conveyor.small(sag=0.0, duration=1.0)
    d, n = c.d_large, int(c.idler_spacing / c.d_large)
    pitch = c.idler_spacing / n  # three touching hexagonal rows round the period: a crystal that cannot roll
    pos = [((i + 0.5 + 0.5 * (r % 2)) * pitch, (0.5 + r * math.sqrt(3) / 2 * 1.001) * d + 1e-4) for r in range(3)
           for i in range(n)]
    out = C.simulate(c, make_discs(np.array(pos), 0.5 * d, density=c.density))
    v = np.asarray(out["final"].vel)
    # friction brings the layer up to speed within v / (mu g) = 0.2 s; then it moves as one (a lone disc
    # would not: it ends rolling backwards at a third of the belt's speed)
    assert out["vx"][0] < 0.5 * c.belt_speed
    assert out["vx"][-1] == pytest.approx(c.belt_speed, rel=0.01)
    assert np.std(v[:, 0]) < 0.01 * c.belt_speed and np.std(v[:, 1]) < 0.01 * c.belt_speed


# The heights' oscillation with the idler period: tests/test_run_command.py (dem-jax run conveyor --quick).
